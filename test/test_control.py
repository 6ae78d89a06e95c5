"""State-space models, pole placement, observers, saturation, the model file."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import PLATES, load_validation, print_table

from vscl_rig.errors import ModelError, ModelFileError
from vscl_rig.model.aeroelastic.flutter import flutter_analysis
from vscl_rig.model.aeroelastic.modal import ModalModel
from vscl_rig.model.aeroelastic.plant import initial_state
from vscl_rig.model.aeroelastic.statespace import rfa_statespace
from vscl_rig.model.build import BuildOptions, build_with_report, rfa_flutter_speed
from vscl_rig.model.config import load_plate_config
from vscl_rig.model.control import design as cd
from vscl_rig.model.control.closedloop import recoverable_disturbance_m, simulate
from vscl_rig.model.modelfile import load_plant_model, save_plant_model
from vscl_rig.model.studies.flutter_control import envelope_rate, frozen_k_case

SPEEDS = np.arange(30.0, 320.0 + 1e-9, 5.0)


@pytest.fixture(scope="module")
def bkwd1_plant():
    return build_with_report(PLATES / "bkwd1.yaml", BuildOptions(speeds_m_s=SPEEDS))


def _rate_matches(case, closed: bool) -> None:
    """The measured envelope growth rate equals max Re of the eigenvalues (the slowest / fastest mode)."""
    poles = case.closed_loop_poles if closed else case.open_loop_poles
    signal = case.tip_closed_m if closed else case.tip_open_m
    measured = envelope_rate(case.t_s, signal, t_from_s=0.05)
    # 3 % (or 0.3 1/s): the envelope fit on sampled peaks of a multi-mode signal, not of one pure mode
    assert measured == pytest.approx(np.max(poles.real), rel=0.03, abs=0.3), (measured, np.max(poles.real))


def test_frozen_k_swept30_decays_at_175_and_grows_at_200():
    data = load_validation("flutter_swept30_cscl.json")
    cfg = load_plate_config(PLATES / "swept30_bkwd.yaml")
    fa = flutter_analysis(cfg, np.arange(50.0, 301.0, 25.0))
    model = ModalModel.from_structural(fa.structural_model)
    rows = []
    for V, k, grows in [(175.0, 0.29, False), (200.0, 0.2325, True)]:
        case = frozen_k_case(model, fa.gaf.at(k), V, k, 1.225, data["reference_chord_m"], sigma=20.0)
        rows.append([V, k, float(np.max(case.open_loop_poles.real)), envelope_rate(case.t_s, case.tip_open_m, 0.05)])
        assert case.open_loop_growing == grows
        _rate_matches(case, closed=False)
        assert case.closed_loop_decaying
    print_table("swept30 backward, frozen-k", ["V", "k", "max Re(p)", "measured rate"], rows)


@pytest.mark.parametrize("plate", ["bkwd1", "bkwd2"])
def test_frozen_k_tapered_plates_just_above_flutter(plate):
    cfg = load_plate_config(PLATES / f"{plate}.yaml")
    fa = flutter_analysis(cfg, SPEEDS)
    flutter = fa.result.first("flutter")
    assert flutter is not None, f"{plate}: no flutter crossing"
    vf = flutter.speed_m_s
    V = 1.05 * vf
    _, k = fa.result.critical_mode(V)
    case = frozen_k_case(ModalModel.from_structural(fa.structural_model), fa.gaf.at(k), V, k, 1.225,
                         cfg.reference_chord_m, sigma=20.0, inputs="modal", rule="paper")
    print(f"{plate}: flutter {vf:.1f} m/s; at {V:.1f} m/s max Re open {case.open_loop_poles.real.max():.2f}, "
          f"closed {case.closed_loop_poles.real.max():.2f} 1/s")
    assert case.open_loop_growing and case.closed_loop_decaying
    assert cd.poles_match(case.closed_loop_poles, case.target_poles, 1e-6)
    _rate_matches(case, closed=False)
    _rate_matches(case, closed=True)


def test_rfa_model_reproduces_pk_flutter_speed(bkwd1_plant):
    plant, report = bkwd1_plant
    v_rfa = rfa_flutter_speed(plant)
    print(f"p-k {plant.flutter_speed_m_s:.2f} m/s, RFA {v_rfa:.2f} m/s, fit error {100 * report.rfa_max_error:.2f} %")
    assert v_rfa == pytest.approx(plant.flutter_speed_m_s, rel=0.02)  # within 2 % (the RFA fit error over k <= 3)
    sys = rfa_statespace(plant, 100.0)
    assert sys.nstates == plant.n_states and "tip_displacement" in sys.output_labels


def test_pbh_versus_naive_rank(bkwd1_plant):
    plant, report = bkwd1_plant
    from vscl_rig.model.build import design_at

    d = design_at(plant.modal, report.flutter.gaf, report.flutter.result, 100.0, 1.225,
                  plant.reference_chord_m, BuildOptions())
    A, B, C = d.A, d.B, d.C  # frozen-k design model: one actuator voltage, one sensor voltage
    rep = cd.pbh_controllability(A, B)
    assert rep.passed and rep.raw_matrix_condition > 1e15
    import control

    assert np.linalg.matrix_rank(control.ctrb(A, B)) < A.shape[0]  # the naive test wrongly says 'not controllable'
    assert cd.pbh_observability(A, C).passed
    with pytest.raises(ModelError, match="not controllable"):
        cd.require_controllable(A, np.zeros_like(B))
    assert rep.mu.min() > 1e-2  # every frozen-k mode well controllable by the one actuator voltage
    # the RFA model's lag roots are n-fold clusters that one input barely moves (PBH measure ~1e-6): placing
    # them would need enormous gains, which is why the schedule's observer is a Kalman filter
    A_rfa, B_rfa = plant.state_matrix(100.0), plant.input_matrix()[:, :1]
    assert cd.pbh_controllability(A_rfa, B_rfa).mu.min() < 1e-4


def test_voltage_model_bkwd1_at_1p1_flutter(bkwd1_plant):
    plant, report = bkwd1_plant
    V = 1.1 * plant.flutter_speed_m_s
    A, B, K, L = plant.schedule.interpolate(V)
    assert np.max(np.linalg.eigvals(plant.state_matrix(V)).real) > 20.0  # strongly unstable (~ +30 1/s)
    assert np.max(np.linalg.eigvals(A - B @ K).real) <= -5.0 + 1e-6  # the schedule's margin: all poles at Re <= -5 1/s
    from vscl_rig.model.build import LoopDesign, sampled_closed_loop_radius, separation_poles

    design = LoopDesign(A=A, B=B, C=plant.schedule.design_C, K=K, L=L)
    # observer + controller on the RFA plant: every closed-loop pole at Re <= -5 1/s as well (separation:
    # eig(A - B K) and eig(A - L C) of the RFA-based schedule)
    assert np.max(separation_poles(plant, design, V).real) <= -5.0
    # and the rig's sampled implementation (1 kHz, held measurements) is stable there
    assert sampled_closed_loop_radius(plant, design, V, 1000.0) < 1.0
    assert plant.closed_loop_verified_max_m_s >= V
    x0 = initial_state(plant, "flutter", 1e-3)
    assert simulate(plant, V, x0, closed_loop=False).diverged
    run = simulate(plant, V, x0)
    imp = simulate(plant, V, tip_impulse_n_s=1e-3)  # 1 N x 1 ms
    assert run.recovered(1e-3) and np.max(np.abs(run.voltage_v)) <= plant.voltage_limit_v
    assert imp.recovered(np.max(np.abs(imp.tip_m)))
    print(f"bkwd1 at {V:.1f} m/s: 1 mm -> peak {run.peak_voltage_v:.0f} V (demand {run.unsaturated_peak_v:.0f} V);"
          f" 1 N x 1 ms -> peak {imp.peak_voltage_v:.1f} V")


@pytest.mark.slow
def test_recoverable_disturbance_and_highest_airspeed(bkwd1_plant):
    plant, _ = bkwd1_plant
    vf = plant.flutter_speed_m_s
    amp = recoverable_disturbance_m(plant, 1.1 * vf, tol_m=5e-5, duration_s=1.5)
    speeds = np.arange(vf, 1.4 * vf, 0.02 * vf)
    ok = [v for v in speeds
          if simulate(plant, v, initial_state(plant, "flutter", 1e-3), duration_s=1.5).recovered(1e-3)]
    highest = max(ok) if ok else None
    print(f"recoverable flutter-mode disturbance at 1.1 x {vf:.1f} m/s: {1e3 * amp:.2f} mm (reference design about "
          f"2.7 mm); highest airspeed recovering 1 mm: {highest:.1f} m/s = {highest / vf:.2f} x flutter")
    # bounded region: more than the 1 mm the rig uses, less than the unbounded recovery of a linear loop;
    # the reference design's 2.7 mm (docs/spec.md §6) came from another controller;
    # the same order of magnitude is what is checked
    assert 1e-3 < amp < 1e-2
    assert highest is not None and highest >= 1.1 * vf


def test_model_file_round_trip_and_corruption(bkwd1_plant, tmp_path):
    plant, _ = bkwd1_plant
    path = tmp_path / "bkwd1.npz"
    sha = save_plant_model(plant, path)
    assert len(sha) == 64
    back = load_plant_model(path)
    for name in ("modal_stiffness", "actuator_input", "rfa_coeffs", "qhh_table", "pk_table"):
        np.testing.assert_array_equal(getattr(back, name), getattr(plant, name))
    assert back.schedule is not None, "the model file read back has no controller schedule"
    np.testing.assert_array_equal(back.schedule.K, plant.schedule.K)
    assert back.config_sha256 == plant.config_sha256 and "bkwd1" in back.config_yaml
    assert back.flutter_speed_m_s == plant.flutter_speed_m_s and back.divergence_speed_m_s is None
    np.testing.assert_array_equal(back.state_matrix(200.0), plant.state_matrix(200.0))
    # corrupted: flip bytes in the middle
    raw = bytearray(path.read_bytes())
    raw[len(raw) // 2 : len(raw) // 2 + 64] = bytes(64)
    bad = tmp_path / "bad.npz"
    bad.write_bytes(bytes(raw))
    with pytest.raises(ModelFileError):
        load_plant_model(bad)
    (tmp_path / "trunc.npz").write_bytes(path.read_bytes()[:1000])
    with pytest.raises(ModelFileError, match="not a readable"):
        load_plant_model(tmp_path / "trunc.npz")
    with pytest.raises(ModelFileError, match="does not exist"):
        load_plant_model(tmp_path / "none.npz")


#: the arrays of a version-1 model file of a built plate before the critical mode was stored (as
#: ``vscl-rig build`` wrote them then): the file layout this version still reads
FORMAT_1_ARRAYS = {
    "actuator_input", "air_density_kg_m3", "airspeed_range_m_s", "config_sha256", "config_yaml",
    "divergence_speed_m_s", "extras_json", "flutter_frequency_hz", "flutter_speed_m_s", "format", "format_version",
    "frequencies_hz", "k_table", "lag_roots", "mach", "modal_stiffness", "payload_sha256", "pk_speeds_m_s",
    "pk_table", "plate_name", "qhh_table", "reference_chord_m", "rfa_coeffs", "schedule.K", "schedule.L",
    "schedule.airspeeds_m_s", "schedule.design_A", "schedule.design_B", "schedule.design_C", "schedule.method",
    "sensor_output", "tip_displacement_row", "tip_force_input", "tip_position_m", "voltage_limit_v"}


def test_model_file_layout_and_an_older_file_loads(bkwd1_plant, tmp_path):
    """The plant contains its modal model and a typed build record; the file keeps the version-1 layout
    (flat modal arrays, the record as ``extras_json``), and a file without the newer ``critical_mode``
    loads (its frozen-k plant falls back to the least damped mode)."""
    from vscl_rig.model.aeroelastic.frozen_k import FrozenKPlant
    from vscl_rig.model.modelfile import _payload_hash

    plant, report = bkwd1_plant
    path = tmp_path / "new.npz"
    save_plant_model(plant, path)
    with np.load(path) as npz:
        arrays = {k: npz[k] for k in npz.files}
    assert set(arrays) == FORMAT_1_ARRAYS | {"critical_mode"} and int(arrays["critical_mode"]) == plant.critical_mode
    assert plant.critical_mode == report.flutter.result.first("flutter").mode
    record = json.loads(str(arrays["extras_json"]))
    assert record["closed_loop_verified_max_m_s"] == report.closed_loop_verified_max_m_s
    assert record["natural_frequencies_hz"] == plant.frequencies_hz.tolist()
    assert len(record["schedule_checks"]) == len(report.schedule_checks)
    # the older file: no critical_mode
    del arrays["critical_mode"], arrays["payload_sha256"]
    arrays["payload_sha256"] = np.asarray(_payload_hash(arrays))
    np.savez(tmp_path / "old.npz", **arrays)
    old = load_plant_model(tmp_path / "old.npz")
    assert old.critical_mode is None and old.plate_name == "bkwd1"
    assert isinstance(old.modal, ModalModel) and old.modal.name == plant.modal.name
    for name in ("modal_stiffness", "actuator_input", "sensor_output", "tip_force_input", "tip_displacement_row"):
        np.testing.assert_array_equal(getattr(old.modal, name), getattr(plant.modal, name))
    assert old.build is not None, "the older file read back has no build record"
    assert old.build.schedule_checks == tuple(report.schedule_checks)
    assert old.build.boxes == tuple(report.flutter.gaf.boxes)
    assert old.closed_loop_verified_max_m_s == report.closed_loop_verified_max_m_s
    np.testing.assert_array_equal(old.state_matrix(200.0), plant.state_matrix(200.0))
    fk = FrozenKPlant(old)
    assert old.pk_speeds_m_s is not None and old.pk_table is not None, "the older file has no p-k table"
    v = float(old.pk_speeds_m_s[10])
    assert fk.reduced_frequency(v) == pytest.approx(old.pk_table[np.argmax(old.pk_table[:, 10, 2]), 10, 1])


def test_model_file_unknown_version(bkwd1_plant, tmp_path):
    plant, _ = bkwd1_plant
    path = tmp_path / "v.npz"
    save_plant_model(plant, path)
    with np.load(path) as npz:
        arrays = {k: npz[k] for k in npz.files}
    arrays["format_version"] = np.asarray(99)
    np.savez(tmp_path / "v99.npz", **arrays)
    with pytest.raises(ModelFileError, match="format_version 99"):
        load_plant_model(tmp_path / "v99.npz")


def test_refuses_airspeed_outside_model_range(bkwd1_plant):
    plant, _ = bkwd1_plant
    with pytest.raises(ModelError, match="outside the model's range"):
        plant.state_matrix(plant.airspeed_range_m_s[1] + 1.0)
    with pytest.raises(ModelError):
        plant.state_matrix(float("nan"))


def test_lqr_kalman_offset_and_schedule_interpolation(bkwd1_plant):
    plant, _ = bkwd1_plant
    sched = plant.schedule
    V = 1.1 * plant.flutter_speed_m_s
    A, B, K, L = sched.interpolate(V)
    C = sched.design_C
    K_lqr = cd.lqr_gain(A, B)
    assert np.max(np.linalg.eigvals(A - B @ K_lqr).real) < 0  # LQR stabilises the flutter point too
    L_kf = cd.observer_gain(A, C, method="kalman", sensor_noise=np.eye(1) * 1e-6)
    assert np.max(np.linalg.eigvals(A - L_kf @ C).real) < 0
    N = cd.reference_offset(A, B, C, K)
    dc = C @ np.linalg.solve(-(A - B @ K), B @ N)  # steady-state sensor output per unit reference
    np.testing.assert_allclose(dc, np.eye(1), rtol=1e-8)
    # interpolation returns the design exactly at the scheduled airspeeds and blends linearly between them
    v0, v1 = sched.airspeeds_m_s[5], sched.airspeeds_m_s[6]
    np.testing.assert_array_equal(sched.interpolate(v0)[2], sched.K[5])
    np.testing.assert_allclose(sched.interpolate(0.5 * (v0 + v1))[2], 0.5 * (sched.K[5] + sched.K[6]))


def test_delay_margin_matches_time_simulation(bkwd1_plant):
    """The eigenvalue-based delay margin of the schedule check agrees with delayed time simulations."""
    plant, _ = bkwd1_plant
    from vscl_rig.model.build import LoopDesign, delay_margin_steps

    V = 210.0
    A, B, K, L = plant.schedule.interpolate(V)
    margin = delay_margin_steps(plant, LoopDesign(A=A, B=B, C=plant.schedule.design_C, K=K, L=L), V, 1000.0)
    assert margin >= 1
    # small disturbance (linear regime, far from saturation): margin steps late recovers, one more diverges
    x0 = initial_state(plant, "flutter", 1e-5)
    ok = simulate(plant, V, x0, duration_s=3.0, command_delay_steps=margin)
    bad = simulate(plant, V, x0, duration_s=3.0, command_delay_steps=margin + 1)
    print(f"delay margin at {V} m/s: {margin} step(s); final amplitudes {ok.final_amplitude_m():.3g} / "
          f"{bad.final_amplitude_m():.3g} m from 1e-5 m")
    assert ok.final_amplitude_m() < 1e-5
    assert bad.final_amplitude_m() > 1e-5
