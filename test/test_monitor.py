"""The live flutter-test monitor's core (no ROS): prediction methods, streaming identification, the
envelope-protection rules and the tunnel hold.

Reference values are derived independently in the tests:
- a two-degree-of-freedom pitch-plunge section (quasi-steady aerodynamics, stiffness and damping
  coupling) whose flutter speed is found by bisection on the eigenvalues of its state matrix; the
  Zimmerman-Weissenburger margin, computed from its exact roots, must change sign there, and the
  prediction from roots below 0.85 x must land on it (the margin is exactly quadratic in dynamic pressure
  for such a system without aerodynamic damping, nearly so with it: 1 % tolerance);
- polynomial test functions with known roots for the damping and frequency extrapolations
  (round-off only: 1e-6);
- synthetic modal records (``vscl_rig.analysis.synthetic``) with known frequency and damping for the
  streaming identification: every window within 3 % in frequency and 60 % in damping (a 2 s window
  holds a tenth of test_identification.py's 20 s record, so single windows scatter more); the median
  over the 21 windows within 1 % in frequency but the damping only within 45 %: on 2 s windows
  NExT-ERA underestimates the damping (median g -0.047 for -0.060 and -0.016 for -0.020 here with the
  monitor's 0.08 s correlation, about 20 % low; -0.040 and -0.014, 30 % low, with 0.15 s; a limitation
  of short windows, which the predictions inherit).
"""

from __future__ import annotations

import numpy as np
import pytest

from vscl_rig.analysis.monitor import (
    ESTIMATE_COLUMNS,
    FlutterMonitor,
    MonitorSettings,
    compare_estimates,
    monitor_settings,
    replay,
)
from vscl_rig.analysis.prediction import (
    PredictionSettings,
    damping_extrapolation,
    flutter_margin,
    frequency_extrapolation,
    zimmerman_weissenburger_margin,
)
from vscl_rig.analysis.synthetic import simulate_modes
from vscl_rig.errors import InputError
from vscl_rig.rig.core.envelope import EnvelopeProtection, PredictionInput
from vscl_rig.rig.core.tunnel_logic import AirspeedProfile, TunnelLogic


# ------------------------------------------------------------------------------ a binary flutter model
def _section_roots(v_m_s: float) -> np.ndarray:
    """Continuous roots (Im > 0) of a pitch-plunge section, 5 and 10 Hz in still air."""
    m, s, inertia = 1.0, 0.1, 0.25
    wh, wa = 2 * np.pi * 5, 2 * np.pi * 10
    mass = np.array([[m, s], [s, inertia]])
    stiff = np.diag([m * wh**2, inertia * wa**2])
    a = 4e-2
    k_aero = a * np.array([[0, 1.0], [0, -0.4]]) * v_m_s**2
    c_aero = a * np.array([[1.0, 0], [-0.4, 0]]) * v_m_s
    damp = 0.01 * stiff / wa
    state = np.block([[np.zeros((2, 2)), np.eye(2)],
                      [-np.linalg.solve(mass, stiff + k_aero), -np.linalg.solve(mass, damp + c_aero)]])
    p = np.linalg.eigvals(state)
    p = p[p.imag > 0]
    return p[np.argsort(p.imag)]


def _section_flutter_speed() -> float:
    lo, hi = 50.0, 150.0
    assert max(_section_roots(lo).real) < 0 < max(_section_roots(hi).real)
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if max(_section_roots(mid).real) < 0 else (lo, mid)
    return 0.5 * (lo + hi)


def _fg(p):
    return p.imag / (2 * np.pi), 2 * p.real / p.imag


def test_flutter_margin_vanishes_at_the_eigenvalue_flutter_speed():
    vf = _section_flutter_speed()
    signs = []
    for v in (0.5 * vf, 0.9 * vf, 0.99 * vf, 1.01 * vf):
        p1, p2 = _section_roots(v)
        signs.append(np.sign(zimmerman_weissenburger_margin(-p1.real, p1.imag, -p2.real, p2.imag)))
    assert signs == [1, 1, 1, -1]


