"""The rig that loses nothing and fails safe, with real node processes: fault injection (scenario file
and /rig/fault), the rig's reaction recorded as events, lossless recording under load, refusal of
malformed commands, the tunnel envelope, a killed and restarted controller, a killed recorder.

Lockstep where the outcome must be deterministic; one rig run serves several faults. No timing is
asserted (scripts/bench_rig.py measures it).
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import yaml
from rig_fixtures import REPO, RIG_MODEL, SCENARIOS, run_rig_cli, stop_process, write_profile

from vscl_rig.analysis.bagio import read_bag
from vscl_rig.blas import limit_blas_threads

pytestmark = pytest.mark.ros
SC = SCENARIOS[RIG_MODEL]
DATA_TOPICS = ["/plant/state", "/plant/tip_displacement", "/sensor/voltage", "/controller/actuator_voltage",
               "/tunnel/airspeed"]


def _args(model_path, profile, tmp_path, *extra) -> list[str]:
    return ["--model", str(model_path), "--profile", str(profile), "--quiet", "--timeout", "600",
            "--log-dir", str(tmp_path / "logs"), "--param", f"plant.rate_hz={SC['rate_hz']}", *extra]


def _scenario(path, faults: list[dict]):
    path.write_text(yaml.safe_dump({"faults": faults}))
    return path


def _events(bag) -> list[dict]:
    return [json.loads(m.data) for _, m in bag.messages("/rig/events")]


def _wait_for_flushed(bag_dir, wanted, probe, timeout_s: float) -> bool:
    """Spin ``probe`` until the bag being written holds (in its flushed chunks) a /rig/events event
    for which ``wanted(event)`` is true."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        probe.spin(0.5)
        try:
            if any(wanted(e) for e in _events(read_bag(bag_dir))):
                return True
        except Exception:  # noqa: BLE001 - a bag whose first chunk is not out yet
            continue
    return False


def _stamps_ns(bag, topic) -> list[int]:
    return [m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec for _, m in bag.messages(topic)]


def _check_counts(result: dict, bag, foreign: dict[str, int] | None = None) -> None:
    """Every counted topic: recorded == published (+ ``foreign`` messages a test published itself),
    also in the bag's own custom data."""
    foreign = foreign or {}
    for topic, c in result["topics"].items():
        if c["published"] is None:
            continue
        if topic == "/diagnostics":
            # the four nodes' final statuses, published while they stop, can miss the recorder on an
            # overloaded host (seen: 4 of 524); every other status must be there
            assert c["published"] - 4 <= c["recorded"] <= c["published"], (topic, c)
        else:
            assert c["recorded"] == c["published"] + foreign.get(topic, 0), (topic, c)
    stored = json.loads(bag.custom_data["message_counts"])
    assert stored["queue_overflow"] == 0, stored
    for topic in DATA_TOPICS:
        assert stored["topics"][topic]["recorded"] == result["topics"][topic]["recorded"], topic


