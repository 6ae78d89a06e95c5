"""The rig with real rclpy node processes over DDS (end to end).

Each test gets its own ROS_DOMAIN_ID (LOCALHOST discovery) and tears its processes down. The model is
``rig_fixtures.RIG_MODEL`` (bkwd1 from ``vscl-rig build``; "synthetic" switches to the test fixture).
No timing is asserted here (scripts/bench_rig.py measures it).
"""

from __future__ import annotations

import json
import math
import signal
import subprocess
import sys
from typing import Any

import numpy as np
import pytest
from rig_fixtures import (
    REPO,
    RIG_MODEL,
    SCENARIOS,
    Probe,
    run_rig_cli,
    stop_process,
    write_profile,
)

from vscl_rig.model.aeroelastic.plant import zoh
from vscl_rig.model.modelfile import file_sha256
from vscl_rig.rig import topics
from vscl_rig.rig.launcher import LaunchOptions, RigLauncher

pytestmark = pytest.mark.ros
SC = SCENARIOS[RIG_MODEL]


def _common_args(model_path, profile, tmp_path) -> list[str]:
    return ["--model", str(model_path), "--profile", str(profile), "--quiet", "--timeout", "900",
            "--log-dir", str(tmp_path / "logs"), "--param", f"plant.rate_hz={SC['rate_hz']}",
            "--param", f"plant.initial_disturbance_m={SC['default_disturbance_m']}",
            "--param", f"plant.tip_force_noise_rms_n={SC['tip_noise_rms_n']}"]


def _print_table(title: str, rows: list[tuple]) -> None:
    print(f"\n{title}")
    for row in rows:
        print("  " + " | ".join(f"{c}" for c in row))


def test_open_loop_lockstep_ramp_trips_within_5_percent_above_flutter(rig_model, domain, tmp_path):
    path, model = rig_model
    v_flutter = model.flutter_speed_m_s
    profile = write_profile(tmp_path / "ramp.yaml", SC["open_loop_start_m_s"], [
        {"hold": {"duration_s": 0.5}},
        {"ramp": {"to_m_s": SC["open_loop_end_m_s"], "rate_m_s2": SC["ramp_rate_m_s2"]}}])
    code, result, stderr = run_rig_cli(_common_args(path, profile, tmp_path) + ["--lockstep", "--open-loop",
                                                                              "--allow-open-loop-above-flutter"],
                                       dict(__import__("os").environ), timeout_s=1200)
    assert code == 0, stderr
    _print_table("open loop, lockstep", [
        ("model flutter speed (p-k) m/s", f"{v_flutter:.2f}"),
        ("trip airspeed m/s", result["trip_airspeed_m_s"]),
        ("trip / flutter - 1", f"{result['trip_airspeed_m_s'] / v_flutter - 1:.3%}"),
        ("max tip m", result["max_tip_amplitude_m"]), ("steps", result["steps"]),
        ("wall s", f"{result['wall_time_s']:.1f}")])
    assert result["tripped"] and not result["controller_enabled"]
    assert v_flutter <= result["trip_airspeed_m_s"] <= 1.05 * v_flutter
    assert result["max_airspeed_m_s"] == pytest.approx(result["trip_airspeed_m_s"], abs=0.1)
    assert result["max_tip_amplitude_m"] > 0.01 and math.isfinite(result["max_tip_amplitude_m"])
    assert result["stale_command_events"] == 0