def test_flutter_margin_prediction_from_subcritical_roots():
    vf = _section_flutter_speed()
    v = np.linspace(0.55 * vf, 0.85 * vf, 16)
    roots = np.array([_section_roots(x) for x in v])
    (f1, g1), (f2, g2) = _fg(roots[:, 0]), _fg(roots[:, 1])
    sd = np.full(v.size, 1e-4)
    pred = flutter_margin(v, f1, sd * f1, g1, sd, f2, sd * f2, g2, sd, float(v[-1]), PredictionSettings())
    print(f"\nsection flutter speed {vf:.3f} m/s; flutter margin from <= 0.85 x: {pred.predicted_m_s:.3f} "
          f"[{pred.low_m_s:.3f}, {pred.high_m_s:.3f}]")
    assert pred.kind == "flutter"
    assert pred.predicted_m_s == pytest.approx(vf, rel=0.01)
    assert pred.low_m_s <= pred.predicted_m_s <= pred.high_m_s


def test_damping_extrapolation_recovers_a_known_root():
    # decay rate Re(p) = pi f g linear in q = V^2 with its zero at 200 m/s
    v = np.linspace(150.0, 180.0, 16)
    f = np.full(v.size, 50.0)
    sigma = -3.0 * (1.0 - (v / 200.0) ** 2)
    g = sigma / (np.pi * f)
    pred = damping_extrapolation(v, g, np.full(v.size, 1e-6), 180.0,
                                 PredictionSettings(g_floor=1e-7), frequency_hz=f)
    assert pred.kind == "flutter"
    assert pred.predicted_m_s == pytest.approx(200.0, rel=1e-6)
    assert pred.low_m_s <= 200.0 <= pred.high_m_s
    assert pred.trend_score > 2
    # a flat damping has no crossing
    flat = damping_extrapolation(v, np.full(v.size, -0.05), np.full(v.size, 1e-3), 180.0, PredictionSettings())
    assert flat.kind == "none"


def test_frequency_extrapolation_finds_a_divergence_not_a_flat_mode():
    v = np.linspace(60.0, 95.0, 15)
    f = 14.0 * np.sqrt(1 - (v / 110.0) ** 2)
    pred = frequency_extrapolation(v, f, 1e-6 * f, 95.0, PredictionSettings())
    assert pred.kind == "divergence"
    assert pred.predicted_m_s == pytest.approx(110.0, rel=1e-5)
    flat = frequency_extrapolation(v, np.full(v.size, 14.0), np.full(v.size, 0.01), 95.0, PredictionSettings())
    assert flat.kind == "none"


def test_divergence_interval_includes_the_model_form_of_the_softening():
    """A softening that is not linear in q (omega^2 = omega_0^2 (1 - (q/q_D)^0.7), falling fastest at
    low q, as the identified frwd1 mode did below 0.85 x): the omega^2 line from 0.55-0.77 x of the
    divergence speed is early, and the interval must still hold the true divergence speed (110 m/s)."""
    rng = np.random.default_rng(1)
    v = np.linspace(60.0, 85.0, 26)
    f_true = 14.0 * np.sqrt(1.0 - (v / 110.0) ** 1.4)
    f = f_true * (1.0 + 0.005 * rng.standard_normal(v.size))
    pred = frequency_extrapolation(v, f, 0.005 * f_true, 85.0, PredictionSettings(overlap=4.0))
    assert pred.kind == "divergence"
    assert pred.predicted_m_s < 0.97 * 110.0  # the line errs early: the model form matters
    assert pred.low_m_s <= 110.0 <= pred.high_m_s
    assert pred.low_m_s > 85.0  # and the lower bound still says something