def test_lockstep_faults_below_flutter_recover_and_the_bag_holds_each_sample_once(rig_model, domain, tmp_path):
    """Nine faults in one lockstep run at 0.9 x flutter: each recovers (the refused set-point: held),
    every fault and outcome is an event in the bag, nothing lost, no sample twice."""
    path, model = rig_model
    v = 0.9 * model.flutter_speed_m_s
    faults = [
        {"id": "bias", "kind": "sensor_bias", "at_s": 0.3, "duration_s": 0.3, "bias_v": 2.0},
        {"id": "stuck_sensor", "kind": "sensor_stuck", "at_s": 0.9, "duration_s": 0.2},
        {"id": "burst", "kind": "sensor_noise_burst", "at_s": 1.4, "duration_s": 0.3, "rms_v": 1.0},
        {"id": "dropout", "kind": "sensor_dropout", "at_s": 2.0, "duration_s": 0.1},
        {"id": "stuck_actuator", "kind": "actuator_stuck", "at_s": 2.5, "duration_s": 0.2},
        {"id": "lost_patch", "kind": "actuator_lost", "at_s": 3.0, "duration_s": 0.3},
        {"id": "low_saturation", "kind": "actuator_saturation", "at_s": 3.6, "duration_s": 0.5, "limit_v": 20.0},
        {"id": "gust", "kind": "tunnel_gust", "at_s": 4.3, "duration_s": 0.3, "delta_m_s": 10.0},
        {"id": "beyond_range", "kind": "setpoint", "at_s": 4.9, "value_m_s": 1.5 * model.airspeed_range_m_s[1]},
    ]
    scenario = _scenario(tmp_path / "faults.yaml", faults)
    profile = write_profile(tmp_path / "hold.yaml", v, [{"hold": {"duration_s": 6.5}}])
    bag_dir = tmp_path / "bag"
    code, result, stderr = run_rig_cli(_args(path, profile, tmp_path, "--lockstep", "--record", str(bag_dir),
                                             "--faults", str(scenario)), dict(os.environ), timeout_s=700)
    assert code == 0, stderr
    outcomes = {fid: f["outcome"] for fid, f in result["faults"].items()}
    print("\noutcomes:", outcomes, "\nlost:", result["lost_messages"], "topics:", result["topics"])
    expected = {f["id"]: "recovered" for f in faults}
    expected["beyond_range"] = "held"
    assert outcomes == expected
    assert not result["tripped"] and result["refused_messages"] >= 1
    assert result["discovery"] == "localhost" and result["time_policy"] == "lockstep"
    assert result["lost_messages"] == 0 and result["published_counts_exact"]

    bag = read_bag(bag_dir)
    assert not bag.recovered
    _check_counts(result, bag)
    n_steps = result["steps"]
    for topic in DATA_TOPICS:  # one message per step and topic, none twice (no start-up re-sends)
        stamps = _stamps_ns(bag, topic)
        assert len(stamps) == len(set(stamps)), (topic, len(stamps) - len(set(stamps)))
        assert stamps[0] == 0 and len(stamps) >= n_steps - 1, topic
    tips = [m.point.z for _, m in bag.messages("/plant/tip_displacement")]
    assert np.all(np.isfinite(tips)) and max(abs(t) for t in tips) < 0.01
    events = _events(bag)
    for f in faults:
        kinds = {e["event"] for e in events if e.get("id") == f["id"]}
        assert {"fault_start", "outcome"} <= kinds, (f["id"], kinds)
    refused = [e for e in events if e["event"] == "refused"]
    assert [e["id"] for e in refused] == ["beyond_range"] and "m/s" in refused[0]["reason"]


def test_lockstep_lost_patch_above_flutter_trips_safely(rig_model, domain, tmp_path):
    """Zero authority at 1.1 x flutter: the plate flutters, the tunnel trips, nothing is NaN, the bag is whole."""
    path, model = rig_model
    v = 1.1 * model.flutter_speed_m_s
    scenario = _scenario(tmp_path / "faults.yaml", [{"id": "lost", "kind": "actuator_lost", "at_s": 0.5}])
    profile = write_profile(tmp_path / "hold.yaml", v, [{"hold": {"duration_s": 30.0}}])
    bag_dir = tmp_path / "bag"
    code, result, stderr = run_rig_cli(_args(path, profile, tmp_path, "--lockstep", "--record", str(bag_dir),
                                             "--faults", str(scenario)), dict(os.environ), timeout_s=700)
    assert code == 0, stderr
    print("\nresult:", {k: result[k] for k in ("tripped", "trip_time_s", "trip_reason", "faults", "lost_messages")})
    assert result["tripped"] and result["trip_time_s"] > 0.5
    assert result["faults"]["lost"]["outcome"] == "tripped"
    bag = read_bag(bag_dir)
    _check_counts(result, bag)
    tips = [m.point.z for _, m in bag.messages("/plant/tip_displacement")]
    assert np.all(np.isfinite(tips))
    events = _events(bag)
    assert any(e["event"] == "trip" for e in events)
    assert any(e["event"] == "outcome" and e["outcome"] == "tripped" for e in events)