def test_closed_loop_saturated_stays_bounded_past_flutter(rig_model, domain, tmp_path):
    """Default disturbance (flutter-mode initial tip displacement + 1 N rms tip-force noise), +/-1000 V."""
    path, model = rig_model
    v_end = 1.1 * model.flutter_speed_m_s
    profile = write_profile(tmp_path / "ramp.yaml", SC["closed_loop_start_m_s"], [
        {"hold": {"duration_s": 0.5}}, {"ramp": {"to_m_s": v_end, "rate_m_s2": SC["ramp_rate_m_s2"]}},
        {"hold": {"duration_s": 2.0}}])
    limit_v = 1000.0
    code, result, stderr = run_rig_cli(_common_args(path, profile, tmp_path) + [
        "--lockstep", "--param", f"controller.voltage_limit_v={limit_v}"], dict(__import__("os").environ),
        timeout_s=1200)
    assert code == 0, stderr
    bound = SC["closed_loop_tip_bound_m"]
    _print_table("closed loop, lockstep, saturated", [
        ("disturbance", f"{SC['default_disturbance_m'] * 1e3:g} mm flutter mode + {SC['tip_noise_rms_n']:g} N rms"),
        ("final airspeed m/s (1.1 x flutter)", f"{v_end:.2f}"), ("max airspeed m/s", result["max_airspeed_m_s"]),
        ("max tip m", result["max_tip_amplitude_m"]), ("stated bound m", bound),
        ("max |command| V", result["max_abs_command_v"]), ("limit V", limit_v),
        ("saturated samples", result["saturated_samples"])])
    assert not result["tripped"] and result["controller_enabled"]
    assert result["max_airspeed_m_s"] == pytest.approx(v_end, abs=0.01)
    assert result["max_abs_command_v"] <= limit_v
    assert result["max_tip_amplitude_m"] < bound


@pytest.mark.parametrize("mode", ["trip", "divergence"])
def test_big_disturbance_trips_safely(rig_model, domain, tmp_path, mode):
    """A disturbance well beyond the recoverable one at 1.1 x flutter: the rig trips, no NaN, no crash.

    ``divergence``: the tunnel's amplitude trip is set out of reach so that the plant's divergence
    guard has to act (state frozen, never NaN) and the tunnel trips on the plant's report.
    """
    path, model = rig_model
    v_hold = 1.1 * model.flutter_speed_m_s
    profile = write_profile(tmp_path / "hold.yaml", v_hold, [{"hold": {"duration_s": 3.0}}])
    extra = ["--param", "tunnel.trip_amplitude_m=100.0", "--param", "plant.divergence_limit_m=0.05"] \
        if mode == "divergence" else []
    probe = Probe(domain, ["/plant/state", "/plant/tip_displacement"])
    try:
        args = _common_args(path, profile, tmp_path) + [
            "--lockstep", "--param", f"plant.initial_disturbance_m={SC['big_disturbance_m']}",
            "--param", "plant.start_min_subscribers=2", *extra]  # the plant waits for this test's probe too
        proc = subprocess.Popen([sys.executable, "-m", "vscl_rig.cli", "up", *args, "--json"],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=REPO)
        try:
            while proc.poll() is None:
                probe.spin(0.2)
            out, err = proc.communicate(timeout=60)
        finally:
            stop_process(proc)
        assert proc.returncode == 0, err
        result = json.loads(out)
        states = probe.messages["/plant/state"]
        tips = [m.point.z for m in probe.messages["/plant/tip_displacement"]]
    finally:
        probe.close()
    _print_table(f"big disturbance ({mode})", [
        ("disturbance m", SC["big_disturbance_m"]), ("tripped", result["tripped"]),
        ("trip reason", result["trip_reason"]), ("diverged", result["diverged"]),
        ("max tip m", result["max_tip_amplitude_m"]), ("states received", len(states))])
    assert result["tripped"]
    assert all(np.all(np.isfinite(m.position)) and np.all(np.isfinite(m.velocity)) for m in states)
    assert tips and np.all(np.isfinite(tips))
    if mode == "divergence":
        assert result["diverged"] and "diverged" in result["trip_reason"]
        assert max(abs(t) for t in tips) <= 0.05
    else:
        assert "trip_amplitude_m" in result["trip_reason"]
    assert all(c == 0 for c in result["node_exit_codes"].values()), result["node_exit_codes"]