def test_a_fit_over_a_short_stretch_of_dynamic_pressure_predicts_nothing():
    """The decay rate of the damping test above, fitted over 150-165 m/s (q span 17 % of q(165)),
    is below the 25 % the methods require; over 150-180 m/s (31 %) it predicts."""
    settings = PredictionSettings(g_floor=1e-7)
    for v_max, kind in ((165.0, "none"), (180.0, "flutter")):
        v = np.linspace(150.0, v_max, 16)
        f = np.full(v.size, 50.0)
        g = -3.0 * (1.0 - (v / 200.0) ** 2) / (np.pi * f)
        assert damping_extrapolation(v, g, np.full(v.size, 1e-6), v_max, settings, frequency_hz=f).kind == kind


def test_too_few_points_give_no_prediction():
    v = np.array([150.0, 151.0, 152.0])
    assert damping_extrapolation(v, -0.01 * np.ones(3), 0.001 * np.ones(3), 152.0, PredictionSettings()).kind == "none"


# ------------------------------------------------------------------------------ streaming identification
def _record(duration_s=12.0, seed=3):
    t = np.arange(0, duration_s, 1e-3)
    shapes = np.array([[1.0, 0.6], [0.4, -1.0]])
    y = simulate_modes(t, [20.0, 55.0], [0.03, 0.01], shapes, force_rms=[3e2, 3e2], noise_rms=1e-4, seed=seed)
    return t, y


def test_monitor_identifies_known_modes_on_a_fixed_grid():
    t, y = _record()
    airspeed_t = np.arange(0, 12.0, 0.01)
    monitor, updates = replay(t, y, airspeed_t, 150 + 2 * airspeed_t, MonitorSettings())
    assert len(updates) == 21  # windows of 2 s ending every 0.5 s: t_end = 1.999, 2.499, ... 11.999
    np.testing.assert_allclose([u.time_s for u in updates], 1.0 + 0.5 * np.arange(21) - 0.0005, atol=1e-9)
    found: dict[float, list[tuple[float, float]]] = {20.0: [], 55.0: []}  # (frequency, damping) per window
    for u in updates:
        assert u.airspeed_m_s == pytest.approx(150 + 2 * (u.time_s - 0.01), abs=0.02)
        f = np.array([e.frequency_hz for e in u.estimates])
        assert [e.mode for e in u.estimates] == list(range(1, len(f) + 1))
        assert np.all(np.diff(f) > 0)
        for f_true, zeta_true in ((20.0, 0.03), (55.0, 0.01)):
            near = [e for e in u.estimates if abs(e.frequency_hz - f_true) < 0.05 * f_true]
            assert near, f"no {f_true} Hz mode in the window at {u.time_s} s"
            best = max(near, key=lambda e: e.energy)
            found[f_true].append((best.frequency_hz, best.damping_g))
            assert best.frequency_hz == pytest.approx(f_true * np.sqrt(1 - zeta_true**2), rel=0.03)
            assert -4 * zeta_true < best.damping_g < 0
    for (f_true, zeta_true, g_tol), rows in zip(((20.0, 0.03, 0.45), (55.0, 0.01, 0.45)), found.values(),
                                                strict=True):
        f_med, g_med = np.median(np.array(rows), axis=0)
        print(f"{f_true} Hz, zeta {zeta_true}: median over windows f {f_med:.3f} Hz, g {g_med:.4f} "
              f"(true {f_true * np.sqrt(1 - zeta_true**2):.3f}, {-2 * zeta_true})")
        assert f_med == pytest.approx(f_true * np.sqrt(1 - zeta_true**2), rel=0.01)
        assert g_med == pytest.approx(-2 * zeta_true, rel=g_tol)
    # the two modes are tracked across all windows
    tracks = {e.track for u in updates for e in u.estimates if e.energy > 0.05}
    assert len(tracks) == 2
    assert monitor.estimates_count == sum(len(u.estimates) for u in updates)


