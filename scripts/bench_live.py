#!/usr/bin/env python3
"""Benchmark what the live view costs the rig: plant timing with and without the Foxglove bridge and
the console, each with a client connected.

Variants, run interleaved (``--repeats`` rounds of each, so that the machine's drift hits all alike):

- ``none``: the rig alone (as scripts/bench_rig.py runs it);
- ``foxglove``: ``--foxglove`` with a protocol client (``websockets``) subscribed to every channel;
- ``console``: ``--console`` with headless Debian chromium (selenium) showing the page;
- ``both``: both servers and both clients.

Real time: closed loop at ``--airspeed-fraction`` x the flutter speed for ``--duration`` s; reported:
the plant's period jitter p50/p99, overruns, loop latency p99 (its own /diagnostics), CPU per process.
Lockstep (``--lockstep-sim-s``): speed as a multiple of real time, none vs both. Nothing is asserted.
Example::

    .venv/bin/python scripts/bench_live.py --model out/models/bkwd1.npz --duration 20 --repeats 2 --json
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import os
import shutil
import socket
import sys
import tempfile
import threading
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "scripts"))

from bench_rig import DiagnosticsWatcher, cpu_seconds, write_hold_profile  # noqa: E402

import vscl_rig.rig  # noqa: E402,F401 - one BLAS thread before numpy loads
from vscl_rig.rig.launcher import LaunchOptions, RigLauncher  # noqa: E402

VARIANTS = ("none", "foxglove", "console", "both")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class FoxgloveSubscriber:
    """A protocol client on its own thread subscribed to every advertised channel (counts messages)."""

    def __init__(self, url: str):
        self.url, self.messages, self.bytes = url, 0, 0
        self._stop = threading.Event()
        self.thread = threading.Thread(target=lambda: asyncio.run(self._main()), daemon=True)
        self.thread.start()

    async def _main(self) -> None:
        from websockets.asyncio.client import connect
        from websockets.typing import Subprotocol

        end = time.monotonic() + 60
        while True:
            try:
                ws = await connect(self.url, max_size=2**24,
                                   subprotocols=[Subprotocol("foxglove.sdk.v1"), Subprotocol("foxglove.websocket.v1")])
                break
            except OSError:
                if time.monotonic() > end:
                    raise
                await asyncio.sleep(0.2)
        subscribed: set[int] = set()
        while not self._stop.is_set():
            try:
                raw = await asyncio.wait_for(ws.recv(), 0.2)
            except TimeoutError:
                continue
            except Exception:  # noqa: BLE001 - the server went away
                return
            if isinstance(raw, str):
                msg = json.loads(raw)
                if msg.get("op") == "advertise":
                    subs = [{"id": c["id"], "channelId": c["id"]} for c in msg["channels"] if c["id"] not in subscribed]
                    subscribed.update(c["id"] for c in msg["channels"])
                    await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
            else:
                self.messages += 1
                self.bytes += len(raw)
        await ws.close()

    def close(self) -> None:
        self._stop.set()
        self.thread.join(5)


class ConsolePage:
    """Headless chromium showing the console (selenium)."""

    def __init__(self, url: str):
        from selenium import webdriver
        from selenium.webdriver.chrome.service import Service

        options = webdriver.ChromeOptions()
        chromium = shutil.which("chromium")
        if chromium is None:
            raise SystemExit("console: chromium is not installed (Debian package chromium)")
        options.binary_location = chromium
        for arg in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
                    "--window-size=1200,1000"):
            options.add_argument(arg)
        self.driver = webdriver.Chrome(service=Service(shutil.which("chromedriver")), options=options)
        self.driver.get(url)

    def frames(self) -> int:
        return int(self.driver.execute_script("return window.vsclConsole ? window.vsclConsole.frames : 0;"))

    def close(self) -> None:
        self.driver.quit()


SCHEDULING: dict = {}  # real_time_priority / cpu_affinity of every run (from the command line)


def _live_options(variant: str) -> dict:
    return {"foxglove_port": free_port() if variant in ("foxglove", "both") else None,
            "console_port": free_port() if variant in ("console", "both") else None, **SCHEDULING}


def _attach(launcher: RigLauncher) -> tuple[FoxgloveSubscriber | None, ConsolePage | None]:
    urls = launcher.live_urls(timeout_s=60)
    fox = FoxgloveSubscriber(urls["foxglove"]) if "foxglove" in urls else None
    page = ConsolePage(urls["console"]) if "console" in urls else None
    return fox, page


@contextlib.contextmanager
def live_rig(options: LaunchOptions):
    """The rig started with its live clients attached: (launcher, watcher, foxglove client, page);
    everything torn down on leaving."""
    launcher = RigLauncher(options)
    watcher = DiagnosticsWatcher()
    fox = page = None
    try:
        launcher.start()
        fox, page = _attach(launcher)
        yield launcher, watcher, fox, page
    finally:
        for client in (fox, page):
            if client is not None:
                client.close()
        watcher.close()
        launcher.stop()


def run_real_time(model_file: str, variant: str, airspeed_m_s: float, duration_s: float, work: Path) -> dict:
    profile = write_hold_profile(work / "rt.yaml", airspeed_m_s, duration_s + 3600.0)
    options = LaunchOptions(model_file=model_file, profile_file=str(profile), quiet=True,
                            log_dir=str(work / f"rt_{variant}_{time.monotonic_ns()}"), **_live_options(variant))
    with live_rig(options) as (launcher, watcher, fox, page):
        if not watcher.spin_until(lambda: watcher.plant("steps") > 0, 120):
            raise RuntimeError(f"the plant never started; logs in {launcher.log_dir}")
        watcher.spin_until(lambda: False, 2.0)
        steps0, overruns0 = watcher.plant("steps"), watcher.plant("overruns")
        cpu0 = {n: cpu_seconds(p.pid) for n, p in launcher.processes.items()}
        frames0 = page.frames() if page else 0
        t0 = time.monotonic()
        watcher.spin_until(lambda: time.monotonic() - t0 >= duration_s, duration_s + 5)
        elapsed = time.monotonic() - t0
        cpu1 = {n: cpu_seconds(p.pid) for n, p in launcher.processes.items()}
        last = dict(watcher.status.get("plant", {}))
        return {
            "variant": variant, "duration_s": elapsed,
            "jitter_p50_us": float(last["jitter_p50_us"]), "jitter_p99_us": float(last["jitter_p99_us"]),
            "latency_p99_ms": float(last["latency_p99_ms"]),
            "overruns_per_1000_steps": 1000.0 * (watcher.plant("overruns") - overruns0)
            / max(watcher.plant("steps") - steps0, 1),
            "cpu_percent": {n: round(100.0 * (cpu1[n] - cpu0[n]) / elapsed, 1) for n in cpu0},
            "foxglove_messages_per_s": fox.messages / elapsed if fox else None,
            "page_frames_per_s": (page.frames() - frames0) / elapsed if page else None,
        }


def run_lockstep(model_file: str, variant: str, airspeed_m_s: float, sim_s: float, work: Path) -> dict:
    profile = write_hold_profile(work / "ls.yaml", airspeed_m_s, sim_s)
    options = LaunchOptions(model_file=model_file, profile_file=str(profile), lockstep=True, quiet=True,
                            log_dir=str(work / f"ls_{variant}_{time.monotonic_ns()}"), **_live_options(variant))
    with live_rig(options) as (_launcher, watcher, _fox, _page):
        watcher.spin_until(lambda: watcher.plant("sim_time_s") >= 0.2 * sim_s, 3600)
        sim0, wall0 = watcher.plant("sim_time_s"), time.monotonic()
        watcher.spin_until(lambda: watcher.plant("sim_time_s") >= 0.95 * sim_s, 3600)
        sim1, wall1 = watcher.plant("sim_time_s"), time.monotonic()
    return {"variant": variant, "speed_x_real_time": (sim1 - sim0) / (wall1 - wall0)}


def _median(values):
    values = sorted(v for v in values if v is not None)
    return values[len(values) // 2] if values else None


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--model", required=True, help="model file (vscl-rig build)")
    parser.add_argument("--duration", type=float, default=20.0, help="real-time run length per variant, s")
    parser.add_argument("--repeats", type=int, default=2, help="interleaved rounds of every variant")
    parser.add_argument("--lockstep-sim-s", type=float, default=5.0, help="lockstep run, simulated s (0: skip)")
    parser.add_argument("--airspeed-fraction", type=float, default=0.9, help="x the flutter speed")
    parser.add_argument("--priority", default="auto",
                        help="real-time (SCHED_RR) priority of the rig's nodes: auto (as vscl-rig up) or 0-99")
    parser.add_argument("--cpu-affinity", choices=("auto", "off"), default="auto")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    SCHEDULING.update(real_time_priority=None if args.priority == "auto" else int(args.priority),
                      cpu_affinity=args.cpu_affinity)
    import domain_coordinator  # a ROS_DOMAIN_ID of its own: other rigs on this machine stay out

    with domain_coordinator.domain_id() as domain_id:
        os.environ["ROS_DOMAIN_ID"] = str(domain_id)
        os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        return _run(args)


def _run(args) -> int:
    from vscl_rig.model.modelfile import load_plant_model

    model = load_plant_model(args.model)
    airspeed = args.airspeed_fraction * model.flutter_speed_m_s
    runs, lockstep = [], []
    with tempfile.TemporaryDirectory(prefix="bench_live_") as tmp:
        work = Path(tmp)
        for r in range(args.repeats):
            for variant in VARIANTS:
                runs.append(run_real_time(args.model, variant, airspeed, args.duration, work))
                print(f"[bench_live] round {r + 1} {json.dumps(runs[-1])}", file=sys.stderr, flush=True)
            if args.lockstep_sim_s > 0:
                for variant in ("none", "both"):
                    lockstep.append(run_lockstep(args.model, variant, airspeed, args.lockstep_sim_s, work))
                    print(f"[bench_live] round {r + 1} {json.dumps(lockstep[-1])}", file=sys.stderr, flush=True)
    summary = {}
    for variant in VARIANTS:
        rs = [x for x in runs if x["variant"] == variant]
        cpu_names = sorted({n for x in rs for n in x["cpu_percent"]})
        summary[variant] = {
            "jitter_p50_us": _median([x["jitter_p50_us"] for x in rs]),
            "jitter_p99_us": _median([x["jitter_p99_us"] for x in rs]),
            "latency_p99_ms": _median([x["latency_p99_ms"] for x in rs]),
            "overruns_per_1000_steps": _median([x["overruns_per_1000_steps"] for x in rs]),
            "cpu_percent": {n: _median([x["cpu_percent"].get(n) for x in rs]) for n in cpu_names},
            "foxglove_messages_per_s": _median([x["foxglove_messages_per_s"] for x in rs]),
            "page_frames_per_s": _median([x["page_frames_per_s"] for x in rs]),
        }
    for variant in ("none", "both"):
        speeds = [x["speed_x_real_time"] for x in lockstep if x["variant"] == variant]
        if speeds:
            summary.setdefault("lockstep", {})[variant] = _median(speeds)
    base = summary["none"]
    for variant in VARIANTS[1:]:
        s = summary[variant]
        s["jitter_p99_ratio"] = s["jitter_p99_us"] / base["jitter_p99_us"] if base["jitter_p99_us"] else None
        s["plant_cpu_ratio"] = (s["cpu_percent"].get("plant", 0) / base["cpu_percent"]["plant"]
                                if base["cpu_percent"].get("plant") else None)
    if "lockstep" in summary and len(summary["lockstep"]) == 2:
        summary["lockstep"]["ratio_both_to_none"] = summary["lockstep"]["both"] / summary["lockstep"]["none"]
    out = {"airspeed_m_s": airspeed, "duration_s": args.duration, "repeats": args.repeats, "priority": args.priority,
           "cpu_affinity": args.cpu_affinity, "load_average": os.getloadavg(), "summary": summary,
           "runs": runs, "lockstep_runs": lockstep}
    if args.json:
        print(json.dumps(out, indent=1))
    else:
        for variant in VARIANTS:
            print(variant, json.dumps(summary[variant]))
        print("lockstep", json.dumps(summary.get("lockstep")))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
