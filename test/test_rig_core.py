"""ROS-free rig logic: plant stepper, deadlines, tunnel profiles and trip, sensor, controller, params."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from rig_fixtures import build_synthetic_model

from vscl_rig.errors import ConfigError, ModelError
from vscl_rig.model.aeroelastic.plant import AeroelasticPlant, critical_mode_state, initial_state
from vscl_rig.model.control.observer import ObserverController
from vscl_rig.rig.core import params as P
from vscl_rig.rig.core.controller_law import Watchdog
from vscl_rig.rig.core.plant_sim import HeldCommand, PlantSimulator, StampedInputs
from vscl_rig.rig.core.sensor_model import SampleClock, SensorModel
from vscl_rig.rig.core.timing import DeadlineClock, LogHistogram, TimingStats
from vscl_rig.rig.core.tunnel_logic import AirspeedProfile, TunnelLogic, load_profile

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def model():
    return build_synthetic_model()


# ---------------------------------------------------------------------------------------- plant
def test_plant_step_equals_model_discretisation(model):
    """One step is x+ = Ad x + Bd [v; F] with (Ad, Bd) = model.discrete(V, dt) (exact ZOH)."""
    sim = PlantSimulator(model, 1000.0, airspeed_quantum_m_s=0.0)
    rng = np.random.default_rng(5)
    x = rng.standard_normal(model.n_states) * 1e-4
    sim.set_initial_state(x)
    sim.set_airspeed(180.0)
    sim.set_actuator_voltages([300.0])
    sim.tip_force_n = 0.7
    sim.step()
    Ad, Bd = model.discrete(180.0, 1e-3)
    expected = Ad @ x + Bd @ np.array([300.0, 0.7])
    np.testing.assert_allclose(sim.x, expected, rtol=1e-13, atol=1e-18)
    assert sim.time_ns == 1_000_000


def test_plant_tip_exciter_adds_its_pulses_to_the_tip_force(model):
    """The rig's tip exciter: each step's tip force is the held tip force plus the exciter's pulse of that
    step (an Excitation of one signal on the plant's steps), so the state follows x+ = Ad x + Bd [v; F + p_k]
    with p_k the pulse train on its own (width, spacing and sign are test_excitation's)."""
    from vscl_rig.rig.core.excitation import Excitation

    n = 3000
    sim = PlantSimulator(model, 1000.0, airspeed_quantum_m_s=0.0)
    sim.tip_excitation = Excitation(1, sim.dt_ns, 0.0, 20.0, 0.005, 0.5, seed=9, prefix="tip_excitation_", unit="n")
    sim.set_airspeed(180.0)
    sim.tip_force_n = 0.3
    pulses = np.array([Excitation(1, sim.dt_ns, 0.0, 20.0, 0.005, 0.5, seed=9).command(k * sim.dt_ns, np.inf)[0]
                       for k in range(n)])
    assert np.count_nonzero(pulses) >= 5 * 5 and set(np.unique(pulses)) <= {-20.0, 0.0, 20.0}
    Ad, Bd = model.discrete(180.0, 1e-3)
    x = np.zeros(model.n_states)
    for k in range(n):
        sim.step()
        x = Ad @ x + Bd @ np.array([0.0, 0.3 + pulses[k]])
    np.testing.assert_allclose(sim.x, x, rtol=1e-9, atol=1e-15)
    with pytest.raises(ConfigError, match="tip_excitation_pulse_width_s=0.0001: must be at least one sample"):
        Excitation(1, sim.dt_ns, 0.0, 20.0, 1e-4, prefix="tip_excitation_", unit="n")
    with pytest.raises(ConfigError, match="tip_excitation_pulse_n=-1.0"):
        Excitation(1, sim.dt_ns, 0.0, -1.0, prefix="tip_excitation_", unit="n")


def test_plant_cache_quantises_airspeed(model):
    sim = PlantSimulator(model, 1000.0, airspeed_quantum_m_s=0.01)
    for v in np.linspace(180.0, 180.004, 9):  # all round to 180.00
        sim.set_airspeed(v)
        sim.step()
    assert sim.discretisations == 1
    sim.set_airspeed(180.02)
    sim.step()
    assert sim.discretisations == 2


def test_plant_clamps_airspeed_outside_range(model):
    lo, hi = model.airspeed_range_m_s
    sim = PlantSimulator(model, 1000.0)
    rep = sim.set_airspeed(hi + 50.0)
    assert rep.clamped and rep.applied_m_s == hi and sim.clamp_count == 1
    rep = sim.set_airspeed(lo - 10.0)
    assert rep.clamped and rep.applied_m_s == lo
    rep = sim.set_airspeed(float("nan"))
    assert rep.clamped and rep.applied_m_s == lo  # refused: kept the previous one
    rep = sim.set_airspeed(0.5 * (lo + hi))
    assert not rep.clamped and sim.clamp_count == 3


def test_plant_divergence_guard_never_stores_nan(model):
    """Far above the flutter speed the state grows until the guard freezes it: no NaN/Inf ever."""
    sim = PlantSimulator(model, 1000.0, divergence_limit_m=0.5)
    sim.set_initial_state(initial_state(model, "flutter", 0.01))
    sim.set_airspeed(model.airspeed_range_m_s[1])
    for _ in range(20000):
        sim.step()
        assert np.all(np.isfinite(sim.x))
        if sim.diverged:
            break
    assert sim.diverged and "divergence_limit_m" in sim.divergence_reason
    frozen = sim.x.copy()
    sim.step()
    np.testing.assert_array_equal(sim.x, frozen)
    assert abs(sim.tip_displacement_m) <= 0.5


def test_plant_refuses_bad_commands(model):
    sim = PlantSimulator(model, 1000.0)
    with pytest.raises(ModelError, match="not finite"):
        sim.set_actuator_voltages([float("inf")])
    with pytest.raises(ModelError, match="actuators"):
        sim.set_actuator_voltages([1.0, 2.0])


def test_impulse_is_velocity_jump(model):
    sim = PlantSimulator(model, 1000.0, airspeed_quantum_m_s=0.0)
    sim.set_airspeed(150.0)
    sim.apply_impulse(0.01)
    sim.step()
    Ad, _ = model.discrete(150.0, 1e-3)
    np.testing.assert_allclose(sim.x, Ad @ (model.input_matrix()[:, -1] * 0.01), rtol=1e-12)


def test_noise_sequence_is_seeded(model):
    def run(rms):
        sim = PlantSimulator(model, 1000.0, tip_force_noise_rms_n=rms, noise_seed=3)
        sim.set_airspeed(150.0)
        for _ in range(50):
            sim.step()
        return sim.x.copy()

    np.testing.assert_array_equal(run(1.0), run(1.0))
    assert not np.allclose(run(1.0), run(0.0))


def test_initial_disturbance_shapes(model):
    for shape in ("flutter", "mode1", "mode2"):
        x = initial_state(model, shape, 0.002)
        assert model.output_matrix()[0] @ x == pytest.approx(0.002)
    assert not np.any(initial_state(model, "none", 0.002))
    with pytest.raises(ModelError, match="mode7"):
        initial_state(model, "mode7", 0.001)
    # the flutter shape is the eigenvector whose eigenvalue crosses into the right half-plane
    x = critical_mode_state(model, model.flutter_speed_m_s)
    assert np.all(np.isfinite(x))


def test_held_command_goes_stale():
    cmd = HeldCommand(1, timeout_s=0.05)
    v, stale = cmd.value(0.0)
    assert stale and v[0] == 0
    cmd.update([500.0], now_s=1.0)
    assert cmd.value(1.04) == (pytest.approx([500.0]), False)
    v, stale = cmd.value(1.06)
    assert stale and v[0] == 0.0 and cmd.stale_events == 1


# ---------------------------------------------------------------------------------------- timing
def test_deadline_clock_counts_missed_steps():
    clock = DeadlineClock(1_000_000, start_ns=0)
    stats = TimingStats()
    assert clock.due_steps(999_999) == 0
    n = clock.due_steps(1_000_050)
    stats.record_wake(1_000_050, clock.next_deadline_ns(), n)
    clock.advance(n)
    assert n == 1 and stats.overruns == 0
    n = clock.due_steps(41_500_000)  # a 40 ms stall: 40 steps due at once
    stats.record_wake(41_500_000, clock.next_deadline_ns(), n)
    clock.advance(n)
    assert n == 40 and stats.overruns == 39 and clock.steps_done == 41
    assert stats.summary()["longest_gap_ms"] == pytest.approx(40.49995)


# ---------------------------------------------------------------------------------------- tunnel
def _write(tmp_path, data) -> Path:
    path = tmp_path / "profile.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_profile_segments(tmp_path):
    v0, hold_s, v1, rate, v2 = 150.0, 1.0, 160.0, 2.0, 120.0
    prof = load_profile(_write(tmp_path, {"initial_airspeed_m_s": v0, "segments": [
        {"hold": {"duration_s": hold_s}}, {"ramp": {"to_m_s": v1, "rate_m_s2": rate}},
        {"step": {"to_m_s": v2}}, {"hold": {"duration_s": 0.5}}]}))
    ramp_s = (v1 - v0) / rate
    assert prof.airspeed_at(0.0) == v0
    assert prof.airspeed_at(hold_s) == v0
    assert prof.airspeed_at(hold_s + 0.5 * ramp_s) == pytest.approx(0.5 * (v0 + v1))
    assert prof.airspeed_at(hold_s + ramp_s + 1e-9) == v2
    assert prof.duration_s == pytest.approx(hold_s + ramp_s + 0.5)
    assert not prof.is_complete(prof.duration_s - 1e-6) and prof.is_complete(prof.duration_s)


@pytest.mark.parametrize("segments, message", [
    ([{"ramp": {"to_m_s": 200.0, "rate_m_s2": -1.0}}], r"segments.0.ramp.rate_m_s2: .*greater than 0 \(value: -1.0\)"),
    ([{"glide": {"to_m_s": 1.0}}], "segment kind 'glide'"),
    ([{"hold": {"duration_s": "long"}}], r"segments.0.hold.duration_s: .*\(value: 'long'\)"),
    ([{"step": {}}], r"segments.0.step.to_m_s: Field required"),
    ([{"ramp": {"to_m_s": 200.0, "rat_m_s2": 1.0}}],
     r"segments.0.ramp.rat_m_s2: unknown key \(did you mean 'rate_m_s2'"),
    ([], "segments: List should have at least 1 item"),
])
def test_profile_errors_name_the_field(tmp_path, segments, message):
    with pytest.raises(ConfigError, match=message):
        load_profile(_write(tmp_path, {"initial_airspeed_m_s": 150.0, "segments": segments}))


def test_shipped_profiles_load():
    files = sorted((REPO / "config" / "profiles").glob("*.yaml"))
    assert files
    for f in files:
        assert load_profile(f).duration_s > 0


def test_tunnel_trip_latch_ramp_down_and_reset():
    prof = AirspeedProfile(200.0, [{"ramp": {"to_m_s": 240.0, "rate_m_s2": 2.0}}])
    tl = TunnelLogic(prof, trip_amplitude_m=0.01, trip_ramp_rate_m_s2=20.0, safe_airspeed_m_s=100.0)
    dt = 0.01
    t = 0.0
    for _ in range(100):
        tl.observe_tip(t, 0.001)
        tl.update(t)
        t += dt
    v_before = tl.airspeed_m_s
    tl.observe_tip(t, -0.02)  # over the limit
    assert tl.tripped and tl.trip_airspeed_m_s == v_before
    tl.command_setpoint(230.0)
    assert "ignored" in tl.last_message
    speeds = []
    while not tl.complete:
        t += dt
        speeds.append(tl.update(t))
        tl.observe_tip(t, 0.0)
    assert np.all(np.diff(speeds) <= 0) and speeds[-1] == 100.0
    assert np.max(np.abs(np.diff(speeds))) <= 20.0 * dt + 1e-12
    assert tl.tripped  # still latched at the safe speed
    assert tl.reset_trip() and not tl.tripped and tl.mode == "setpoint"


def test_tunnel_setpoint_rate_limit():
    tl = TunnelLogic(None, initial_airspeed_m_s=100.0, setpoint_rate_m_s2=5.0, max_airspeed_m_s=300.0)
    tl.update(0.0)
    tl.command_setpoint(500.0)
    assert "refused" in tl.last_message and tl.setpoint_m_s == 100.0  # above max_airspeed_m_s: never applied
    tl.command_setpoint(300.0)
    assert tl.setpoint_m_s == 300.0
    v = [tl.update(0.1 * k) for k in range(1, 11)]
    np.testing.assert_allclose(np.diff([100.0] + v), 0.5)


# ---------------------------------------------------------------------------------------- sensor
def test_sensor_quantisation_noise_and_clipping(model):
    q = np.array([1e-3, -2e-4])
    exact = model.sensor_output @ q
    s = SensorModel(model.sensor_output, 0.0, adc_lsb_v=0.01, adc_range_v=10.0)
    y = s.sample(q)
    assert abs(y[0] - exact[0]) <= 0.005 and np.allclose(y / 0.01, np.round(y / 0.01))
    a = SensorModel(model.sensor_output, 0.05, noise_seed=9)
    b = SensorModel(model.sensor_output, 0.05, noise_seed=9)
    ya = np.array([a.sample(q) for _ in range(2000)])
    np.testing.assert_array_equal(ya, np.array([b.sample(q) for _ in range(2000)]))
    assert np.std(ya[:, 0] - exact[0]) == pytest.approx(0.05, rel=0.1)
    c = SensorModel(model.sensor_output, 0.0, adc_range_v=0.1)
    assert abs(c.sample(q * 100)[0]) == 0.1 and c.clipped_samples == 1


def test_sample_clock_decimates_in_simulation_time():
    clock = SampleClock(250.0)  # every 4th of 1 kHz
    taken = [k for k in range(20) if clock.due(k * 1_000_000)]
    assert taken == [0, 4, 8, 12, 16]
    every = SampleClock(0.0)
    assert [every.due(t) for t in (0, 1, 1, 2)] == [True, True, False, True]


# ---------------------------------------------------------------------------------------- controller
def test_controller_saturates_and_stabilises_above_flutter(model):
    """Offline loop (core plant + core controller) at 1.1 x flutter: bounded, |u| <= limit."""
    v = 1.1 * model.flutter_speed_m_s
    limit = 1000.0
    sim = PlantSimulator(model, 1000.0)
    sim.set_initial_state(initial_state(model, "flutter", 0.001))
    sim.set_airspeed(v)
    law = ObserverController(model.schedule, voltage_limit_v=limit)
    sensor = SensorModel(model.sensor_output)
    u_max = 0.0
    for _ in range(3000):
        u = law.update(sim.time_ns, sensor.sample(sim.q), v)
        u_max = max(u_max, float(np.max(np.abs(u))))
        sim.set_actuator_voltages(u)
        sim.step()
    assert u_max <= limit and law.saturated_samples > 0  # the disturbance saturates the actuator
    assert not sim.diverged and abs(sim.tip_displacement_m) < 1e-4
    # the same open loop grows
    ol = PlantSimulator(model, 1000.0)
    ol.set_initial_state(initial_state(model, "flutter", 0.001))
    ol.set_airspeed(v)
    for _ in range(3000):
        ol.step()
    assert ol.max_abs_tip_m > 10 * 0.001 or ol.diverged


def test_command_after_is_update_one_sample_earlier(model):
    """The rig's form of the law (answer sample k with the command for the next interval) gives the
    same commands as the offline form, one sample earlier, with uniform sampling (exact: same
    arithmetic), including saturation and an airspeed that changes every sample."""
    rng = np.random.default_rng(3)
    n = 400
    y = 2.0 * rng.standard_normal((n, model.n_sensors))  # volts: large enough to saturate
    a = 1.05 * model.flutter_speed_m_s + 0.5 * np.sin(np.arange(n) / 30.0)  # over [t_k, t_k+1)
    a[0] = a[1]  # the rig: the first interval runs at the airspeed the first sample is answered at
    dt = 1_000_000
    offline = ObserverController(model.schedule, voltage_limit_v=300.0, airspeed_quantum_m_s=0.0)
    rig = ObserverController(model.schedule, voltage_limit_v=300.0, airspeed_quantum_m_s=0.0)
    u_offline = np.array([offline.update(k * dt, y[k], a[k]) for k in range(n)])
    u_rig = np.array([rig.command_after(k * dt, y[k], a[k + 1], dt) for k in range(n - 1)])
    assert offline.saturated_samples > 0
    np.testing.assert_array_equal(u_offline[0], 0.0)  # before any sample: nothing to act on
    np.testing.assert_allclose(u_rig, u_offline[1:], rtol=1e-12, atol=1e-9)


def test_command_after_resets_after_a_gap_and_rejects_bad_input(model):
    law = ObserverController(model.schedule, reset_gap_s=0.01)
    for k in range(5):
        law.command_after(k * 1_000_000, [1.0], 200.0, 1_000_000)
    law.command_after(50_000_000, [1.0], 200.0, 1_000_000)  # 46 ms without samples
    assert law.resets == 1
    with pytest.raises(ModelError, match="period_ns=0"):
        law.command_after(51_000_000, [1.0], 200.0, 0)
    with pytest.raises(ModelError, match="2 voltages"):
        law.command_after(51_000_000, [1.0, 2.0], 200.0, 1_000_000)


def test_stamped_inputs_apply_the_newest_at_or_before():
    """The plant's input contract: over [t_k, t_k+1) the newest input stamped <= t_(k-1)."""
    buf: StampedInputs[str] = StampedInputs()
    assert buf.at(0) is None and buf.newest_stamp_ns is None
    buf.add(0, "a")
    buf.add(2, "c")
    buf.add(1, "late")  # older than the newest: ignored (one writer delivers in order)
    buf.add(2, "c2")  # the same stamp again (a watchdog zero): replaces
    assert buf.at(-1) is None
    assert buf.at(0) == (0, "a") and buf.at(1) == (0, "a")
    assert buf.at(5) == (2, "c2") and buf.newest_stamp_ns == 2


def test_held_command_by_stamp():
    cmd = HeldCommand(1, timeout_s=0.05)
    cmd.update([1.0], now_s=1.0, stamp_ns=0)
    cmd.update([2.0], now_s=1.001, stamp_ns=1_000_000)
    v, stale = cmd.value(1.002, t_max_ns=0)
    assert v[0] == 1.0 and not stale and cmd.applied_stamp_ns == 0
    v, stale = cmd.value(1.002, t_max_ns=-1_000_000)  # the first step: nothing answered yet
    assert v[0] == 0.0 and cmd.applied_stamp_ns is None
    v, stale = cmd.value(None, t_max_ns=5_000_000)  # lockstep: no wall-time timeout
    assert v[0] == 2.0 and not stale
    v, stale = cmd.value(2.0, t_max_ns=5_000_000)  # real time, silent for a second: 0 V
    assert stale and v[0] == 0.0


def test_log_histogram_percentiles_within_bin_width():
    rng = np.random.default_rng(0)
    values = np.concatenate([rng.lognormal(np.log(40e3), 0.5, 20000), rng.uniform(1e6, 5e6, 300)])
    hist = LogHistogram()
    for v in values:
        hist.add(float(v))
    for q in (50, 90, 99, 99.9):
        exact = np.percentile(values, q, method="inverted_cdf")  # the smallest value with CDF >= q
        # the histogram returns the upper edge of the bin holding the percentile: 0 to +2 % (bin width)
        assert exact <= hist.percentile_ns(q) * (1 + 1e-12) <= exact * LogHistogram.RATIO * (1 + 1e-12), q
    assert math.isnan(LogHistogram().percentile_ns(50))


def test_controller_disabled_commands_zero(model):
    law = ObserverController(model.schedule)
    for k in range(10):
        u = law.update(k * 1_000_000, [1.0], 200.0, enabled=False)
        assert np.all(u == 0)
    assert np.any(law.x_hat != 0)  # the observer kept running


def test_watchdog():
    w = Watchdog(0.1)
    assert not w.check(5.0)  # never before the first sample
    w.feed(1.0)
    assert not w.check(1.05) and w.check(1.2) and w.expirations == 1
    w.feed(1.3)
    assert not w.check(1.31)


# ---------------------------------------------------------------------------------------- params
def test_params_validation_names_parameter_and_value():
    with pytest.raises(ConfigError, match=r"plant.rate_hz=-5.0: must be > 0"):
        P.validate_params(P.PLANT_PARAMS, {"rate_hz": -5.0}, "plant")
    with pytest.raises(ConfigError, match=r"plant.lockstep='yes': expected a bool"):
        P.validate_params(P.PLANT_PARAMS, {"lockstep": "yes"}, "plant")
    with pytest.raises(ConfigError, match="initial_disturbance_shape='wobble'"):
        P.validate_params(P.PLANT_PARAMS, {"initial_disturbance_shape": "wobble"}, "plant")
    assert P.validate_params(P.PLANT_PARAMS, {"rate_hz": 500}, "plant")["rate_hz"] == 500.0
    with pytest.raises(ConfigError, match="cannot be changed at run time"):
        P.check_runtime_change(P.PLANT_PARAMS, "rate_hz", 10.0, "plant")
    assert P.check_runtime_change(P.CONTROLLER_PARAMS, "enabled", False, "controller") is False
    assert not math.isnan(P.check_runtime_change(P.TUNNEL_PARAMS, "trip_amplitude_m", 0.02, "tunnel"))


def test_node_param_files_match_specs():
    """config/nodes/<node>.yaml lists every parameter with its documented default, in /** form."""
    for node, specs in P.NODE_PARAMS.items():
        text = (REPO / "config" / "nodes" / f"{node}.yaml").read_text()
        assert text == P.params_file_text(node), f"regenerate config/nodes/{node}.yaml"
        data = yaml.safe_load(text)
        values = data["/**"]["ros__parameters"]
        assert set(values) == {s.name for s in specs}, node
        typed = P.validate_params(specs, values, node)
        assert typed == {s.name: s.default for s in specs}, node


def test_frozen_k_plant_reproduces_pk_eigenvalue(tmp_path):
    """docs/spec.md eq. (26): the frozen-k A_a(V, k_crit) has the p-k eigenvalue of the tracked mode at that V."""
    from rig_fixtures import RIG_MODEL, build_rig_model

    from vscl_rig.model.aeroelastic.frozen_k import FrozenKPlant

    if RIG_MODEL == "synthetic":
        pytest.skip("the synthetic model has no p-k table")
    _, model = build_rig_model(tmp_path)
    fk = FrozenKPlant(model)
    assert isinstance(fk, AeroelasticPlant) and isinstance(model, AeroelasticPlant)
    assert model.pk_speeds_m_s is not None and model.pk_table is not None, "the rig model has no p-k table"
    assert model.flutter_speed_m_s is not None, "the rig model has no flutter speed"
    lo, hi = model.airspeed_range_m_s
    for v in model.pk_speeds_m_s[(model.pk_speeds_m_s > lo) & (model.pk_speeds_m_s < hi)][::10]:
        i = int(np.argmin(np.abs(model.pk_speeds_m_s - v)))
        mode = model.critical_mode - 1 if model.critical_mode else int(np.argmax(model.pk_table[:, i, 2]))
        p_pk = model.pk_table[mode, i, 4] + 1j * model.pk_table[mode, i, 5]
        eig = np.linalg.eigvals(fk.state_matrix(float(v)))
        nearest = eig[np.argmin(np.abs(eig - p_pk))]
        print(f"V={v:6.1f} p-k {p_pk:.3f} frozen-k {nearest:.3f}")
        assert abs(nearest - p_pk) < 0.02 * abs(p_pk) + 0.5
    sim = PlantSimulator(fk, 1000.0)
    sim.set_airspeed(0.9 * model.flutter_speed_m_s)
    sim.set_initial_state(initial_state(fk, "mode1", 0.001))
    for _ in range(100):
        sim.step()
    assert np.all(np.isfinite(sim.x)) and sim.x.size == 2 * model.n_modes


def test_launcher_cpu_layout_and_parameter_quoting():
    from vscl_rig.rig.launcher import auto_cpu_layout, format_param

    assert auto_cpu_layout([0]) == {} and auto_cpu_layout([0, 1, 2, 3]) == {}
    layout = auto_cpu_layout([2, 5])
    assert layout["plant"] == layout["tunnel"] == 2 and layout["sensor"] == layout["controller"] == 5
    # strings ROS would read as numbers or booleans are quoted on the command line
    assert format_param("0") == "'0'" and format_param("true") == "'true'"
    assert format_param("/tmp/m.npz") == "/tmp/m.npz" and format_param(0.5) == "0.5" and format_param(True) == "true"
    assert P.parse_cpu_list("0,2-3") == {0, 2, 3} and P.parse_cpu_list("") == set()
    with pytest.raises(ValueError):
        P.parse_cpu_list("a")