def test_monitor_skips_a_window_with_a_missing_sample_and_refuses_bad_input():
    t, y = _record(duration_s=3.0)
    monitor = FlutterMonitor(MonitorSettings())
    monitor.add_airspeed(0.0, 150.0)
    updates = []
    for i, ti in enumerate(t):
        if i == 2200:  # one lost sample inside the window ending at 2.499 s
            continue
        u = monitor.add_sample(ti, y[i])
        if u is not None:
            updates.append(u)
    assert [round(u.time_s + 0.0005, 6) for u in updates] == [1.0]  # 2.499 lost; 2.999 still has the gap
    assert monitor.skipped_windows == 2
    with pytest.raises(InputError, match="channels"):
        monitor.add_sample(5.0, [1.0, 2.0, 3.0])
    with pytest.raises(InputError, match="window_s"):
        MonitorSettings(window_s=0.01)


def test_monitor_settings_from_node_parameters_and_row_comparison():
    s = monitor_settings({"window_s": 3.0, "fit_span_m_s": 30.0})
    assert s.window_s == 3.0 and s.prediction.fit_span_m_s == 30.0 and s.step_s == 0.5
    rows = [(1.0, 150.0, 1, 20.0, -0.06, 0.1, 0.01), (1.0, 150.0, 2, 55.0, -0.02, 0.2, 0.01)]
    same = compare_estimates(rows, [list(r) for r in rows])
    assert same["rows_compared"] == 2 and max(same["max_abs_diff"].values()) == 0
    other = compare_estimates(rows, [(1.0, 150.0, 1, 20.5, -0.06, 0.1, 0.01)])
    assert other["rows_compared"] == 1 and other["max_abs_diff"]["frequency_hz"] == pytest.approx(0.5)
    assert ESTIMATE_COLUMNS[-1] == "track" and len(ESTIMATE_COLUMNS) == 8
    # a live record without the track column (an older monitor) is compared on its seven columns
    legacy = compare_estimates(rows, [list(r) + [3.0] for r in rows])
    assert legacy["rows_compared"] == 2 and "track" not in legacy["max_abs_diff"]


# ------------------------------------------------------------------------------ envelope protection
def _pred(low, high=None, predicted=None, kind="flutter"):
    return PredictionInput("flutter_margin", 180.0, predicted or low + 5, low, high or low + 10, kind)


def test_protection_margin_rule():
    ep = EnvelopeProtection(margin=0.05)
    ep.on_predictions(10.0, [_pred(200.0, 210.0)])
    assert ep.hold_reason(10.0, 190.0) == ""  # 200 > 1.05 x 190 = 199.5
    assert ep.hold_reason(10.0, 190.5).startswith("margin:")
    ep.on_predictions(10.0, [_pred(200.0, kind="none")])
    assert ep.hold_reason(10.0, 195.0) == ""


def test_protection_damping_rule_needs_two_successive_estimates():
    ep = EnvelopeProtection(damping_threshold=-0.01)
    ep.on_estimates([(1.0, 180.0, 1, 52.0, -0.005, 0.1, 0.002)])
    assert ep.hold_reason(1.0, 180.0) == ""
    ep.on_estimates([(1.5, 181.0, 1, 52.3, -0.004, 0.1, 0.002)])
    assert ep.hold_reason(1.5, 181.0).startswith("damping:")
    ep.on_estimates([(2.0, 182.0, 1, 52.3, -0.03, 0.1, 0.002)])
    assert ep.hold_reason(2.0, 182.0) == ""
    # a scattered estimate (g above the threshold by less than twice its spread) does not count
    ep.on_estimates([(2.5, 183.0, 1, 30.0, +0.05, 0.5, 0.04)])
    ep.on_estimates([(3.0, 184.0, 1, 30.0, +0.10, 0.5, 0.1)])
    assert ep.hold_reason(3.0, 184.0) == ""