@pytest.mark.parametrize("lockstep", [False, True], ids=["real_time", "lockstep"])
def test_controller_sigkill_plant_zeros_command_and_tunnel_trips(rig_model, domain, tmp_path, lockstep):
    """SIGKILL the controller mid-run: the command goes to 0 V, the plate flutters, the tunnel trips.

    Lockstep: closed loop at 1.05 x flutter, then the kill; the plant stops waiting after
    ``lockstep_timeout_s`` and applies 0 V. Real time: the kill comes while the tunnel holds 0.95 x
    flutter (a real-time closed loop above flutter needs a machine that is not overloaded; that is the
    benchmark's business), the plant's stale-command timeout ``command_timeout_s`` zeros the voltage,
    and the profile then ramps the open-loop plate through its flutter speed.
    """
    path, model = rig_model
    v_flutter = model.flutter_speed_m_s
    hold_s = 4.0 if lockstep else 8.0
    profile = write_profile(tmp_path / "p.yaml", 0.95 * v_flutter, [
        {"hold": {"duration_s": hold_s}}, {"ramp": {"to_m_s": 1.05 * v_flutter, "rate_m_s2": 5.0}},
        {"hold": {"duration_s": 600.0}}])
    options = LaunchOptions(model_file=str(path), profile_file=str(profile), log_dir=str(tmp_path / "logs"),
                            quiet=True, lockstep=lockstep, overrides={"plant": {"tip_force_noise_rms_n": 1.0}})
    launcher = RigLauncher(options)
    probe = Probe(domain, ["/diagnostics"])

    def ready_to_kill() -> bool:
        if int(probe.diag("controller", "samples", "0")) == 0:
            return False
        if lockstep:
            return float(probe.diag("tunnel", "airspeed_m_s", "0")) >= 1.05 * v_flutter
        return float(probe.diag("plant", "sim_time_s", "0")) >= 0.5 * hold_s

    try:
        launcher.start()
        procs = launcher.processes
        assert probe.wait_for(ready_to_kill, 300, procs), f"never ready to kill: {probe.diagnostics}"
        probe.spin(1.0)
        assert probe.diag("tunnel", "tripped") == "false", f"tripped before the kill: {probe.diagnostics}"
        v_kill = float(probe.diag("tunnel", "airspeed_m_s"))
        procs["controller"].send_signal(signal.SIGKILL)
        procs["controller"].wait(timeout=10)
        alive = {n: p for n, p in procs.items() if n != "controller"}
        stale = probe.wait_for(lambda: probe.diag("plant", "command_stale") == "true", 30, alive)
        tripped = probe.wait_for(lambda: probe.diag("tunnel", "tripped") == "true", 300, alive)
        plant = dict(probe.diagnostics.get("plant", {}))
        tunnel = dict(probe.diagnostics.get("tunnel", {}))
        steps_then = int(plant.get("steps", 0))
        still_running = probe.wait_for(lambda: int(probe.diag("plant", "steps", "0")) > steps_then, 30, alive)
    finally:
        probe.close()
        codes = launcher.stop()
    _print_table(f"controller SIGKILL ({'lockstep' if lockstep else 'real time'})", [
        ("airspeed at the kill m/s", v_kill), ("flutter speed m/s", f"{v_flutter:.2f}"),
        ("tripped", tripped), ("trip airspeed m/s", tunnel.get("trip_airspeed_m_s")),
        ("plant stale events", plant.get("stale_events")), ("plant voltage after", plant.get("actuator_voltage_v")),
        ("exit codes", codes)])
    assert stale and tripped and still_running, (plant, tunnel)
    assert int(plant["stale_events"]) >= 1 and plant["diverged"] == "false", (plant, tunnel)
    assert json.loads(plant["actuator_voltage_v"]) == [0.0] * model.n_actuators, plant
    assert codes["controller"] == -signal.SIGKILL
    assert all(codes[n] == 0 for n in ("plant", "sensor", "tunnel")), codes


