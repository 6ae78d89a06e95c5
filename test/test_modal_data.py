"""Modes given from outside the plate model (vscl_rig.model.structure.modal_data): flutter on them, the file
formats, and the errors for bad input."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import PLATES

from vscl_rig.errors import ConfigError
from vscl_rig.model.aeroelastic.flutter import flutter_analysis
from vscl_rig.model.config import load_plate_config, plate_config_from_dict
from vscl_rig.model.structure.assembly import build_structural_model
from vscl_rig.model.structure.modal_data import (
    load_modal_data,
    modal_data,
    modal_data_from_mbdyn,
    read_mbdyn_fem,
)


@pytest.fixture(scope="module")
def cranked():
    """A plate beyond the shipped ones: two stacked quadrilaterals, coarse enough for quick modes."""
    data = load_plate_config(PLATES / "swept30_bkwd.yaml").model_dump(mode="json")
    data["name"] = "cranked_test"
    data["planform"] = {"kind": "cranked", "segments": [
        {"corners_xy_m": [[0.0, 0.0], [0.4, 0.0], [0.45, 0.3], [0.1, 0.3]]},
        {"corners_xy_m": [[0.1, 0.3], [0.45, 0.3], [0.55, 0.5], [0.3, 0.5]]},
    ]}
    data["aero"]["reference_chord_m"] = 0.4
    data["mesh"] = {"nx": 6, "ny": 6}
    data["modes"] = 4
    return plate_config_from_dict(data)


@pytest.fixture(scope="module")
def model(cranked):
    return build_structural_model(cranked)


def _subset(model, every: int = 2):
    """Every ``every``-th node of the plate, as another code would give its modes: on fewer points."""
    return np.arange(0, model.nodes_xy.shape[0], every)


def test_flutter_on_given_modes_matches_the_plates_own(cranked, model):
    """The plate's own modes, handed over as external data on half its nodes with another normalisation
    (x 0.01 m, so generalised masses 1e-4 kg), flutter like the plate itself: the external path (infinite-plate
    spline from scattered points, generalised masses) against the FE path (element shape functions)."""
    keep = _subset(model)
    scale = 0.01
    data = modal_data(cranked, model.nodes_xy[keep], scale * model.mode_w[keep], model.frequencies_hz,
                      generalized_mass_kg=np.full(model.n_modes, scale**2), source="the plate's own modes")
    assert np.allclose(data.mode_w, model.mode_w[keep]) and np.allclose(data.modal_stiffness, model.modal_stiffness)
    speeds = np.arange(20.0, 300.0, 2.0)
    ours = flutter_analysis(cranked, speeds, structural_model=model, boxes=(8, 8)).result.lowest_crossing()
    given = flutter_analysis(cranked, speeds, structural_model=data, boxes=(8, 8)).result.lowest_crossing()
    assert ours is not None and given is not None
    print(f"\nown modes {ours.type} {ours.speed_m_s:.2f} m/s {ours.frequency_hz:.2f} Hz; given on "
          f"{keep.size} of {model.nodes_xy.shape[0]} nodes: {given.type} {given.speed_m_s:.2f} m/s "
          f"{given.frequency_hz:.2f} Hz")
    # the spline differs from the element interpolation by up to a few % in the slopes on coarse meshes
    # (test_aero_spline: 3.7 % of the peak on 6x12); the crossing moves much less than the slopes
    assert given.type == ours.type and abs(given.speed_m_s / ours.speed_m_s - 1) < 0.03
    assert abs(given.frequency_hz / ours.frequency_hz - 1) < 0.03


def test_truncated_and_frequency_replacement(cranked, model):
    import dataclasses

    from vscl_rig.model.studies.wind_tunnel import with_frequencies

    data = modal_data(cranked, model.nodes_xy, model.mode_w, model.frequencies_hz)
    two = data.truncated(2)
    assert two.n_modes == 2 and two.mode_w.shape == (model.nodes_xy.shape[0], 2)
    moved = with_frequencies(data, 1.1 * data.frequencies_hz)
    assert np.allclose(moved.frequencies_hz, 1.1 * model.frequencies_hz) and moved.mode_w is data.mode_w
    assert dataclasses.is_dataclass(moved)
    with pytest.raises(ConfigError, match="modes: 5 asked, the modal data have 4"):
        data.truncated(5)


def _json_file(tmp_path, model, keep, **changes):
    raw = {"source": "test", "nodes_xy_m": model.nodes_xy[keep].tolist(),
           "modes": [{"frequency_hz": float(f), "generalized_mass_kg": 1.0, "w_m": model.mode_w[keep, i].tolist()}
                     for i, f in enumerate(model.frequencies_hz)]}
    for key, value in changes.items():
        if key.startswith("mode0_"):
            raw["modes"][0][key[6:]] = value
        else:
            raw[key] = value
    path = tmp_path / "modes.json"
    path.write_text(json.dumps(raw))
    return path


def test_json_file_round_trip(tmp_path, cranked, model):
    keep = _subset(model)
    data = load_modal_data(_json_file(tmp_path, model, keep), cranked)
    assert data.source == "test" and data.n_modes == model.n_modes
    assert np.allclose(data.mode_w, model.mode_w[keep]) and np.allclose(data.nodes_xy, model.nodes_xy[keep])


@pytest.mark.parametrize("changes, message", [
    ({"mode0_frequency_hz": 0.0}, r"modes\[0\]\.frequency_hz = 0\.0: must be a positive number"),
    ({"mode0_generalized_mass_kg": -1.0}, r"modes\[0\]\.generalized_mass_kg = -1\.0: must be a positive number"),
    ({"mode0_w_m": [0.0] * 3}, r"modes\[0\]\.w_m must list w at every one of the \d+ nodes, got 3"),
    ({"mode0_w_m": "nan"}, r"modes\[0\]\.w_m must list w at every one of the \d+ nodes, got str"),
    ({"mode0_frequency_hz": "fast"}, r"must be numbers"),
    ({"nodes_xy_m": [[0.0, 0.0], [1.0, 0.0]]}, r"modes\[0\]\.w_m must list w at every one of the 2 nodes"),
    ({"modes": []}, r"modes must be a non-empty list"),
])
def test_json_file_errors_name_the_field(tmp_path, cranked, model, changes, message):
    keep = _subset(model)
    with pytest.raises(ConfigError, match=message):
        load_modal_data(_json_file(tmp_path, model, keep, **changes), cranked)


def test_bad_arrays_name_the_offending_value(cranked, model):
    xy, w, f = model.nodes_xy.copy(), model.mode_w.copy(), model.frequencies_hz
    bad = w.copy()
    bad[7, 1] = np.nan
    with pytest.raises(ConfigError, match=r"w_m\[7, 1\] = nan: not a finite number"):
        modal_data(cranked, xy, bad, f)
    twice = xy.copy()
    twice[5] = twice[3]
    with pytest.raises(ConfigError, match=r"nodes 3 and 5 are both at"):
        modal_data(cranked, twice, w, f)
    outside = xy.copy()
    outside[4] = [2.0, 0.25]
    with pytest.raises(ConfigError, match=r"node 4 at \[2\.0, 0\.25\] m is .* outside the planform of cranked_test"):
        modal_data(cranked, outside, w, f)
    zero = w.copy()
    zero[:, 2] = 0.0
    with pytest.raises(ConfigError, match=r"modes\[2\]\.w_m is zero at every node"):
        modal_data(cranked, xy, zero, f)
    with pytest.raises(ConfigError, match="all 4 nodes lie on one line"):
        modal_data(cranked, [[0.1, 0.1], [0.2, 0.1], [0.3, 0.1], [0.35, 0.1]], np.ones((4, 1)), [10.0])


def test_unreadable_files(tmp_path, cranked):
    with pytest.raises(ConfigError, match="cannot be read"):
        load_modal_data(tmp_path / "missing.json", cranked)
    broken = tmp_path / "broken.json"
    broken.write_text("{not json")
    with pytest.raises(ConfigError, match=r"not JSON \(line 1"):
        load_modal_data(broken, cranked)
    with pytest.raises(ConfigError, match="missing field 'modes'"):
        broken.write_text(json.dumps({"nodes_xy_m": []}))
        load_modal_data(broken, cranked)


def _fem_text(xy, shapes, masses, stiffnesses, extra_nodes=0) -> str:
    """An MBDyn modal data file (the records a flutter analysis reads) in the layout MBDyn's tests use."""
    n_nodes, n_modes = xy.shape[0], shapes.shape[1]
    lines = ["** MBDyn MODAL DATA FILE: test", "** RECORD GROUP 1, HEADER",
             f"      REV0 {n_nodes + extra_nodes} {n_modes} 0 0 0", "**", "** RECORD GROUP 2, FINITE ELEMENT NODE LIST"]
    labels = list(range(1, n_nodes + 1 + extra_nodes))
    lines += [" ".join(str(v) for v in labels[i:i + 6]) for i in range(0, len(labels), 6)]
    for group, column in ((5, 0), (6, 1)):
        lines += ["**", f"** RECORD GROUP {group}, NODAL {'XY'[column]} COORDINATES"]
        lines += [f" {v:.6f}" for v in xy[:, column]]
    lines += ["**", "** RECORD GROUP 7, NODAL Z COORDINATES"] + [" 0.000000"] * n_nodes
    lines += ["**", "** RECORD GROUP 8, MODE SHAPES"]
    for k in range(n_modes):
        lines.append(f"**    NORMAL MODE SHAPE #  {k + 1}")
        lines += [f"0 0 {shapes[i, k]:.9e} 0 0 0" for i in range(n_nodes)]
    for group, diag in ((9, masses), (10, stiffnesses)):
        lines += ["**", f"** RECORD GROUP {group}, MODAL {'MASS' if group == 9 else 'STIFFNESS'} MATRIX"]
        lines += [" ".join(f"{diag[i] if i == j else 0.0:.9e}" for j in range(n_modes)) for i in range(n_modes)]
    return "\n".join(lines) + "\n"