def test_up_refuses_unsafe_profiles_and_bad_fault_files_in_one_line(rig_model, tmp_path):
    path, model = rig_model
    vf = model.flutter_speed_m_s
    verified = model.closed_loop_verified_max_m_s
    cases = [
        (write_profile(tmp_path / "a.yaml", 150.0, [{"ramp": {"to_m_s": verified + 10.0, "rate_m_s2": 5.0}}]), [],
         "verified closed-loop range"),
        (write_profile(tmp_path / "b.yaml", 150.0, [{"ramp": {"to_m_s": 1.05 * vf, "rate_m_s2": 5.0}}]),
         ["--open-loop"], "open-loop flutter speed"),
    ]
    bad = _scenario(tmp_path / "bad.yaml", [{"kind": "sensor_bias", "at_s": 1.0, "bias_v": "big"}])
    cases.append((write_profile(tmp_path / "c.yaml", 150.0, [{"hold": {"duration_s": 1.0}}]),
                  ["--faults", str(bad)], "faults[0].bias_v='big'"))
    # a silent sensor in lockstep would leave the plant waiting for samples that never come: refused
    # before the start (real time only; mode zero works in lockstep, see the nine-fault test)
    silent = _scenario(tmp_path / "silent.yaml", [{"kind": "sensor_dropout", "at_s": 1.0, "duration_s": 0.1,
                                                   "mode": "silent"}])
    cases.append((write_profile(tmp_path / "d.yaml", 150.0, [{"hold": {"duration_s": 1.0}}]),
                  ["--lockstep", "--faults", str(silent)], "faults[0].mode='silent': not in lockstep"))
    for profile, extra, message in cases:
        proc = subprocess.run([sys.executable, "-m", "vscl_rig.cli", "up", "--model", str(path), "--profile",
                               str(profile), "--quiet", *extra], capture_output=True, text=True, cwd=REPO,
                              timeout=120)
        assert proc.returncode == 2, (extra, proc.stderr)
        lines = proc.stderr.strip().splitlines()
        assert len(lines) == 1 and message in lines[0] and "Traceback" not in proc.stderr, proc.stderr


def _busy(n: int) -> list[subprocess.Popen]:
    """Load generator: ``n`` processes spinning at 100 % CPU (numpy matrix products)."""
    code = "import numpy as np\na = np.random.rand(200, 200)\nwhile True:\n    a = a @ a; a /= np.abs(a).max()\n"
    env = limit_blas_threads(dict(os.environ), force=True)
    return [subprocess.Popen([sys.executable, "-c", code], env=env) for _ in range(n)]