def _offline_lockstep(model, rate_hz, airspeeds, n_steps, disturbance_m, noise_rms_n, noise_seed, limit_v):
    """Plain-numpy simulation of the lockstep scenario (sensor noise off, exact discretisation).

    x[k+1] = Ad(V_k) x_k + Bd(V_k) [u_k; F_k];  y_k = Cs q_k;  observer and u_k = sat(-K(V_k) x_hat_k)
    with x_hat propagated over each step by the ZOH of (A - L C, [B, L]) at the previous sample's V.
    x_hat_k uses the samples up to k-1 only: u_k is what the rig's controller sends in answer to the
    sample at t_(k-1) (written independently of vscl_rig.model.control.observer).
    """
    from vscl_rig.model.aeroelastic.plant import initial_state

    dt_ns = int(round(1e9 / rate_hz))
    dt = dt_ns * 1e-9
    x = initial_state(model, "flutter", disturbance_m)
    rng = np.random.default_rng(noise_seed)
    sched = model.schedule
    x_hat = np.zeros(sched.design_A.shape[-1])
    u_prev = y_prev = v_prev = None
    states = [x.copy()]
    for k in range(n_steps):
        v = airspeeds[k]
        y = model.sensor_output @ x[: model.n_modes]
        if u_prev is not None:
            A, B, _, L = sched.interpolate(v_prev)
            Ad_o, Bd_o = zoh(A - L @ sched.design_C, np.hstack([B, L]), dt)
            x_hat = Ad_o @ x_hat + Bd_o @ np.concatenate([u_prev, y_prev])
        u = np.clip(-sched.interpolate(v)[2] @ x_hat, -limit_v, limit_v)
        Ad, Bd = model.discrete(v, dt)
        force = noise_rms_n * rng.standard_normal()
        x = Ad @ x + Bd @ np.concatenate([u, [force]])
        u_prev, y_prev, v_prev = u, y, v
        states.append(x.copy())
    return np.array(states)


def test_lockstep_equals_offline_simulation(rig_model, domain, tmp_path):
    path, model = rig_model
    v0, rate = 0.97 * model.flutter_speed_m_s, 20.0
    sim_s = 1.0
    n_steps = int(sim_s * SC["rate_hz"])
    profile = write_profile(tmp_path / "p.yaml", v0, [{"ramp": {"to_m_s": v0 + 1.0e3, "rate_m_s2": rate}}])
    noise_seed = 7
    overrides = {
        "plant": {"rate_hz": SC["rate_hz"], "airspeed_quantum_m_s": 0.0, "noise_seed": noise_seed,
                  "initial_disturbance_m": SC["default_disturbance_m"],
                  "tip_force_noise_rms_n": SC["tip_noise_rms_n"],
                  "start_min_subscribers": 2},  # sensor / tunnel, and this test's probe on both plant topics
        "sensor": {"noise_rms_v": 0.0, "adc_lsb_v": 0.0, "adc_range_v": 1e9},
        "controller": {"airspeed_quantum_m_s": 0.0},
        "tunnel": {"max_airspeed_m_s": 1e4, "trip_amplitude_m": 100.0}}
    probe = Probe(domain, ["/plant/state", "/plant/tip_displacement", "/tunnel/airspeed"])
    # the ramp runs on past the verified range (1 s of it is simulated): the envelope is not what this tests
    launcher = RigLauncher(LaunchOptions(model_file=str(path), profile_file=str(profile), lockstep=True,
                                         overrides=overrides, log_dir=str(tmp_path / "logs"), quiet=True,
                                         allow_beyond_verified=True))
    try:
        launcher.start()
        t_end_ns = n_steps * int(round(1e9 / SC["rate_hz"]))
        got = probe.wait_for(lambda: any(m.header.stamp.sec * 10**9 + m.header.stamp.nanosec >= t_end_ns
                                         for m in probe.messages["/plant/state"][-5:]), 600, launcher.processes)
        assert got, "the lockstep run did not reach the end time"
    finally:
        launcher.stop()
        states = list(probe.messages["/plant/state"])
        probe.close()
    dt_ns = int(round(1e9 / SC["rate_hz"]))
    by_step = {}
    for m in states:
        by_step[(m.header.stamp.sec * 10**9 + m.header.stamp.nanosec) // dt_ns] = np.concatenate(
            [m.position, m.velocity])
    steps = sorted(k for k in by_step if k <= n_steps)
    # the airspeed over [t_k, t_k+1) is the tunnel's reply to the sample at t_(k-1) (the initial
    # airspeed over the first step): the profile's closed form, one step late
    airspeeds = [v0 + rate * max(k - 1, 0) * dt_ns * 1e-9 for k in range(n_steps)]
    offline = _offline_lockstep(model, SC["rate_hz"], airspeeds, n_steps, SC["default_disturbance_m"],
                                SC["tip_noise_rms_n"], noise_seed, model.voltage_limit_v)
    n = model.n_modes
    ros = np.array([by_step[k] for k in steps])
    ref = offline[steps][:, : 2 * n]
    peak = np.max(np.abs(ref), axis=0)
    rel = np.max(np.abs(ros - ref), axis=0) / peak
    _print_table("lockstep vs offline", [("steps compared", len(steps)), ("of", n_steps + 1),
                                         ("max rel. difference per state", np.array2string(rel, precision=2))])
    assert len(steps) == n_steps + 1
    assert np.max(rel) < 1e-9


