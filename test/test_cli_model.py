"""`vscl-rig build`, `transient`, `control` end to end through the CLI."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from conftest import REPO


def _cli(*args, timeout=600):
    return subprocess.run([sys.executable, "-m", "vscl_rig.cli", *args], capture_output=True, text=True, cwd=REPO,
                          timeout=timeout)


def test_build_json_and_load(tmp_path):
    out = tmp_path / "bkwd1.npz"
    proc = _cli("build", "bkwd1", "-o", str(out), "--json")
    assert proc.returncode == 0, proc.stderr
    res = json.loads(proc.stdout)
    assert {"path", "sha256", "flutter_speed_m_s", "divergence_speed_m_s"} <= set(res)
    assert res["path"] == str(out) and out.is_file() and res["divergence_speed_m_s"] is None
    assert 150.0 < res["flutter_speed_m_s"] < 250.0
    import hashlib

    assert hashlib.sha256(out.read_bytes()).hexdigest() == res["sha256"]


def test_transient_json():
    proc = _cli("transient", "frwd2", "--controlled", "--json")
    assert proc.returncode == 0, proc.stderr
    res = json.loads(proc.stdout)
    assert res["controlled"] is True
    assert res["tip_amplitude_last_0p1s_m"] * 20 < res["uncontrolled_tip_amplitude_last_0p1s_m"]
    assert res["tip_peak_m"] > 0


def test_control_json():
    proc = _cli("control", "bkwd1", "--speed", "218", "--json")
    assert proc.returncode == 0, proc.stderr
    res = json.loads(proc.stdout)
    assert res["open_loop_growing"] is True and res["closed_loop_decaying"] is True
    assert 0 < res["peak_voltage_v"] <= 1000.0
    assert len(res["open_loop_poles"]) == 8 and len(res["closed_loop_poles"]) == 8


@pytest.mark.slow
def test_control_modal_on_a_plate_without_patches():
    """The source's idealised modal-force design on a plate without AFC patches (structure, Qhh, p-k only)."""
    proc = _cli("control", str(REPO / "config" / "plates" / "swept30_bkwd.yaml"), "--speed", "200",
                "--input", "modal", "--json", "--quiet")
    assert proc.returncode == 0, proc.stderr
    res = json.loads(proc.stdout)
    assert res["input"] == "modal" and res["peak_voltage_v"] is None
    assert res["open_loop_growing"] is True and res["closed_loop_decaying"] is True  # 200 m/s > its flutter speed
    assert 150.0 < res["flutter_speed_m_s"] < 200.0


def test_bad_arguments_one_line_exit_2(tmp_path):
    for args in (["control", "bkwd1", "--speed", "-3"], ["build", "bkwd1", "-o", str(tmp_path / "x.txt")],
                 ["transient", "nosuchplate"], ["build", "bkwd1", "-o", str(tmp_path / "a.npz"), "--speeds", "5:1:1"]):
        proc = _cli(*args)
        assert proc.returncode == 2, (args, proc.stderr)
        assert "Traceback" not in proc.stderr
        assert len(proc.stderr.strip().splitlines()) == 1, proc.stderr


def test_flutter_on_given_modes(tmp_path):
    """`flutter --modal-data`: the AGARD 445.6 wing on the report's FE modes, through the CLI, as the core
    computes it; bad input is one line and exit 2."""
    import numpy as np

    from vscl_rig.model.aeroelastic.flutter import flutter_analysis
    from vscl_rig.model.config import load_plate_config
    from vscl_rig.model.structure.modal_data import load_modal_data

    modes = REPO / "test/data/agard445_6_yates_modes.json"
    args = ["flutter", "agard445_weakened", "--modal-data", str(modes), "--mach", "0.499", "--density", "0.42776",
            "--boxes", "8x8", "--speeds", "100:300:5", "--modes", "3"]
    proc = _cli(*args, "--json", "--plot", str(tmp_path / "plots"))
    assert proc.returncode == 0, proc.stderr
    res = json.loads(proc.stdout)
    assert res["modal_data"]["modes"] == 3 and res["modal_data"]["points"] == 121
    assert "Yates" in res["modal_data"]["source"] and len(res["frequencies_hz"]) == 3
    config = load_plate_config(REPO / "config/plates/agard445_weakened.yaml")
    api = flutter_analysis(config, np.arange(100.0, 300.0 + 1e-9, 5.0), mach=0.499, rho=0.42776, boxes=(8, 8),
                           structural_model=load_modal_data(modes, config).truncated(3))
    crossing = api.result.lowest_crossing()
    assert crossing is not None, "no crossing from the API"
    assert abs(res["flutter_speed_m_s"] - crossing.speed_m_s) < 1e-6
    assert sorted(p.name for p in (tmp_path / "plots").iterdir()) == ["vf.png", "vg.png"]
    for extra, message in ((["--spline", "fe"], "--spline fe: given modes have no element shape functions"),
                           (["--modes", "9"], "modes: 9 asked, the modal data have 4")):
        bad = _cli(*[a for a in args if a not in ("--modes", "3")], *extra)
        assert bad.returncode == 2 and message in bad.stderr and "Traceback" not in bad.stderr, bad.stderr
    other = _cli("flutter", "bkwd1", "--modal-data", str(modes))
    assert other.returncode == 2 and "outside the planform of bkwd1" in other.stderr
    assert len(other.stderr.strip().splitlines()) == 1