def test_mbdyn_modal_file(tmp_path, cranked, model):
    keep = _subset(model)
    masses = np.array([4e-4, 2.5e-5, 2.5e-5, 2.5e-5])
    stiffnesses = masses * model.omega_rad_s**2
    path = tmp_path / "plate.fem"
    path.write_text(_fem_text(model.nodes_xy[keep], model.mode_w[keep] * np.sqrt(masses), masses, stiffnesses))
    fem = read_mbdyn_fem(path)
    assert fem.shapes.shape == (keep.size, 6, 4) and np.allclose(fem.frequencies_hz, model.frequencies_hz, rtol=1e-8)
    data = modal_data_from_mbdyn(fem, cranked, source="plate.fem")
    assert np.allclose(data.mode_w, model.mode_w[keep], rtol=1e-6, atol=1e-9 * np.abs(model.mode_w).max())
    # a header that promises more nodes than the records hold
    path.write_text(_fem_text(model.nodes_xy[keep], model.mode_w[keep], masses, stiffnesses, extra_nodes=2))
    with pytest.raises(ConfigError, match=r"coordinates \(groups 5-7\) has \d+ values, the header"):
        read_mbdyn_fem(path)
    path.write_text("** nothing here\n")
    with pytest.raises(ConfigError, match="record group 1 is missing"):
        read_mbdyn_fem(path)