def test_third_party_client(rig_model, domain, tmp_path):
    """test/third_party_client.py uses nothing but the documented topic table (no vscl_rig import)."""
    path, model = rig_model
    lo, hi = model.airspeed_range_m_s
    v_start, v_set = 0.6 * model.flutter_speed_m_s, 0.7 * model.flutter_speed_m_s
    options = LaunchOptions(model_file=str(path), profile_file=None, log_dir=str(tmp_path / "logs"), quiet=True,
                            overrides={"tunnel": {"initial_airspeed_m_s": v_start, "setpoint_rate_m_s2": 20.0}})
    launcher = RigLauncher(options)
    try:
        launcher.start()
        client = subprocess.run([sys.executable, str(REPO / "test" / "third_party_client.py"),
                                 "--setpoint", str(v_set), "--timeout", "60"],
                                capture_output=True, text=True, timeout=120)
    finally:
        codes = launcher.stop()
    assert client.returncode == 0, client.stdout + client.stderr
    report = json.loads(client.stdout)
    print(report)
    assert report["joint_names"] == [f"mode{i + 1}" for i in range(model.n_modes)]
    assert report["airspeed_m_s"] == pytest.approx(v_set, abs=0.05)
    assert report["states_received"] > 0 and report["finite"]
    assert all(c == 0 for c in codes.values()), codes


def test_rig_config_is_latched_and_names_the_model(rig_model, domain, tmp_path):
    path, _ = rig_model
    launcher = RigLauncher(LaunchOptions(model_file=str(path), profile_file=None, quiet=True,
                                         log_dir=str(tmp_path / "logs")))
    try:
        launcher.start()
        probe0 = Probe(domain, ["/diagnostics"])
        try:
            assert probe0.wait_for(lambda: "plant" in probe0.diagnostics, 30, launcher.processes)
        finally:
            probe0.close()
        probe = Probe(domain, ["/rig/config"])  # a late joiner
        try:
            assert probe.wait_for(lambda: probe.messages["/rig/config"], 30, launcher.processes)
            config = json.loads(probe.messages["/rig/config"][0].data)
        finally:
            probe.close()
    finally:
        launcher.stop()
    assert config["model_file"] == str(path.resolve())
    assert config["model_sha256"] == file_sha256(path)


