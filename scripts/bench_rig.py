#!/usr/bin/env python3
"""Benchmark the rig on this machine: real-time timing at 1 kHz and lockstep speed.

Runs the real graph (one process per node, as ``vscl-rig up`` does) twice:

1. real time, closed loop, the tunnel holding ``--airspeed-fraction`` x the flutter speed for
   ``--duration`` s: achieved step rate, period jitter (wake-up lateness) p50/p99/max, deadline misses
   (overruns), the longest gap between steps, loop latency (the plant publishes the state at t_k ->
   the actuator command answering it, stamped t_k, is received by the plant: sensor-to-actuator through
   three DDS hops, plant -> sensor -> controller -> plant) p50/p99, CPU per node, and the
   drift of simulation time against wall time;
2. lockstep for ``--lockstep-sim-s`` simulated seconds: speed as a multiple of real time and CPU
   per step of each node.

With ``--monitor compare`` (the default) both runs are made without and then with the flutter-test
monitor (``vscl-rig up --monitor``): the monitor's CPU per second of run, its update latency (the last
sample of a window received -> its estimates and predictions published) and identification time, and
the ratios of the plant's jitter, loop latency and lockstep speed with / without it.

Numbers come from the plant's /diagnostics (it measures itself) and /proc (CPU). Nothing is asserted:
the machine is shared and noisy; compare with the issue's targets by eye. Example::

    .venv/bin/python scripts/bench_rig.py --duration 60 --json

Other suites (``--suite``):

- ``recording``: a real-time closed-loop run recorded with ``--record`` while ``--load`` busy
  processes (numpy loops, one CPU each) run beside it: published vs recorded per topic, lost
  messages, the recorder's queue high-water mark and CPU; then the recorder alone under a flood of
  ``/plant/state`` messages at increasing rates (``--flood-rates``): the highest rate it records
  without loss is its limit in messages per second on this machine.
- ``pauses``: the closed loop at ``--airspeed-fraction`` (use 1.1) x the flutter speed for
  ``--duration`` s under ``--load``, once per time policy (slip, catch_up): tripped or not,
  real-time factor, longest host pause, slipped time, overruns, late commands.
- ``restarts``: one recorded real-time closed-loop run at ``--airspeed-fraction`` x the flutter speed with
  ``--restarts N`` controller restarts (a ``--faults`` scenario, one every ``--restart-every-s``
  simulated seconds, ``down_s`` 0.3): per restart whether the new controller re-engaged (its fault's
  end), how long after the kill, and the outcome; the count that never re-engaged is the failure rate.
  The launcher starts a restart that has not engaged after ``--restart-timeout`` s once more (see
  ``vscl-rig up --restart-timeout``): ``started_again`` lists those. ``--restart-transport shm`` gives
  the restarted controller shared memory too (the rig's default before restarted nodes were put on
  UDP only), to compare.
- ``soak`` (``--soak SECONDS``, e.g. ``--soak 1800`` for 30 minutes; not for CI): one real-time
  recorded closed-loop run: resident memory of every node every ``--soak-sample-s`` (first, start of
  the measured span after ``--soak-warmup-s``, end, growth and slope in MB/h), CPU per node, overruns,
  late commands, recorded vs published; checked: every node's growth below ``--soak-bound-mb-per-h``
  (10 MB/h), nothing lost, no trip, the run reached its end (exit code 1 otherwise). ``--load``
  defaults to 0 here (add busy processes with ``--load N``).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

import vscl_rig.rig  # noqa: E402,F401 - one BLAS thread before numpy loads
from vscl_rig.blas import limit_blas_threads  # noqa: E402
from vscl_rig.rig import topics  # noqa: E402
from vscl_rig.rig.launcher import LaunchOptions, RigLauncher  # noqa: E402

CLK_TCK = os.sysconf("SC_CLK_TCK")


def cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / CLK_TCK  # utime + stime


class DiagnosticsWatcher:
    def __init__(self):
        import rclpy
        from rclpy.signals import SignalHandlerOptions

        from vscl_rig.rig import topics

        self.context = rclpy.Context()
        rclpy.init(context=self.context, signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node("bench_rig", context=self.context)
        self.status: dict[str, dict[str, str]] = {}
        self.stamps: dict[str, float] = {}
        self.offsets: list[tuple[float, float]] = []  # (wall s, simulated s) of the plant's reports
        self.record_offsets = False
        topics.create_subscription(self.node, "/diagnostics", self._on)
        from rclpy.executors import SingleThreadedExecutor

        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._rclpy = rclpy

    def _on(self, msg):
        for s in msg.status:
            name = s.name.split("/", 1)[-1]
            self.status[name] = {kv.key: kv.value for kv in s.values}
            self.stamps[name] = time.monotonic()
            if name == "plant" and self.record_offsets:
                v = self.status[name]
                self.offsets.append((float(v["wall_time_s"]), float(v["sim_time_s"])))

    def spin_until(self, condition, timeout_s: float) -> bool:
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            if condition():
                return True
            self.executor.spin_once(timeout_sec=0.05)
        return condition()

    def plant(self, key: str) -> float:
        return float(self.status.get("plant", {}).get(key, "nan"))

    def close(self):
        self.executor.shutdown(timeout_sec=0.5)
        self.node.destroy_node()
        self._rclpy.try_shutdown(context=self.context)


def write_hold_profile(path: Path, airspeed_m_s: float, duration_s: float) -> Path:
    import yaml

    path.write_text(yaml.safe_dump({"initial_airspeed_m_s": float(airspeed_m_s),
                                    "segments": [{"hold": {"duration_s": float(duration_s)}}]}))
    return path


def monitor_figures(status: dict, cpu_s: float | None, run_s: float, sim_s: float) -> dict:
    """The monitor's CPU per second of run (wall and simulated) and its update latency."""
    def f(key):
        return float(status.get(key, "nan"))
    return {"cpu_s_per_wall_s": (cpu_s / run_s) if cpu_s is not None else None,
            "cpu_s_per_sim_s": (cpu_s / sim_s) if cpu_s is not None and sim_s > 0 else None,
            "updates": int(f("updates")) if status else 0,
            "latency_p50_ms": 1e3 * f("latency_p50_s"), "latency_max_ms": 1e3 * f("latency_max_s"),
            "compute_p50_ms": 1e3 * f("compute_p50_s"), "compute_max_ms": 1e3 * f("compute_max_s"),
            "skipped_windows": int(f("skipped_windows")) if status else 0}