def test_protection_damping_rule_counts_per_track():
    ep = EnvelopeProtection(damping_threshold=-0.01)
    # one track whose frequency moves by 3 Hz between windows (a coalescing flutter mode): still the
    # same mode, its second estimate above the threshold holds
    ep.on_estimates([(1.0, 180.0, 2, 51.0, -0.005, 0.1, 0.002, 7)])
    ep.on_estimates([(1.5, 181.0, 2, 54.0, -0.004, 0.1, 0.002, 7)])
    assert ep.hold_reason(1.5, 181.0).startswith("damping:") and "track 7" in ep.hold_reason(1.5, 181.0)
    # two tracks 0.4 Hz apart (one frequency bin): the well-damped one does not reset the other's count,
    # and a track appearing once above the threshold does not hold
    ep = EnvelopeProtection(damping_threshold=-0.01)
    ep.on_estimates([(1.0, 180.0, 1, 52.0, -0.005, 0.1, 0.002, 3), (1.0, 180.0, 2, 52.4, -0.2, 0.1, 0.01, 4)])
    ep.on_estimates([(1.5, 181.0, 1, 52.1, -0.2, 0.1, 0.01, 4), (1.5, 181.0, 2, 52.3, -0.004, 0.1, 0.002, 3)])
    assert ep.hold_reason(1.5, 181.0).startswith("damping:") and "track 3" in ep.hold_reason(1.5, 181.0)
    ep = EnvelopeProtection(damping_threshold=-0.01)
    ep.on_estimates([(1.0, 180.0, 1, 52.0, -0.005, 0.1, 0.002, 3)])
    ep.on_estimates([(1.5, 181.0, 1, 52.0, -0.005, 0.1, 0.002, 5)])  # another track: a new count
    assert ep.hold_reason(1.5, 181.0) == ""
    # rows of the first seven columns (a publisher without track) are counted by mode
    ep.on_estimates([(2.0, 182.0, 1, 52.0, -0.005, 0.1, 0.002)])
    ep.on_estimates([(2.5, 183.0, 1, 55.0, -0.005, 0.1, 0.002)])
    assert ep.hold_reason(2.5, 183.0).startswith("damping:")
    with pytest.raises(ValueError, match="6 columns"):
        ep.on_estimates([(2.5, 183.0, 1, 55.0, -0.005, 0.1)])


def test_protection_uncertain_and_silent_monitor_rules_and_rearm():
    ep = EnvelopeProtection(margin=0.05, max_interval_fraction=0.25, prediction_timeout_s=5.0, rearm_m_s=2.0)
    ep.on_predictions(1.0, [_pred(210.0, float("inf"))])
    assert ep.hold_reason(1.0, 170.0) == ""  # 210 > 1.15 x 170
    assert ep.hold_reason(1.0, 185.0).startswith("uncertain:")
    ep.on_predictions(1.0, [])
    assert ep.hold_reason(5.9, 185.0) == ""
    assert ep.hold_reason(6.1, 185.0).startswith("no_prediction:")
    ep.resumed(185.0)
    assert ep.hold_reason(6.1, 186.9) == ""
    assert ep.hold_reason(6.1, 187.1) != ""


# ------------------------------------------------------------------------------ the tunnel hold
def _ramp_logic(**kw):
    profile = AirspeedProfile(150.0, [{"ramp": {"to_m_s": 220.0, "rate_m_s2": 2.0}}])
    return TunnelLogic(profile, **kw)


def test_hold_pauses_the_profile_and_release_resumes_where_it_paused():
    lg = _ramp_logic()
    assert lg.update(0.0) == 150.0
    assert lg.update(5.0) == pytest.approx(160.0)
    assert lg.hold(5.0, "test")
    assert lg.held and lg.mode == "held" and lg.hold_airspeed_m_s == pytest.approx(160.0)
    assert lg.update(8.0) == pytest.approx(160.0)
    assert not lg.hold(8.0, "again")  # already held
    assert lg.release_hold("operator") and not lg.held
    assert lg.update(8.0) == pytest.approx(160.0)
    assert lg.update(9.0) == pytest.approx(162.0)  # the profile continues from 160 m/s