def test_invalid_parameters_rejected_at_startup(rig_model, domain, tmp_path):
    from vscl_rig.rig.launcher import node_command

    path, _ = rig_model
    cases = [("plant", ["-p", f"model_file:={path}", "-p", "rate_hz:=-5.0"], "plant.rate_hz=-5.0: must be > 0"),
             ("sensor", ["-p", "model_file:=/nonexistent.npz"], "does not exist"),
             ("controller", ["-p", f"model_file:={path}", "-p", "enabled:=maybe"], "controller.enabled='maybe'"),
             ("tunnel", ["-p", "trip_amplitude_m:=0.0"], "tunnel.trip_amplitude_m=0.0: must be > 0"),
             ("tunnel", ["-p", "cpu_affinity:=3-1"], "tunnel.cpu_affinity='3-1': must be a CPU list"),
             ("tunnel", ["-p", "real_time_priority:=120"], "tunnel.real_time_priority=120")]
    for node, args, message in cases:
        proc = subprocess.run(node_command(node) + ["--ros-args", *args], capture_output=True, text=True,
                              timeout=60)
        assert proc.returncode == 2, (node, proc.stderr)
        assert message in proc.stderr, (node, proc.stderr)


def test_invalid_parameters_rejected_at_run_time(rig_model, domain, tmp_path):
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters

    path, _ = rig_model
    # pulses 0.5 ms wide at 1 kHz: accepted while the pulses are off (the constructor checks them only
    # when they start on), so switching the pulses on at run time must be refused
    launcher = RigLauncher(LaunchOptions(model_file=str(path), profile_file=None, quiet=True,
                                         log_dir=str(tmp_path / "logs"),
                                         overrides={"controller": {"excitation_pulse_width_s": 0.0005}}))
    probe = Probe(domain, ["/diagnostics"])
    try:
        launcher.start()
        client = probe.node.create_client(SetParameters, "/controller/set_parameters")
        assert probe.wait_for(client.service_is_ready, 30, launcher.processes)

        def set_param(name, value: ParameterValue):
            future = client.call_async(SetParameters.Request(parameters=[Parameter(name=name, value=value)]))
            assert probe.wait_for(future.done, 20)
            return future.result().results[0]

        bad = set_param("voltage_limit_v", ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=-1.0))
        readonly = set_param("model_file", ParameterValue(type=ParameterType.PARAMETER_STRING, string_value="x"))
        pulses = set_param("excitation_pulse_v", ParameterValue(type=ParameterType.PARAMETER_DOUBLE,
                                                                 double_value=10.0))
        good = set_param("enabled", ParameterValue(type=ParameterType.PARAMETER_BOOL, bool_value=False))
        assert probe.wait_for(lambda: probe.diag("controller", "enabled") == "false", 20)
    finally:
        probe.close()
        launcher.stop()
    assert not bad.successful and "controller.voltage_limit_v=-1.0: must be > 0" in bad.reason
    assert not readonly.successful and "read-only" in readonly.reason and "model_file" in readonly.reason
    assert not pulses.successful and "excitation_pulse_width_s=0.0005: must be at least one sample" in pulses.reason
    assert good.successful


def test_launcher_sigint_stops_every_child(rig_model, domain, tmp_path):
    path, _ = rig_model
    proc = subprocess.Popen([sys.executable, "-m", "vscl_rig.cli", "up", "--model", str(path), "--no-profile",
                             "--json", "--log-dir", str(tmp_path / "logs")], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, cwd=REPO)
    probe = Probe(domain, ["/diagnostics"])
    try:
        assert probe.wait_for(lambda: {"plant", "tunnel", "controller", "sensor"} <= set(probe.diagnostics), 60)
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=60)
    finally:
        probe.close()
        stop_process(proc)
    assert proc.returncode == 130, err
    result = json.loads(out)
    assert result["end_reason"] == "interrupted"
    assert set(result["node_exit_codes"]) == {"plant", "sensor", "controller", "tunnel"}
    assert all(code is not None for code in result["node_exit_codes"].values())