def test_real_time_under_load_records_everything_and_refuses_malformed_commands(rig_model, domain, tmp_path):
    """Real time (slip) with two busy processes beside the rig, set-point mode: malformed and unsafe
    messages on every command topic are refused and reported, never applied; recorded == published
    (before the rig's 50 ms heartbeat, 1 and 86 of about 5 300 tip-displacement messages were lost in
    2 of 4 runs: see docs/rig.md, "Lossless recording: where messages were lost")."""
    from geometry_msgs.msg import Vector3Stamped, WrenchStamped
    from rig_fixtures import Probe
    from std_msgs.msg import Float64, String

    from vscl_rig.rig import topics
    from vscl_rig.rig.wire import JointStateEncoder

    path, model = rig_model
    v0 = 0.9 * model.flutter_speed_m_s
    bag_dir = tmp_path / "bag"
    load = _busy(2)
    probe = Probe(domain, ["/diagnostics"])
    pubs = {name: topics.create_publisher(probe.node, name) for name in
            (topics.AIRSPEED_SETPOINT, topics.TIP_FORCE, topics.TIP_IMPULSE, topics.ACTUATOR_VOLTAGE, topics.RIG_FAULT)}
    cmd = [sys.executable, "-m", "vscl_rig.cli", "up", "--model", str(path), "--no-profile", "--quiet", "--json",
           "--record", str(bag_dir), "--log-dir", str(tmp_path / "logs"), "--timeout", "300",
           "--param", f"tunnel.initial_airspeed_m_s={v0}"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=REPO)
    sent: dict[str, int] = {}
    try:
        assert probe.wait_for(lambda: int(probe.diag("plant", "steps", "0")) > 2000, 300), probe.diagnostics
        assert pubs[topics.AIRSPEED_SETPOINT].get_subscription_count() >= 2  # the tunnel and the recorder
        bad_setpoints = [math.nan, math.inf, -5.0, 1e6, model.closed_loop_verified_max_m_s + 20.0]
        for value in bad_setpoints:
            pubs[topics.AIRSPEED_SETPOINT].publish(Float64(data=value))
        sent[topics.AIRSPEED_SETPOINT] = len(bad_setpoints)
        forces = []
        for fz, frame, fx in ((math.nan, "", 0.0), (1e9, "", 0.0), (5.0, "map", 0.0), (5.0, "", 3.0)):
            w = WrenchStamped()
            w.header.frame_id, w.wrench.force.z, w.wrench.force.x = frame, fz, fx
            forces.append(w)
        for w in forces:
            pubs[topics.TIP_FORCE].publish(w)
        sent[topics.TIP_FORCE] = len(forces)
        impulses = []
        for jz in (math.inf, 1e4):
            m = Vector3Stamped()
            m.vector.z = jz
            impulses.append(m)
        for m in impulses:
            pubs[topics.TIP_IMPULSE].publish(m)
        sent[topics.TIP_IMPULSE] = len(impulses)
        rogue = JointStateEncoder([f"afc_actuator{j + 1}" for j in range(model.n_actuators)])
        wrong_size = JointStateEncoder(["a", "b", "c"][: model.n_actuators + 1])
        pubs[topics.ACTUATOR_VOLTAGE].publish(rogue.encode(10**9, np.full(model.n_actuators, 1e7)))
        pubs[topics.ACTUATOR_VOLTAGE].publish(rogue.encode(10**9, np.full(model.n_actuators, math.nan)))
        pubs[topics.ACTUATOR_VOLTAGE].publish(wrong_size.encode(10**9, np.zeros(model.n_actuators + 1)))
        sent[topics.ACTUATOR_VOLTAGE] = 3
        for text in ("not json", json.dumps({"kind": "bogus"}), json.dumps({"kind": "sensor_bias", "bias_v": "x"})):
            pubs[topics.RIG_FAULT].publish(String(data=text))
        sent[topics.RIG_FAULT] = 3
        probe.spin(4.0)
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=120)
    finally:
        stop_process(proc)
        for p in load:
            p.kill()
            p.wait()
        probe.close()
    assert proc.returncode == 130, err[-2000:]
    result = json.loads(out)
    print("\nunder load:", {k: result[k] for k in ("lost_messages", "refused_messages", "max_airspeed_m_s",
                                                  "time_policy", "real_time_factor", "longest_pause_s", "slipped_s",
                                                  "overruns", "recorder_queue_overflow")})
    print("topics:", result["topics"])
    assert result["tripped"] is False and result["max_airspeed_m_s"] == pytest.approx(v0)  # no set-point applied
    # the summary's count comes from the nodes' last statuses the launcher saw (a final one may be missed
    # on an overloaded host); the events in the bag are the exact record
    assert 0 < result["refused_messages"] <= sum(sent.values()), (result["refused_messages"], sent)
    assert result["time_policy"] == "slip" and result["discovery"] == "localhost"
    bag = read_bag(bag_dir)
    stored = json.loads(bag.custom_data["message_counts"])
    print("recorder:", {k: stored.get(k) for k in ("middleware_lost", "queue_overflow", "queue_high_water")})
    _check_counts(result, bag, foreign={topics.ACTUATOR_VOLTAGE: sent[topics.ACTUATOR_VOLTAGE]})
    assert result["lost_messages"] <= 4  # at most the final statuses (see _check_counts); data: none
    refused: dict[str, int] = {}  # topic -> refused messages
    for e in _events(bag):
        if e["event"] == "refused":
            refused[e["topic"]] = refused.get(e["topic"], 0) + 1
    assert refused == sent, refused
    forces_in_bag = bag.messages(topics.TIP_FORCE)
    assert len(forces_in_bag) == len(forces)  # recorded as sent (the bag shows what was refused)