def test_unlifted_hold_ends_a_scripted_run_and_setpoint_or_reset_resume():
    lg = _ramp_logic(hold_timeout_s=10.0)
    lg.update(0.0)
    lg.update(5.0)
    lg.hold(5.0, "test")
    lg.update(14.9)
    assert not lg.complete
    lg.update(15.0)
    assert lg.complete and lg.held and "no operator action" in lg.last_message
    lg2 = _ramp_logic()
    lg2.update(0.0)
    lg2.hold(0.0, "test")
    lg2.command_setpoint(170.0)
    assert lg2.mode == "setpoint" and not lg2.held
    lg3 = _ramp_logic()
    lg3.update(0.0)
    lg3.hold(0.0, "test")
    assert lg3.reset_trip() and lg3.mode == "profile"


def test_the_trip_still_acts_while_held():
    lg = _ramp_logic(trip_amplitude_m=0.01)
    lg.update(0.0)
    lg.hold(0.0, "test")
    lg.observe_tip(0.1, 0.02)
    assert lg.tripped and not lg.held and lg.mode == "tripped"


def test_monitor_pairs_the_converging_modes_not_the_nearest_in_frequency(monkeypatch):
    """The section's two modes converge in frequency towards flutter; a third, airspeed-independent mode
    sits nearer in (log) frequency to the flutter mode. Fed window by window (the identification is
    replaced by the exact roots, 1e-4 spreads), the monitor must pair the converging modes: the flutter
    margin of that pair lands on the eigenvalue flutter speed (1 %, as from the roots directly), and the
    critical mode is the section's less damped one."""
    import vscl_rig.analysis.monitor as monitor_module
    from vscl_rig.analysis.identification import ModalEstimate

    vf = _section_flutter_speed()
    settings = MonitorSettings(prediction=PredictionSettings(fit_span_m_s=vf))
    queue: list[list[ModalEstimate]] = []
    monkeypatch.setattr(monitor_module, "identify_window", lambda y, dt, s: queue.pop(0))
    monitor = FlutterMonitor(settings)
    third_hz = None
    for i, v in enumerate(np.linspace(0.55 * vf, 0.85 * vf, 31)):
        roots = _section_roots(v)
        (f1, g1), (f2, g2) = _fg(roots[0]), _fg(roots[1])
        third_hz = third_hz or 1.6 * f2  # nearer to the upper (flutter) mode than the lower one
        modes = [ModalEstimate(f1, g1, np.nan, 1e-4 * f1, 1e-4), ModalEstimate(f2, g2, np.nan, 1e-4 * f2, 1e-4),
                 ModalEstimate(third_hz, -0.03, np.nan, 1e-4 * third_hz, 1e-4)]
        queue.append(modes)
        update = monitor.process(monitor_module.WindowJob(1999 + 500 * i, np.zeros((2000, 1)), float(v)))
    margin = next(p for p in update.predictions if p.method == "flutter_margin")
    by_track = {e.track: e for e in update.estimates}
    lower_hz = min(e.frequency_hz for e in update.estimates)
    assert monitor.critical_track is not None and monitor.partner_track is not None, "no critical pair chosen"
    assert {by_track[monitor.critical_track].frequency_hz, by_track[monitor.partner_track].frequency_hz} \
        == {lower_hz, sorted(e.frequency_hz for e in update.estimates)[1]}
    assert by_track[monitor.critical_track].damping_g == max(e.damping_g for e in update.estimates
                                                             if e.frequency_hz != third_hz)
    print(f"\nsection flutter speed {vf:.3f} m/s; monitor's flutter margin {margin.predicted_m_s:.3f} "
          f"({margin.mode})")
    assert margin.kind == "flutter"
    assert margin.predicted_m_s == pytest.approx(vf, rel=0.01)