def test_topic_table_and_parameters_are_documented():
    from vscl_rig.rig.core.params import NODE_PARAMS, param_table_markdown

    text = (REPO / "docs" / "rig.md").read_text()
    assert topics.topic_table_markdown() in text
    assert topics.topic_table_markdown() in (REPO / "README.md").read_text(), "regenerate the README topic table"
    for node in NODE_PARAMS:
        assert param_table_markdown(node) in text, f"regenerate the {node} table in docs/rig.md"


def test_up_records_a_bag_with_every_lockstep_step(rig_model, domain, tmp_path):
    """``vscl-rig up --record``: the recorder starts first, the plant waits for it, nothing is lost."""
    from rosbags.highlevel import AnyReader

    from vscl_rig.rig.launcher import recorder_command

    if recorder_command() is None:
        pytest.skip("the recorder node is not installed")
    path, model = rig_model
    profile = write_profile(tmp_path / "p.yaml", 0.9 * model.flutter_speed_m_s, [{"hold": {"duration_s": 0.5}}])
    bag = tmp_path / "bag"
    code, result, stderr = run_rig_cli(["--model", str(path), "--profile", str(profile), "--lockstep",
                                        "--record", str(bag), "--quiet", "--timeout", "300",
                                        "--log-dir", str(tmp_path / "logs")],
                                       dict(__import__("os").environ), timeout_s=400)
    assert code == 0, stderr
    assert result["bag"] == str(bag.resolve())
    data_topics = ["/plant/state", "/plant/tip_displacement", "/sensor/voltage", "/controller/actuator_voltage",
                   "/tunnel/airspeed"]
    stamps: dict[str, set[int]] = {}
    with AnyReader([bag]) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        for c, _, raw in reader.messages([c for c in reader.connections if c.topic in data_topics]):
            msg: Any = reader.deserialize(raw, c.msgtype)  # of the classes AnyReader made from the bag's types
            stamps.setdefault(c.topic, set()).add(msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec)
    print(counts)
    dt_ns = int(round(1e9 / 1000.0))
    n_steps = max(max(v) for v in stamps.values()) // dt_ns
    for topic in data_topics:  # every step on every data topic, from the very first one
        got = sorted(stamps[topic])
        assert got[0] == 0, (topic, got[:3])
        # contiguous from step 0; at the end, the answers to the last two states may still be in flight
        # when the graph stops (lockstep overlaps two steps: the plant needs the answer to t_(k-1) only)
        assert got == list(range(0, n_steps * dt_ns + 1, dt_ns))[: len(got)] and len(got) >= n_steps - 1, topic
    state_stamps = sorted(stamps["/plant/state"])
    assert state_stamps[-1] // dt_ns >= result["steps"] - 1
    assert counts.get("/rig/config") == 1
    # /clock: the plant's start gate waits for the recorder there too (clock_min_subscribers), so the
    # bag has every /clock message from the first one (stamp 0)
    assert result["topics"]["/clock"]["recorded"] == result["topics"]["/clock"]["published"] > 0
    with AnyReader([bag]) as reader:
        first_clock: Any = next(reader.deserialize(raw, c.msgtype) for c, _, raw in
                                reader.messages([c for c in reader.connections if c.topic == "/clock"]))
    assert (first_clock.clock.sec, first_clock.clock.nanosec) == (0, 0)