def test_real_time_silent_sensor_and_controller_restart_are_bumpless_and_a_killed_recorder_leaves_a_readable_bag(
        rig_model, domain, tmp_path):
    """Real time at 0.9 x flutter, faults injected on /rig/fault while it runs: the sensor falls silent
    for 0.2 s (recovered, re-engaged bumplessly); the controller is killed and started again (its
    observer starts from live data, the command is ramped in: no voltage spike); once it is back, the
    recorder is killed: the rig carries on, the bag is readable up to its last flushed chunk."""
    from rig_fixtures import Probe
    from std_msgs.msg import String

    from vscl_rig.rig import topics

    path, model = rig_model
    v0 = 0.9 * model.flutter_speed_m_s
    bag_dir = tmp_path / "bag"
    probe = Probe(domain, ["/diagnostics", "/rig/events"])
    fault_pub = topics.create_publisher(probe.node, topics.RIG_FAULT)
    cmd = [sys.executable, "-m", "vscl_rig.cli", "up", "--model", str(path), "--no-profile", "--quiet", "--json",
           "--record", str(bag_dir), "--log-dir", str(tmp_path / "logs"), "--timeout", "600",
           "--param", f"tunnel.initial_airspeed_m_s={v0}"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=REPO)

    def outcome(fault_id):
        return next((json.loads(m.data)["outcome"] for m in probe.messages["/rig/events"]
                     if json.loads(m.data).get("id") == fault_id and json.loads(m.data)["event"] == "outcome"), None)

    try:
        assert probe.wait_for(lambda: int(probe.diag("plant", "steps", "0")) > 1500, 300), probe.diagnostics
        # a silent sensor first (real time only): no samples for 0.2 s, the controller's watchdog and the
        # plant's command timeout act, its observer is reset by the gap and re-engages bumplessly
        fault_pub.publish(String(data=json.dumps({"id": "dropout", "kind": "sensor_dropout", "mode": "silent",
                                                  "duration_s": 0.2})))
        assert probe.wait_for(lambda: outcome("dropout") is not None, 120), probe.diagnostics
        fault_pub.publish(String(data=json.dumps({"id": "restart", "kind": "controller_restart", "down_s": 0.3})))
        assert probe.wait_for(lambda: outcome("restart") is not None, 400), probe.diagnostics
        # the re-engagement in a flushed chunk of the bag before the kill: a fixed wait is not enough, the
        # recorder's writer (at the restarted controller's start-up priority) had fallen 2.5 s behind once
        assert _wait_for_flushed(bag_dir, lambda e: e["event"] == "engage" and e["reason"] == "restart",
                                 probe, 120), "the restarted controller's engagement never reached the bag"
        fault_pub.publish(String(data=json.dumps({"id": "recorder", "kind": "recorder_kill"})))
        assert probe.wait_for(lambda: outcome("recorder") is not None, 120)
        probe.spin(1.0)
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=120)
    finally:
        stop_process(proc)
        probe.close()
    assert proc.returncode == 130, err[-2000:]
    result = json.loads(out)
    print("\nresult:", {k: result[k] for k in ("faults", "tripped", "recorder_killed", "lost_messages",
                                                  "published_counts_exact", "longest_pause_s", "slipped_s",
                                                  "node_exit_codes")})
    assert not result["tripped"] and result["recorder_killed"]
    assert result["faults"]["restart"]["outcome"] == "recovered", result["faults"]
    assert result["faults"]["dropout"]["outcome"] == "recovered", result["faults"]
    assert result["node_exit_codes"]["recorder"] == -signal.SIGKILL
    assert all(result["node_exit_codes"][n] == 0 for n in ("plant", "sensor", "controller", "tunnel"))
    assert not result["published_counts_exact"]  # the killed controller's last counts are up to 0.2 s old
    bag = read_bag(bag_dir)
    assert bag.recovered  # killed: no footer, read up to the last complete chunk
    cmds = np.array([(m.header.stamp.sec + m.header.stamp.nanosec * 1e-9, abs(m.position).max())
                     for _, m in bag.messages("/controller/actuator_voltage")])
    gap = int(np.argmax(np.diff(cmds[:, 0])))
    t_kill, t_back = cmds[gap, 0], cmds[gap + 1, 0]
    before = cmds[(cmds[:, 0] > t_kill - 1.0) & (cmds[:, 0] <= t_kill), 1]
    # the restarted controller's engagement, as recorded: 0 V until it has an airspeed (its schedule)
    # and then while its observer converges on the live samples (warmup_s of simulation time from the
    # first sample it runs on), then the command ramped in
    all_engage = [e for e in _events(bag) if e["event"] == "engage"]
    engage = [e for e in all_engage if e["reason"] == "restart"]
    assert len(engage) == 1, all_engage
    t_engage, warmup_s = engage[0]["t_s"], engage[0]["warmup_s"]
    after = cmds[(cmds[:, 0] >= t_engage) & (cmds[:, 0] < t_engage + 0.5), 1]  # warm-up, ramp-in and on
    new = cmds[cmds[:, 0] >= t_back]
    in_warmup = new[new[:, 0] < t_engage + warmup_s - 1e-6, 1]
    print(f"controller gone {t_kill:.3f}-{t_back:.3f} s (engaged at {t_engage:.3f} s); max |u| before "
          f"{before.max():.1f} V, first 0.5 s after engaging {after.max():.1f} V; {in_warmup.size} commands before "
          f"the end of the warm-up, first commands {new[:6, 1]}")
    assert t_kill < t_engage
    # the fault ends when the restarted controller engages (reported by it, in simulation time)
    assert result["faults"]["restart"]["end_s"] == pytest.approx(t_engage)
    bound = max(1.5 * before.max(), 0.05 * model.voltage_limit_v)
    assert after.size > 100
    # observer only while it converges (in real time a backlog right after the start may leave no
    # command of the warm-up published: only the newest of a backlog is), then ramped in: within the
    # no-spike bound scaled by the authority of the ramp at each command's stamp
    assert np.all(in_warmup == 0.0)
    ramp_s = engage[0]["ramp_s"]
    ramping = new[new[:, 0] < t_engage + warmup_s + ramp_s]
    authority = np.clip((ramping[:, 0] - t_engage - warmup_s) / ramp_s, 0.0, 1.0) if ramp_s > 0 else 1.0
    assert np.all(ramping[:, 1] <= authority * bound + 1e-9)
    assert 0.0 < after.max() <= bound  # back in the loop, no spike
    events = [json.loads(m.data) for m in probe.messages["/rig/events"]]
    assert any(e.get("id") == "restart" and e["event"] == "fault_start" for e in events)
    # the silent dropout: a gap of about 0.2 s in the recorded samples, then an observer reset and a
    # bumpless re-engagement (the gap is longer than the controller's reset gap, watchdog_timeout_s)
    start = next(e["t_s"] for e in _events(bag) if e.get("id") == "dropout" and e["event"] == "fault_start")
    samples = np.array(_stamps_ns(bag, "/sensor/voltage")) * 1e-9
    around = samples[(samples > start - 0.5) & (samples < start + 1.0)]
    print(f"silent dropout at {start:.3f} s: longest sample gap {np.diff(around).max():.3f} s; engagements "
          f"{[(e['reason'], round(e['t_s'], 3)) for e in all_engage]}")
    assert 0.19 <= np.diff(around).max() <= 0.25
    assert any(e["reason"] == "observer_reset" and start < e["t_s"] < start + 0.5 for e in all_engage)