@pytest.fixture(scope="module")
def given_model(cranked, model, tmp_path_factory):
    """Model files of the cranked plate (no patches) built on its own modes and on the same modes given from
    outside on half its nodes, the tip mid-point not among them (the spline must interpolate there): (own
    plant, given plant, given report, given model file)."""
    from vscl_rig.model.build import BuildOptions, build_with_report
    from vscl_rig.model.modelfile import save_plant_model

    keep = _subset(model)
    keep = keep[keep != model.tip_node]
    data = modal_data(cranked, model.nodes_xy[keep], model.mode_w[keep], model.frequencies_hz,
                      source="the plate's own modes on half its nodes")
    options = BuildOptions(speeds_m_s=np.arange(20.0, 301.0, 5.0), boxes=(8, 8))
    own, _ = build_with_report(cranked, options)
    given, report = build_with_report(cranked, options, modal_data=data)
    path = tmp_path_factory.mktemp("given_modes") / "given.npz"
    save_plant_model(given, path)
    return own, given, report, path


def test_a_model_file_on_given_modes_matches_the_plates_own(model, given_model):
    """``vscl-rig build --modal-data``: the plant model on modes given from outside is that of the plate's own
    modes (p-k and RFA flutter speeds within the 3 % of the flutter test above; the tip displacement row,
    splined to the tip mid-point from half the nodes, within 3 % of the row's largest entry, the spline's
    accuracy on slopes, test_aero_spline), open loop, and
    its model file says where the modes came from."""
    from vscl_rig.model.aeroelastic.plant import MODAL_DATA_OPEN_LOOP
    from vscl_rig.model.modelfile import load_plant_model

    own, given, report, path = given_model
    print(f"\nown: p-k {own.flutter_speed_m_s:.2f} m/s, RFA {own.build.rfa_flutter_speed_m_s:.2f} m/s; given: p-k "
          f"{given.flutter_speed_m_s:.2f} m/s, RFA {report.rfa_flutter_speed_m_s:.2f} m/s; tip rows "
          f"{np.round(own.modal.tip_displacement_row, 4)} / {np.round(given.modal.tip_displacement_row, 4)}")
    assert own.flutter_speed_m_s is not None and given.flutter_speed_m_s is not None
    assert abs(given.flutter_speed_m_s / own.flutter_speed_m_s - 1) < 0.03
    assert abs(report.rfa_flutter_speed_m_s / own.build.rfa_flutter_speed_m_s - 1) < 0.03
    assert np.allclose(given.tip_position_m, model.tip_xy)
    row_own, row_given = own.modal.tip_displacement_row, given.modal.tip_displacement_row
    assert np.abs(row_given - row_own).max() < 0.03 * np.abs(row_own).max()
    assert np.array_equal(given.modal.tip_force_input, row_given)
    assert given.n_actuators == 0 and given.n_sensors == 0 and given.schedule is None
    assert given.open_loop_only == MODAL_DATA_OPEN_LOOP
    again = load_plant_model(path)
    assert again.build is not None, "the model file read back has no build record"
    record = again.build.modal_data
    assert record is not None and record["source"] == "the plate's own modes on half its nodes"
    assert record["modes"] == model.n_modes and len(record["sha256"]) == 64
    assert again.open_loop_only == MODAL_DATA_OPEN_LOOP and own.build.modal_data is None