def test_tunnel_trip_latches_and_resets_by_topic_and_service(domain, tmp_path):
    """The tunnel alone: a tip displacement over the limit trips it; set-points are ignored until a
    reset (topic std_msgs/Empty, then service std_srvs/Trigger)."""
    from geometry_msgs.msg import PointStamped
    from std_msgs.msg import Empty, Float64
    from std_srvs.srv import Trigger

    from vscl_rig.rig.launcher import node_command

    trip_m, safe_m_s, start_m_s = 0.01, 100.0, 150.0
    tunnel = subprocess.Popen(node_command("tunnel") + [
        "--ros-args", "-p", f"initial_airspeed_m_s:={start_m_s}", "-p", f"trip_amplitude_m:={trip_m}",
        "-p", f"safe_airspeed_m_s:={safe_m_s}", "-p", "trip_ramp_rate_m_s2:=1000.0", "-p", "lockstep:=true",
        "-p", "start_min_subscribers:=1"],  # this test's probe is the only subscriber
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    probe = Probe(domain, ["/diagnostics", "/tunnel/airspeed"])
    try:
        tip_pub = topics.create_publisher(probe.node, "/plant/tip_displacement")
        setpoint_pub = topics.create_publisher(probe.node, "/tunnel/airspeed_setpoint")
        reset_pub = topics.create_publisher(probe.node, "/tunnel/reset_trip")
        client = probe.node.create_client(Trigger, topics.RESET_TRIP_SERVICE)
        assert probe.wait_for(lambda: tip_pub.get_subscription_count() > 0 and client.service_is_ready(), 30,
                              {"tunnel": tunnel})
        step = {"k": 0}

        def send_tip(z: float) -> None:
            step["k"] += 1
            msg = PointStamped()
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(step["k"] * 10_000_000, 10**9)
            msg.point.z = z
            tip_pub.publish(msg)

        def airspeed():
            return probe.messages["/tunnel/airspeed"][-1].vector.x if probe.messages["/tunnel/airspeed"] else None

        def answered() -> bool:  # re-send until the probe's airspeed subscription has matched the tunnel
            send_tip(0.0)
            probe.spin(0.05)
            return airspeed() == start_m_s

        assert probe.wait_for(answered, 20)
        send_tip(2 * trip_m)
        for _ in range(10):  # 10 ms apart at 1000 m/s^2: down to the safe airspeed
            send_tip(0.0)
        assert probe.wait_for(lambda: probe.diag("tunnel", "tripped") == "true" and airspeed() == safe_m_s, 20)
        setpoint_pub.publish(Float64(data=180.0))  # ignored while tripped
        probe.spin(0.3)
        send_tip(0.0)
        assert probe.wait_for(lambda: probe.diag("tunnel", "setpoint_m_s") is not None, 20)
        # refused (never applied), the status says why and counts it
        assert probe.wait_for(lambda: "refused: tripped" in probe.diag("tunnel", "_message", ""), 20)
        assert int(probe.diag("tunnel", "refused_messages", "0")) >= 1 and airspeed() == safe_m_s
        reset_pub.publish(Empty())
        assert probe.wait_for(lambda: probe.diag("tunnel", "tripped") == "false", 20)
        send_tip(2 * trip_m)  # trips again
        assert probe.wait_for(lambda: probe.diag("tunnel", "tripped") == "true", 20)
        future = client.call_async(Trigger.Request())
        assert probe.wait_for(future.done, 20)
        assert future.result().success
        assert probe.wait_for(lambda: probe.diag("tunnel", "tripped") == "false", 20)
    finally:
        probe.close()
        code = stop_process(tunnel)
    assert code == 0


def test_up_exits_non_zero_when_a_node_dies(rig_model, domain, tmp_path):
    path, _ = rig_model
    # a bad parameter value is refused before anything starts (exit 2), so the controller is made to die
    # at start-up by a model file of its own that passes the checks but is not readable
    bad_model = tmp_path / "corrupt.npz"
    bad_model.write_text("not an npz file")
    code, result, stderr = run_rig_cli(["--model", str(path), "--no-profile", "--timeout", "120",
                                        "--param", f"controller.model_file={bad_model}",
                                        "--log-dir", str(tmp_path / "logs")],
                                       dict(__import__("os").environ), timeout_s=200)
    assert code == 3, stderr
    assert result["end_reason"] == "node_died" and result["node_exit_codes"]["controller"] == 2
    assert "is not a readable NPZ file" in stderr  # the node's log tail is shown
    assert all(c is not None for c in result["node_exit_codes"].values())