def run_real_time(model_file: str, airspeed_m_s: float, duration_s: float, rate_hz: float, work: Path,
                  priority: int | None = None, affinity: str = "auto", monitor: bool = False) -> dict:
    profile = write_hold_profile(work / "rt.yaml", airspeed_m_s, duration_s + 3600.0)
    launcher = RigLauncher(LaunchOptions(model_file=model_file, profile_file=str(profile), quiet=True,
                                         log_dir=str(work / f"rt_logs{'_monitor' if monitor else ''}"),
                                         real_time_priority=priority, cpu_affinity=affinity, monitor=monitor,
                                         overrides={"plant": {"rate_hz": rate_hz}}))
    watcher = DiagnosticsWatcher()
    try:
        launcher.start()
        if not watcher.spin_until(lambda: watcher.plant("steps") > 0, 60):
            raise RuntimeError(f"the plant never started; logs in {launcher.log_dir}")
        watcher.spin_until(lambda: False, 1.0)  # past the start-up transient
        cpu0 = {n: cpu_seconds(p.pid) for n, p in launcher.processes.items()}
        t0 = time.monotonic()
        watcher.record_offsets = True
        watcher.spin_until(lambda: time.monotonic() - t0 >= duration_s, duration_s + 5)
        watcher.record_offsets = False
        cpu1 = {n: cpu_seconds(p.pid) for n, p in launcher.processes.items()}
        elapsed = time.monotonic() - t0
        last = dict(watcher.status.get("plant", {}))
        controller = dict(watcher.status.get("controller", {}))
        tunnel = dict(watcher.status.get("tunnel", {}))
        mon = dict(watcher.status.get("monitor", {}))
    finally:
        watcher.close()
        codes = launcher.stop()
    import numpy as np

    # a report can be taken in the middle of a stall (the plant has not caught up yet): use the
    # median offset of the first and of the last fifth of the reports, and a fit for the rate
    wall, sim = np.array(watcher.offsets).T
    fifth = max(1, wall.size // 5)
    offset = sim - wall
    slope = np.polyfit(wall, sim, 1)[0]
    return {
        "rate_hz": rate_hz, "duration_s": float(sim[-1] - sim[0]), "real_time_priority": launcher.real_time_priority,
        "achieved_rate_hz": slope * rate_hz,
        "rate_error_percent": 100.0 * (slope - 1.0),
        "drift_ms": 1e3 * float(np.median(offset[-fifth:]) - np.median(offset[:fifth])),
        "max_lag_ms": -1e3 * float(np.min(offset - np.median(offset))),
        "jitter_p50_us": float(last["jitter_p50_us"]), "jitter_p99_us": float(last["jitter_p99_us"]),
        "jitter_max_us": float(last["jitter_max_us"]), "overruns": int(float(last["overruns"])),
        "longest_gap_ms": float(last["longest_gap_ms"]),
        "latency_p50_ms": float(last["latency_p50_ms"]), "latency_p99_ms": float(last["latency_p99_ms"]),
        "latency_max_ms": float(last["latency_max_ms"]), "late_commands": int(float(last["late_commands"])),
        "steps": int(float(last["steps"])),
        "cpu_percent": {n: 100.0 * (cpu1[n] - cpu0[n]) / elapsed for n in cpu0},
        "stale_events": int(float(last["stale_events"])),
        "tripped": tunnel.get("tripped") == "true", "max_abs_tip_m": float(last["max_abs_tip_m"]),
        "max_abs_command_v": float(controller.get("max_abs_command_v", "nan")),
        "controller_samples": int(float(controller.get("samples", "0"))),
        "exit_codes": codes,
        "monitor": monitor_figures(mon, (cpu1["monitor"] - cpu0["monitor"]) if monitor else None, elapsed,
                                   float(sim[-1] - sim[0])) if monitor else None,
    }


def run_lockstep(model_file: str, airspeed_m_s: float, sim_s: float, rate_hz: float, work: Path,
                 priority: int | None = None, affinity: str = "auto", monitor: bool = False) -> dict:
    profile = write_hold_profile(work / "ls.yaml", airspeed_m_s, sim_s)
    launcher = RigLauncher(LaunchOptions(model_file=model_file, profile_file=str(profile), lockstep=True,
                                         quiet=True, log_dir=str(work / f"ls_logs{'_monitor' if monitor else ''}"),
                                         real_time_priority=priority, cpu_affinity=affinity, monitor=monitor,
                                         overrides={"plant": {"rate_hz": rate_hz}}))
    watcher = DiagnosticsWatcher()
    try:
        launcher.start()
        watcher.spin_until(lambda: watcher.plant("sim_time_s") >= 0.2 * sim_s, 3600)
        cpu0 = {n: cpu_seconds(p.pid) for n, p in launcher.processes.items()}
        steps0 = watcher.plant("steps")
        watcher.spin_until(lambda: watcher.plant("sim_time_s") >= sim_s, 3600)
        cpu1 = {n: cpu_seconds(p.pid) for n, p in launcher.processes.items()}
        steps1 = watcher.plant("steps")
        last = dict(watcher.status.get("plant", {}))
        mon = dict(watcher.status.get("monitor", {}))
    finally:
        watcher.close()
        codes = launcher.stop()
    sim, wall = float(last["sim_time_s"]), float(last["wall_time_s"])
    per_step = {n: 1e6 * (cpu1[n] - cpu0[n]) / max(steps1 - steps0, 1) for n in cpu0}
    return {"rate_hz": rate_hz, "sim_time_s": sim, "wall_time_s": wall, "speed_x_real_time": sim / wall,
            "steps_per_s": float(last["steps"]) / wall, "cpu_us_per_step": per_step,
            "exit_codes": codes,
            "monitor": monitor_figures(mon, 1e-6 * per_step["monitor"] * (steps1 - steps0),
                                       (steps1 - steps0) / (float(last["steps"]) / wall),
                                       (steps1 - steps0) / rate_hz) if monitor else None}


def busy_processes(n: int) -> list:
    """Load generator: ``n`` processes spinning at 100 % of one CPU each (200 x 200 matrix products)."""
    import subprocess

    code = "import numpy as np\na = np.random.rand(200, 200)\nwhile True:\n    a = a @ a; a /= np.abs(a).max()\n"
    env = limit_blas_threads(dict(os.environ), force=True)
    return [subprocess.Popen([sys.executable, "-c", code], env=env) for _ in range(n)]


def stop_busy(procs: list) -> None:
    for p in procs:
        p.kill()
        p.wait()


def rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    return float("nan")


def run_launcher(options: LaunchOptions, sample_s: float = 0.0) -> tuple[dict, dict]:
    """``RigLauncher.run`` on a thread; with ``sample_s`` > 0 the nodes' RSS and CPU are sampled that often.
    Returns (result, samples {node: [(t, rss MB, cpu s)]})."""
    import threading

    launcher = RigLauncher(options)
    out: dict = {}
    thread = threading.Thread(target=lambda: out.update(zip(("code", "result"), launcher.run(), strict=True)))
    thread.start()
    samples: dict[str, list] = {}
    t0 = time.monotonic()
    while thread.is_alive():
        thread.join(sample_s if sample_s > 0 else 1.0)
        if sample_s > 0:
            for name, proc in list(launcher.processes.items()):
                try:
                    samples.setdefault(name, []).append((time.monotonic() - t0, rss_mb(proc.pid),
                                                         cpu_seconds(proc.pid)))
                except (OSError, ValueError):
                    pass
    return {"code": out.get("code"), **(out.get("result") or {})}, samples


def run_recording(model_file: str, airspeed_m_s: float, duration_s: float, work: Path, load: int) -> dict:
    profile = write_hold_profile(work / "rec.yaml", airspeed_m_s, duration_s)
    busy = busy_processes(load)
    try:
        result, samples = run_launcher(LaunchOptions(model_file=model_file, profile_file=str(profile), quiet=True,
                                                     log_dir=str(work / "rec_logs"), record_bag=str(work / "rec_bag")),
                                       sample_s=5.0)
    finally:
        stop_busy(busy)
    from vscl_rig.analysis.bagio import read_bag

    counts = json.loads(read_bag(work / "rec_bag", topics=()).custom_data.get("message_counts", "{}"))
    cpu = {}
    for name, rows in samples.items():
        if len(rows) >= 2:
            cpu[name] = 100.0 * (rows[-1][2] - rows[0][2]) / max(rows[-1][0] - rows[0][0], 1e-9)
    counted = {t: c for t, c in result["topics"].items() if c["published"] is not None}
    return {"load_processes": load, "duration_s": duration_s, "lost_messages": result["lost_messages"],
            "published_total": sum(c["published"] for c in counted.values()),
            "recorded_total": sum(c["recorded"] for c in counted.values()),
            "topics": result["topics"], "queue_overflow": counts.get("queue_overflow"),
            "queue_high_water": counts.get("queue_high_water"), "writer_max_batch": counts.get("writer_max_batch"),
            "duplicates_dropped": counts.get("duplicates_dropped"), "cpu_percent": cpu,
            "overruns": result["overruns"], "time_policy": result["time_policy"],
            "slipped_s": result["slipped_s"], "longest_pause_s": result["longest_pause_s"]}


def flood_worker(rate: float, seconds: float, index: int, publishers: int, start_at: float) -> int:
    """One flood publisher (a process of its own, ``--flood-worker``): ``/plant/state`` at ``rate`` from
    the wall time ``start_at`` for ``seconds``, stamps ``n * publishers + index`` (two publishers never
    send equal bytes); prints the count published, then stays 2 s for reliable repairs."""
    import numpy as np
    import rclpy

    from vscl_rig.rig import topics
    from vscl_rig.rig.wire import JointStateEncoder

    rclpy.init()
    node = rclpy.create_node(f"bench_flood_{index}")
    pub = topics.create_publisher(node, topics.PLANT_STATE)
    enc = JointStateEncoder([f"mode{i + 1}" for i in range(4)], n_velocity=4)
    q = np.zeros(4)
    end = time.monotonic() + 120
    while pub.get_subscription_count() < 1 and time.monotonic() < end:
        time.sleep(0.05)
    time.sleep(max(0.0, start_at - time.time()))
    n, period, t0 = 0, 1.0 / rate, time.monotonic()
    while True:
        now = time.monotonic() - t0
        if now >= seconds:
            break
        due = int(now / period) + 1
        while n < due:  # publish what is due (bursts after a stall of this process)
            pub.publish(enc.encode((n * publishers + index) * 1000, q, q))
            n += 1
    print(f"PUBLISHED {n} {time.monotonic() - t0:.6f}", flush=True)
    time.sleep(2.0)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


def run_flood(work: Path, rates: list[float], seconds: float, load: int, publishers: int = 3) -> dict:
    """The recorder alone, ``/plant/state`` (4 modes) published at each total rate for ``seconds`` by
    ``publishers`` processes (one Python process publishes about 4 000 messages/s here, less than the
    recorder takes), the recorder at the priority ``vscl-rig up`` gives it in a real-time run (19 where
    real-time scheduling is permitted). Per rate: published, received by the recorder's take (the rest
    was lost in DDS), recorded (received minus what its queue dropped), its CPU and the load average."""
    import signal
    import subprocess

    from vscl_rig.analysis.bagio import read_bag
    from vscl_rig.rig.launcher import AUTO_REAL_TIME_PRIORITY, child_environment, real_time_permitted, recorder_command

    priority = AUTO_REAL_TIME_PRIORITY - 1 if real_time_permitted() else 0
    recorder = recorder_command()
    if recorder is None:
        raise SystemExit("flood: the recorder node (vscl_rig.rig.recorder_node) is not installed")
    rows = []
    busy = busy_processes(load)
    try:
        for rate in rates:
            bag = work / f"flood_{int(rate)}"
            cmd = recorder + ["--ros-args", "-p", f"output:={bag}", "-p", "topics:=[/plant/state]",
                                        "-p", f"real_time_priority:={priority}"]
            log = work / f"flood_{int(rate)}.log"
            with open(log, "wb") as out:
                rec = subprocess.Popen(cmd, env=child_environment(), stdout=out, stderr=subprocess.STDOUT)
            end = time.monotonic() + 120  # until the recorder takes (its start-up line)
            while time.monotonic() < end and " to " not in log.read_text():
                time.sleep(0.1)
            start_at = time.time() + 5.0  # every worker started and matched
            workers = [subprocess.Popen([sys.executable, __file__, "--flood-worker", repr(rate / publishers),
                                         repr(seconds), str(k), str(publishers), repr(start_at)],
                                        env=child_environment(), stdout=subprocess.PIPE, text=True)
                       for k in range(publishers)]
            time.sleep(max(0.0, start_at - time.time()))
            cpu0, load0 = cpu_seconds(rec.pid), os.getloadavg()[0]
            outputs = [w.communicate(timeout=seconds + 300)[0] for w in workers]
            cpu1 = cpu_seconds(rec.pid)
            counts = [line.split() for text in outputs for line in text.splitlines() if line.startswith("PUBLISHED")]
            n = sum(int(c[1]) for c in counts)
            span = max((float(c[2]) for c in counts), default=seconds)
            rec.send_signal(signal.SIGINT)
            rec.wait(timeout=120)
            contents = read_bag(bag, topics=())
            recorded = contents.topics["/plant/state"].count
            accounting = json.loads(contents.custom_data.get("message_counts", "{}"))
            received = (accounting.get("received") or {}).get("/plant/state")
            rows.append({"target_rate_per_s": rate, "publishers": publishers, "published": n,
                         "published_rate_per_s": n / span, "received": received, "recorded": recorded,
                         "lost": n - recorded, "lost_in_dds": None if received is None else n - received,
                         "queue_overflow": accounting.get("queue_overflow"),
                         "queue_high_water": accounting.get("queue_high_water"),
                         "recorder_cpu_percent": 100.0 * (cpu1 - cpu0) / span,
                         "load_average_1min": [load0, os.getloadavg()[0]]})
    finally:
        stop_busy(busy)
    lossless = [r["published_rate_per_s"] for r in rows if r["lost"] == 0]
    return {"seconds_per_rate": seconds, "load_processes": load, "recorder_priority": priority, "rows": rows,
            "lossless_limit_per_s": max(lossless) if lossless else None}


def run_pauses(model_file: str, airspeed_m_s: float, duration_s: float, work: Path, load: int) -> dict:
    out = {}
    for policy in ("slip", "catch_up"):
        profile = write_hold_profile(work / f"pause_{policy}.yaml", airspeed_m_s, duration_s)
        busy = busy_processes(load)
        try:
            result, _ = run_launcher(LaunchOptions(model_file=model_file, profile_file=str(profile), quiet=True,
                                                   log_dir=str(work / f"pause_{policy}_logs"), time_policy=policy))
        finally:
            stop_busy(busy)
        out[policy] = {k: result.get(k) for k in (
            "tripped", "trip_time_s", "max_tip_amplitude_m", "max_abs_command_v", "time_policy", "real_time_factor",
            "longest_pause_s", "slipped_s", "overruns", "late_commands", "stale_command_events", "wall_time_s",
            "sim_time_s")}
    return {"load_processes": load, "airspeed_m_s": airspeed_m_s, "duration_s": duration_s, "runs": out}


def run_soak(model_file: str, airspeed_m_s: float, minutes: float, work: Path, load: int,
             bound_mb_per_h: float = 10.0, warmup_s: float = 300.0, sample_s: float = 10.0) -> dict:
    """One recorded real-time closed-loop run of ``minutes``: each node's resident memory (RSS) and CPU
    sampled every ``sample_s``; memory growth from the end of the ``warmup_s`` (imports, caches, DDS
    histories filling) to the end, and its least-squares slope in MB/h, checked against
    ``bound_mb_per_h`` per node; overruns, late commands, recorded vs published (lost must be 0)."""
    import numpy as np

    profile = write_hold_profile(work / "soak.yaml", airspeed_m_s, 60.0 * minutes)
    busy = busy_processes(load)
    try:
        result, samples = run_launcher(LaunchOptions(model_file=model_file, profile_file=str(profile), quiet=True,
                                                     log_dir=str(work / "soak_logs"),
                                                     record_bag=str(work / "soak_bag")), sample_s=sample_s)
    finally:
        stop_busy(busy)
    nodes = {}
    for name, rows in samples.items():
        all_rows = np.array(rows)
        arr = np.array([r for r in rows if r[0] >= warmup_s])
        if len(arr) < 3:
            continue
        slope = np.polyfit(arr[:, 0], arr[:, 1], 1)[0]
        whole = all_rows[-1, 0] - all_rows[0, 0]
        nodes[name] = {"rss_first_mb": float(all_rows[0, 1]), "rss_start_mb": float(arr[0, 1]),
                       "rss_end_mb": float(arr[-1, 1]), "rss_max_mb": float(arr[:, 1].max()),
                       "growth_mb": float(arr[-1, 1] - arr[0, 1]), "growth_mb_per_h": float(slope * 3600.0),
                       "within_bound": bool(slope * 3600.0 <= bound_mb_per_h),
                       "cpu_percent": float(100.0 * (all_rows[-1, 2] - all_rows[0, 2]) / max(whole, 1e-9))}
    topics = result.get("topics") or {}
    counted = {t: c for t, c in topics.items() if c["published"] is not None}
    published = sum(c["published"] for c in counted.values())
    recorded = sum(c["recorded"] for c in counted.values())
    steps, overruns = result.get("steps"), result.get("overruns")
    checks = {"memory_growth_below_bound": bool(nodes) and all(n["within_bound"] for n in nodes.values()),
              "nothing_lost": result.get("lost_messages") == 0, "not_tripped": result.get("tripped") is False,
              "ran_to_the_end": result.get("code") == 0}
    return {"minutes": minutes, "load_processes": load, "warmup_s": warmup_s, "sample_s": sample_s,
            "bound_mb_per_h": bound_mb_per_h, "nodes": nodes,
            "published_total": published, "recorded_total": recorded, "lost_messages": result.get("lost_messages"),
            "topics": topics, "overruns": overruns, "steps": steps,
            "overruns_per_1000_steps": (1000.0 * overruns / steps) if steps and overruns is not None else None,
            "late_commands": result.get("late_commands"), "tripped": result.get("tripped"),
            "slipped_s": result.get("slipped_s"), "longest_pause_s": result.get("longest_pause_s"),
            "real_time_factor": result.get("real_time_factor"), "end_reason": result.get("end_reason"),
            "exit_code": result.get("code"), "checks": checks, "bound_met": all(checks.values())}


def run_restarts(model_file: str, airspeed_m_s: float, count: int, every_s: float, work: Path, load: int,
                 transport: str, timeout_s: float = 20.0) -> dict:
    """``count`` controller restarts in one recorded real-time closed-loop run (see the module docstring)."""
    import yaml

    faults = [{"kind": "controller_restart", "id": f"restart{i + 1}", "at_s": 5.0 + i * every_s, "down_s": 0.3}
              for i in range(count)]
    scenario = work / "restarts.yaml"
    scenario.write_text(yaml.safe_dump({"description": f"{count} controller restarts", "faults": faults}))
    duration = 5.0 + count * every_s + 5.0
    profile = write_hold_profile(work / "restarts_profile.yaml", airspeed_m_s, duration)
    saved = os.environ.get("FASTDDS_BUILTIN_TRANSPORTS")
    if transport == "shm":  # the restarted node keeps the defaults (shared memory and UDP), like the others
        os.environ["FASTDDS_BUILTIN_TRANSPORTS"] = "DEFAULT"
    busy = busy_processes(load)
    try:
        result, _ = run_launcher(LaunchOptions(model_file=model_file, profile_file=str(profile), quiet=True,
                                               log_dir=str(work / "restart_logs"), record_bag=str(work / "restart_bag"),
                                               faults_file=str(scenario), restart_engage_timeout_s=timeout_s))
    finally:
        stop_busy(busy)
        if saved is None:
            os.environ.pop("FASTDDS_BUILTIN_TRANSPORTS", None)
        else:
            os.environ["FASTDDS_BUILTIN_TRANSPORTS"] = saved
    # the bag's events, not the launcher's summary: the launcher may match a restarted controller after
    # its first events, and one killed again soon after may never reach it (the recorder, which the
    # restarted controller waits for, has them all)
    from vscl_rig.analysis.bagio import read_bag

    events = [json.loads(m.data) for _, m in read_bag(work / "restart_bag", topics=(topics.RIG_EVENTS,))
              .messages(topics.RIG_EVENTS)]
    rows = []
    for fault in faults:
        mine = {e["event"]: e for e in events if e.get("id") == fault["id"]}
        start, end = mine.get("fault_start", {}).get("t_s"), mine.get("fault_end", {}).get("t_s")
        retries = [e for e in events if e.get("id") == fault["id"] and e["event"] == "restart_retry"]
        rows.append({"id": fault["id"], "at_s": fault["at_s"], "engaged": end is not None,
                     "engage_after_s": (end - start) if end is not None and start is not None else None,
                     "starts": 1 + len(retries), "retry_reasons": [e.get("reason") for e in retries],
                     "outcome": mine.get("outcome", {}).get("outcome")})
    delays = [r["engage_after_s"] for r in rows if r["engage_after_s"] is not None]
    if all(r["engaged"] for r in rows):  # the bag and the logs are kept only for a failure's post-mortem
        import shutil

        shutil.rmtree(work / "restart_bag", ignore_errors=True)
    return {"load_processes": load, "restart_transport": transport, "restarts": count, "every_s": every_s,
            "restart_timeout_s": timeout_s,
            "re_engaged": sum(r["engaged"] for r in rows), "recovered": sum(r["outcome"] == "recovered" for r in rows),
            "never_engaged": [r["id"] for r in rows if not r["engaged"]],
            "started_again": [r["id"] for r in rows if r["starts"] > 1],
            "engage_after_s_max": max(delays) if delays else None,
            "engage_after_s_median": sorted(delays)[len(delays) // 2] if delays else None,
            "tripped": result.get("tripped"), "lost_messages": result.get("lost_messages"),
            "topics": result.get("topics"), "launcher_faults": result.get("faults"), "exit_code": result.get("code"),
            "node_exit_codes": result.get("node_exit_codes"),
            "kept": None if all(r["engaged"] for r in rows) else str(work), "rows": rows}


def print_soak(out: dict) -> None:
    """The soak's table and its checks, readable (the JSON has everything)."""
    print(f"soak: {out['minutes']:g} min real time, closed loop at {out['airspeed_m_s']:.1f} m/s, "
          f"{out['load_processes']} busy processes, load average {out['machine']['load_average_before']} -> "
          f"{out['machine']['load_average_after']}")
    print(f"{'node':12s} {'RSS first':>10s} {'start':>8s} {'end':>8s} {'growth':>8s} {'MB/h':>8s} {'CPU %':>7s}  "
          f"bound {out['bound_mb_per_h']:g} MB/h (after {out['warmup_s']:g} s)")
    for name, n in out["nodes"].items():
        print(f"{name:12s} {n['rss_first_mb']:10.1f} {n['rss_start_mb']:8.1f} {n['rss_end_mb']:8.1f} "
              f"{n['growth_mb']:+8.2f} {n['growth_mb_per_h']:+8.2f} {n['cpu_percent']:7.1f}  "
              f"{'ok' if n['within_bound'] else 'ABOVE BOUND'}")
    print(f"steps {out['steps']}, overruns {out['overruns']} ({out['overruns_per_1000_steps'] or 0:.2f} per 1000), "
          f"late commands {out['late_commands']}, real-time factor {out['real_time_factor']}, longest pause "
          f"{out['longest_pause_s']} s, slipped {out['slipped_s']} s, tripped {out['tripped']}")
    print(f"recorded {out['recorded_total']} of {out['published_total']} published, lost {out['lost_messages']}")
    print("checks: " + ", ".join(f"{k} {'ok' if v else 'FAILED'}" for k, v in out["checks"].items())
          + f" -> {'bound met' if out['bound_met'] else 'BOUND NOT MET'}")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--model", help="model file (default: build bkwd1 into a temporary directory)")
    parser.add_argument("--duration", type=float, default=60.0, help="real-time run length, s")
    parser.add_argument("--lockstep-sim-s", type=float, default=10.0, help="lockstep run, simulated s")
    parser.add_argument("--rate-hz", type=float, default=1000.0)
    parser.add_argument("--airspeed-fraction", type=float, default=0.9, help="x the flutter speed")
    parser.add_argument("--priority", default="auto",
                        help="real_time_priority of every node (SCHED_RR; 0 = normal scheduling; auto: as "
                             "`vscl-rig up`, 20 in real time where permitted, 0 in lockstep)")
    parser.add_argument("--cpu-affinity", choices=("auto", "off"), default="auto",
                        help="as `vscl-rig up --cpu-affinity` (auto pins the nodes on 2-3 CPUs)")
    parser.add_argument("--monitor", choices=("compare", "on", "off"), default="compare",
                        help="compare: each run without and then with the flutter-test monitor (its CPU per "
                             "second of run, update latency, and what it costs the plant); on/off: one run")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--suite", choices=("timing", "recording", "pauses", "soak", "restarts"), default="timing",
                        help="what to measure (see the module docstring)")
    parser.add_argument("--load", type=int, default=None,
                        help="busy processes beside the rig (default 2 for recording and pauses, 0 for soak)")
    parser.add_argument("--flood-rates", default="2000,5000,10000,20000",
                        help="recording: message rates (per s) of the recorder flood")
    parser.add_argument("--flood-seconds", type=float, default=5.0, help="recording: seconds per flood rate")
    parser.add_argument("--flood-publishers", type=int, default=3,
                        help="recording: publishing processes of the flood (their rates add up)")
    parser.add_argument("--flood-only", action="store_true", help="recording: the flood only, not the rig run")
    parser.add_argument("--flood-worker", nargs=5, metavar=("RATE", "SECONDS", "INDEX", "COUNT", "START_AT"),
                        help=argparse.SUPPRESS)
    parser.add_argument("--restarts", type=int, default=30, help="restarts: how many controller restarts")
    parser.add_argument("--restart-timeout", type=float, default=20.0,
                        help="restarts: start a restart again that has not engaged after this many s")
    parser.add_argument("--restart-every-s", type=float, default=30.0, help="restarts: simulated s between them")
    parser.add_argument("--restart-transport", choices=("udp", "shm"), default="udp",
                        help="restarts: the restarted controller's transports (udp: the rig's; shm: the defaults)")
    parser.add_argument("--soak-minutes", type=float, default=30.0, help="soak: run length, minutes")
    parser.add_argument("--soak", type=float, metavar="SECONDS",
                        help="the soak suite for SECONDS of real time (--soak 1800: the 30-minute soak)")
    parser.add_argument("--soak-bound-mb-per-h", type=float, default=10.0,
                        help="soak: memory growth bound per node after the warm-up, MB/h (checked)")
    parser.add_argument("--soak-warmup-s", type=float, default=300.0,
                        help="soak: memory growth is measured from this long after the start (default 300 s: "
                             "imports, caches, and the 1000-message transient-local /diagnostics history of "
                             "each node, which fills in 200 s at 5 statuses/s)")
    parser.add_argument("--soak-sample-s", type=float, default=10.0, help="soak: RSS/CPU sampling period, s")
    args = parser.parse_args()
    if args.flood_worker:
        rate, seconds, index, count, start_at = args.flood_worker
        return flood_worker(float(rate), float(seconds), int(index), int(count), float(start_at))
    if args.soak is not None:
        args.suite, args.soak_minutes = "soak", args.soak / 60.0
    if args.load is None:
        args.load = 0 if args.suite in ("soak", "restarts") else 2
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    if "ROS_DOMAIN_ID" in os.environ:
        return _run(args)
    import domain_coordinator  # a ROS_DOMAIN_ID of its own: other rigs and tests on this machine stay out

    with domain_coordinator.domain_id() as domain_id:
        os.environ["ROS_DOMAIN_ID"] = str(domain_id)
        return _run(args)


def _run(args) -> int:
    work = Path(tempfile.mkdtemp(prefix="bench_rig_"))
    from vscl_rig.model.modelfile import load_plant_model, save_plant_model

    model_file = args.model
    if model_file is None:
        from vscl_rig.model.build import build_plant_model

        model_file = str(work / "bkwd1.npz")
        save_plant_model(build_plant_model(REPO / "config" / "plates" / "bkwd1.yaml"), model_file)
    model = load_plant_model(model_file)
    airspeed = args.airspeed_fraction * (model.flutter_speed_m_s or model.airspeed_range_m_s[1])
    args.priority = None if args.priority == "auto" else int(args.priority)
    machine = {"cpus": os.cpu_count(), "load_average_before": os.getloadavg()}
    if args.suite != "timing":
        if args.suite == "recording":
            rig = None if args.flood_only else run_recording(model_file, airspeed, args.duration, work, args.load)
            out = {"rig": rig, "flood": run_flood(work, [float(r) for r in args.flood_rates.split(",")],
                                                  args.flood_seconds, args.load, args.flood_publishers)}
        elif args.suite == "restarts":
            out = run_restarts(model_file, airspeed, args.restarts, args.restart_every_s, work, args.load,
                               args.restart_transport, args.restart_timeout)
        elif args.suite == "pauses":
            out = run_pauses(model_file, airspeed, args.duration, work, args.load)
        else:
            out = run_soak(model_file, airspeed, args.soak_minutes, work, args.load, args.soak_bound_mb_per_h,
                           args.soak_warmup_s, args.soak_sample_s)
        machine["load_average_after"] = os.getloadavg()
        report = {"suite": args.suite, "machine": machine, "model": model.plate_name,
                  "airspeed_m_s": airspeed, "flutter_speed_m_s": model.flutter_speed_m_s, **out}
        if args.suite == "soak" and not args.json:
            print_soak(report)
        else:
            print(json.dumps(report, indent=1))
        return 0 if report.get("bound_met", True) else 1
    variants = {"compare": (False, True), "on": (True,), "off": (False,)}[args.monitor]
    runs = {}
    for monitor in variants:  # interleaved: without, then with the monitor
        rt = run_real_time(model_file, airspeed, args.duration, args.rate_hz, work, args.priority,
                           args.cpu_affinity, monitor)
        ls = run_lockstep(model_file, airspeed, args.lockstep_sim_s, args.rate_hz, work, args.priority,
                          args.cpu_affinity, monitor)
        runs["with_monitor" if monitor else "without_monitor"] = {"real_time": rt, "lockstep": ls}
    result = {"machine": {"cpus": os.cpu_count(), "load_average": os.getloadavg()},
              "real_time_priority": args.priority, "cpu_affinity": args.cpu_affinity,
              "model": model.plate_name, "airspeed_m_s": airspeed, **next(iter(runs.values())), "runs": runs}
    if args.json:
        print(json.dumps(result, indent=1))
        return 0
    priority = "auto" if args.priority is None else args.priority
    print(f"model {model.plate_name}, airspeed {airspeed:.1f} m/s, load average {os.getloadavg()}, "
          f"real_time_priority {priority}, cpu_affinity {args.cpu_affinity}")
    for name, run in runs.items():
        rt, ls = run["real_time"], run["lockstep"]
        print(f"== {name.replace('_', ' ')}")
        print(f"real time {rt['rate_hz']:g} Hz over {rt['duration_s']:.1f} s simulated "
              f"(priority {rt['real_time_priority']}):")
        keys = ("achieved_rate_hz", "rate_error_percent", "drift_ms", "max_lag_ms", "jitter_p50_us",
                "jitter_p99_us", "jitter_max_us", "overruns", "longest_gap_ms", "latency_p50_ms",
                "latency_p99_ms", "latency_max_ms", "late_commands", "steps", "max_abs_tip_m",
                "max_abs_command_v")
        for key in keys:
            print(f"  {key:22s} {rt[key]:.4g}")
        print(f"  {'tripped':22s} {rt['tripped']}")
        for node, cpu in rt["cpu_percent"].items():
            print(f"  cpu {node:18s} {cpu:.1f} %")
        print(f"lockstep: {ls['sim_time_s']:.2f} s simulated in {ls['wall_time_s']:.2f} s wall = "
              f"{ls['speed_x_real_time']:.2f} x real time ({ls['steps_per_s']:.0f} steps/s)")
        print("  CPU per step: " + ", ".join(f"{n} {us:.0f} us" for n, us in ls["cpu_us_per_step"].items())
              + f" (total {sum(ls['cpu_us_per_step'].values()):.0f} us on {os.cpu_count()} cores)")
        for label, r in (("real time", rt), ("lockstep", ls)):
            m = r.get("monitor")
            if m:
                print(f"  monitor ({label}): CPU {m['cpu_s_per_wall_s']:.3f} s per s of run "
                      f"({m['cpu_s_per_sim_s']:.3f} s per simulated s), {m['updates']} updates, latency p50 "
                      f"{m['latency_p50_ms']:.0f} ms / max {m['latency_max_ms']:.0f} ms (identification p50 "
                      f"{m['compute_p50_ms']:.0f} ms / max {m['compute_max_ms']:.0f} ms), "
                      f"skipped windows {m['skipped_windows']}")
    if len(runs) == 2:
        a, b = runs["without_monitor"], runs["with_monitor"]
        print("with / without the monitor: "
              f"plant jitter p99 {b['real_time']['jitter_p99_us'] / a['real_time']['jitter_p99_us']:.2f} x, "
              f"loop latency p99 {b['real_time']['latency_p99_ms'] / a['real_time']['latency_p99_ms']:.2f} x, "
              f"overruns {a['real_time']['overruns']} -> {b['real_time']['overruns']}, lockstep speed "
              f"{b['lockstep']['speed_x_real_time'] / a['lockstep']['speed_x_real_time']:.2f} x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