def test_a_restarted_controller_that_does_not_engage_in_time_is_started_again(rig_model, domain, tmp_path):
    """The launcher's restart supervisor on real processes: with a timeout (0.3 s) shorter than any
    controller's start-up (2 s or more here), the restarted controller is killed and started once
    more; that second start is the last (``--restart-attempts 2``): it is left running, engages when
    it is up, and the fault recovers. Each step is an event in the bag; the killed start does not
    count as a died node."""
    path, model = rig_model
    v = 0.9 * model.flutter_speed_m_s
    scenario = _scenario(tmp_path / "faults.yaml",
                         [{"id": "restart", "kind": "controller_restart", "at_s": 1.0, "down_s": 0.2}])
    profile = write_profile(tmp_path / "hold.yaml", v, [{"hold": {"duration_s": 20.0}}])
    bag_dir = tmp_path / "bag"
    code, result, stderr = run_rig_cli(_args(path, profile, tmp_path, "--record", str(bag_dir), "--faults",
                                             str(scenario), "--restart-timeout", "0.3", "--restart-attempts", "2"),
                                       dict(os.environ), timeout_s=600)
    assert code == 0, stderr[-3000:]
    assert not result["tripped"] and result["node_exit_codes"]["controller"] == 0
    events = [e for e in _events(read_bag(bag_dir)) if e.get("id") == "restart"]
    assert result["faults"]["restart"]["outcome"] == "recovered", (result["faults"], events)
    steps = [(e["event"], e.get("attempt")) for e in events if e["event"].startswith("restart_")]
    assert steps == [("restart_retry", 1), ("restart_last_attempt", 2)], events
    assert all("not engaged 0.3 s after start" in e["reason"] for e in events if e["event"].startswith("restart_"))
    ends = [e for e in events if e["event"] == "fault_end"]  # the second start engaged, after the retry
    retry = next(e for e in events if e["event"] == "restart_retry")
    assert len(ends) == 1 and ends[0]["t_s"] > retry["t_s"], events