def test_build_cli_on_given_modes(tmp_path, cranked, model):
    """The CLI: ``--modal-data`` builds an open-loop model file and reports the modes' provenance; a file on
    another planform is refused in one line naming the point."""
    import subprocess
    import sys

    import yaml
    from conftest import REPO

    plate = tmp_path / "cranked.yaml"
    plate.write_text(yaml.safe_dump(cranked.model_dump(mode="json"), sort_keys=False))
    modes = _json_file(tmp_path, model, _subset(model))
    cmd = [sys.executable, "-m", "vscl_rig.cli", "build", str(plate), "--modal-data", str(modes), "--boxes", "6x6",
           "--speeds", "20:300:10", "-o", str(tmp_path / "given.npz"), "--json", "--quiet", "--mach", "0.3",
           "--density", "0.6"]
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=REPO, timeout=600)
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout)
    assert result["modal_data"]["file"] == str(modes) and result["modal_data"]["modes"] == model.n_modes
    assert "given from outside" in result["open_loop_only"] and result["schedule_airspeeds_m_s"] is None
    # the flow of the model is the one asked: its p-k flutter speed is flutter's at that Mach number and density
    given = load_modal_data(modes, cranked)
    pk = flutter_analysis(cranked, np.arange(20.0, 301.0, 10.0), mach=0.3, rho=0.6, boxes=(6, 6),
                          structural_model=given).result.first("flutter")
    assert result["mach"] == 0.3 and result["air_density_kg_m3"] == 0.6
    assert pk is not None and result["flutter_speed_m_s"] == pytest.approx(pk.speed_m_s, rel=1e-9)
    for flag, value, message in (("--mach", "1.2", "--mach 1.2: must be in [0, 1)"),
                                 ("--density", "-1", "--density -1.0: must be > 0")):
        refused = subprocess.run([*cmd, flag, value], capture_output=True, text=True, cwd=REPO, timeout=600)
        assert refused.returncode == 2 and message in refused.stderr and "Traceback" not in refused.stderr
    far = _json_file(tmp_path, model, _subset(model), nodes_xy_m=(model.nodes_xy[_subset(model)] + 5.0).tolist())
    bad = subprocess.run([*cmd[:6], str(far), *cmd[7:]], capture_output=True, text=True, cwd=REPO, timeout=600)
    assert bad.returncode == 2 and "outside" in bad.stderr and "Traceback" not in bad.stderr, bad.stderr


@pytest.mark.ros
def test_the_rig_runs_a_model_on_given_modes(given_model, domain, tmp_path):
    """The open-loop acceptance criterion of the shipped plates, on the model built from given modes: a
    lockstep ramp through its p-k flutter speed trips within 5 % above it (test_open_loop_plates for the
    plate's own modes; no --open-loop given: the launcher runs it open loop because it has no schedule)."""
    import math
    import os

    from rig_fixtures import run_rig_cli, write_profile

    _, given, _, path = given_model
    v_flutter = given.flutter_speed_m_s
    profile = write_profile(tmp_path / "ramp.yaml", round(0.95 * v_flutter), [
        {"hold": {"duration_s": 0.5}}, {"ramp": {"to_m_s": round(1.15 * v_flutter), "rate_m_s2": 1.0}}])
    args = ["--model", str(path), "--profile", str(profile), "--lockstep", "--quiet",
            "--allow-open-loop-above-flutter", "--timeout", "900", "--log-dir", str(tmp_path / "logs")]
    code, result, stderr = run_rig_cli(args, dict(os.environ), timeout_s=1200)
    assert code == 0, stderr
    print(f"\ngiven modes: p-k flutter {v_flutter:.2f} m/s, trip at {result['trip_airspeed_m_s']} m/s, "
          f"{result['steps']} steps, max tip {result['max_tip_amplitude_m']}")
    assert "given from outside" in result["open_loop_only"] and not result["controller_enabled"]
    assert result["tripped"] and v_flutter <= result["trip_airspeed_m_s"] <= 1.05 * v_flutter
    assert math.isfinite(result["max_tip_amplitude_m"]) and result["max_tip_amplitude_m"] > 0.01