def test_sigterm_ends_a_real_time_rig_under_load_within_the_bound(rig_model, domain, tmp_path):
    """SIGTERM to `vscl-rig up` of a real-time rig (recording) beside two busy processes: the launcher
    ends with 130 and a summary, and every node process it started is gone within the bound (the
    nodes' stop, SIGINT 8 s + SIGTERM 3 s + SIGKILL, then the recorder's drain), none of them left
    under real-time scheduling on the way."""
    from rig_fixtures import Probe

    from vscl_rig.rig.core import scheduling

    path, model = rig_model
    load = _busy(2)
    probe = Probe(domain, ["/diagnostics"])
    cmd = [sys.executable, "-m", "vscl_rig.cli", "up", "--model", str(path), "--no-profile", "--quiet", "--json",
           "--record", str(tmp_path / "bag"), "--log-dir", str(tmp_path / "logs"), "--timeout", "300",
           "--param", f"tunnel.initial_airspeed_m_s={0.9 * model.flutter_speed_m_s}"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=REPO)
    nodes: dict[int, int | None] = {}
    try:
        assert probe.wait_for(lambda: int(probe.diag("plant", "steps", "0")) > 1000, 300), probe.diagnostics
        nodes = {pid: scheduling.start_ticks(pid) for pid in scheduling.descendants(proc.pid)}
        real_time = {pid: len(scheduling.real_time_threads(pid)) for pid in nodes}
        t0 = time.monotonic()
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=200)
        launcher_s = time.monotonic() - t0
        while any(scheduling.process_alive(pid, t) for pid, t in nodes.items()) and time.monotonic() - t0 < 200:
            time.sleep(0.05)
        gone_s = time.monotonic() - t0
        left = [pid for pid, t in nodes.items() if scheduling.process_alive(pid, t)]
    finally:
        stop_process(proc)
        for p in load:
            p.kill()
            p.wait()
        probe.close()
    result = json.loads(out)
    print(f"\n{len(nodes)} node processes ({sum(1 for n in real_time.values() if n)} with real-time threads); "
          f"launcher ended after {launcher_s:.1f} s, every node gone after {gone_s:.1f} s; exit codes "
          f"{result['node_exit_codes']}, lost {result['lost_messages']}")
    assert proc.returncode == 130, err[-2000:]
    assert len(nodes) == 5 and not left
    bound_s = 8.0 + 3.0 + 5.0 + 15.0  # the nodes' escalation, then the recorder (drain_max_s 3 s, bag close)
    assert gone_s <= bound_s
    assert result["end_reason"] == "interrupted" and result["steps"] > 1000


def test_a_start_that_cannot_complete_ends_with_what_it_waited_for(rig_model, domain, tmp_path):
    """A plant that waits for /clock subscribers that never come (real time): `vscl-rig up` ends after
    --startup-timeout with exit code 5 and one error line naming what the plant waited for."""
    path, model = rig_model
    t0 = time.monotonic()
    code, result, stderr = run_rig_cli(
        ["--model", str(path), "--no-profile", "--quiet", "--timeout", "300", "--startup-timeout", "20",
         "--log-dir", str(tmp_path / "logs"), "--param", "plant.clock_min_subscribers=5"],
        dict(os.environ), timeout_s=200)
    elapsed = time.monotonic() - t0
    print(f"\nexit {code} after {elapsed:.1f} s: {stderr.strip()}")
    assert code == 5, stderr
    assert result["end_reason"] == "start_failed" and "plant: waiting for subscribers" in result["start_failure"]
    lines = [line for line in stderr.splitlines() if "error:" in line]
    assert len(lines) == 1 and "did not start within 20 s" in lines[0] and "Traceback" not in stderr
    assert all(c is not None for c in result["node_exit_codes"].values())
    assert elapsed < 20.0 + 16.0 + 60.0  # the bound, the nodes' stop, the start-up of the processes


@pytest.mark.parametrize("lockstep", [False, True], ids=["real_time", "lockstep"])
def test_a_plant_started_alone_ends_after_its_prestart_timeout_naming_what_it_waited_for(
        rig_model, domain, tmp_path, lockstep):
    """The plant started alone (as with `ros2 run`, no tunnel, no subscribers): it does not wait for
    ever but ends after ``prestart_timeout_s`` with exit code 5 and one error line naming the airspeed
    and the subscribers it waited for."""
    from vscl_rig.rig.launcher import node_command

    path, _ = rig_model
    args = ["--ros-args", "-p", f"model_file:={path}", "-p", "prestart_timeout_s:=3.0",
            "-p", "start_min_subscribers:=2", "-p", f"lockstep:={'true' if lockstep else 'false'}"]
    t0 = time.monotonic()
    proc = subprocess.run(node_command("plant") + args, capture_output=True, text=True, timeout=120)
    elapsed = time.monotonic() - t0
    print(f"\nexit {proc.returncode} after {elapsed:.1f} s: {proc.stderr.strip()[-600:]}")
    assert proc.returncode == 5, proc.stderr
    lines = [line for line in proc.stderr.splitlines() if "error:" in line]
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    line = lines[0]
    assert "did not start within 3 s (prestart_timeout_s)" in line
    assert "the first airspeed on /tunnel/airspeed" in line
    assert "/plant/state: 0 of 2 subscribers" in line and "/plant/tip_displacement: 0 of 2 subscribers" in line
    if lockstep:
        assert "the first command on /controller/actuator_voltage" in line
    assert elapsed < 3.0 + 60.0  # the bound, the process's start (imports, model file) on a loaded host
