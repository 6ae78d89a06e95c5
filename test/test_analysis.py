"""Bag analysis: a synthetic ramp bag (written with rosbags in the test) whose flutter-mode damping
crosses zero at a known airspeed; the CLI's JSON, report and comparison; bad bags give one-line errors.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest

from vscl_rig.analysis.bagio import IncrementalBagWriter, typestore
from vscl_rig.analysis.ramp import analyze_ramp, extract_signals
from vscl_rig.analysis.synthetic import synthetic_ramp, write_ramp_bag

ONSET_M_S = 195.0
VSCL_RIG = [sys.executable, "-m", "vscl_rig.cli"]


@pytest.fixture(scope="module")
def ramp(tmp_path_factory):
    data = synthetic_ramp(onset_m_s=ONSET_M_S, v_start_m_s=160.0, v_max_m_s=215.0, seed=0)
    bag = tmp_path_factory.mktemp("ramp") / "synthetic_ramp"
    write_ramp_bag(bag, data)
    return data, bag


def run_cli(*args, timeout=300):
    env = dict(os.environ, MPLBACKEND="Agg")
    return subprocess.run([*VSCL_RIG, *map(str, args)], capture_output=True, text=True, timeout=timeout, env=env)


def test_synthetic_ramp_onset_frequency_and_trip(ramp):
    data, bag = ramp
    analysis = analyze_ramp(extract_signals(bag))
    at = analysis.estimate_at(0.9 * ONSET_M_S)
    assert at is not None, "no estimate of the critical mode"
    f_true = data["frequency_hz"](at.airspeed_m_s)[1]
    print(f"onset {analysis.flutter_onset_m_s:.2f} +/- {analysis.flutter_onset_std_m_s} m/s (true {ONSET_M_S}); "
          f"f at {at.airspeed_m_s:.1f} m/s: {at.frequency_hz:.2f} Hz (true {f_true:.2f}); "
          f"trip {analysis.trip_airspeed_m_s} m/s ({analysis.trip_source}, true {data['trip_airspeed_m_s']})")
    assert analysis.flutter_onset_m_s == pytest.approx(ONSET_M_S, rel=0.05)
    assert at.frequency_hz == pytest.approx(f_true, rel=0.03)
    assert analysis.trip_source == "diagnostics"
    assert analysis.trip_airspeed_m_s == pytest.approx(data["trip_airspeed_m_s"])
    crit = [e for e in analysis.estimates if e.mode == analysis.critical_mode]
    assert all(e.damping_g < 0 for e in crit if e.airspeed_m_s < 0.95 * ONSET_M_S)
    assert analysis.topics["/plant/tip_displacement"] == data["t_s"].size


def test_cli_json_report_and_comparison(ramp, tmp_path):
    _, bag = ramp
    result = run_cli("analyze", bag, bag, "--json", "--report", tmp_path / "report")
    assert result.returncode == 0, result.stderr
    assert "identification: window" in result.stderr and "V = " in result.stderr  # progress while identifying
    out = json.loads(result.stdout)
    for key in ("estimates", "flutter_onset_m_s", "trip_airspeed_m_s", "pk_flutter_speed_m_s", "topics"):
        assert key in out
    assert {"V_m_s", "frequency_hz", "damping", "mode"} <= set(out["estimates"][0])
    assert len(out["bags"]) == 2 and out["bags"][1]["flutter_onset_m_s"] == out["flutter_onset_m_s"]
    assert out["topics"]["/tunnel/airspeed"] > 0
    for name in ("report.md", "time_history.png", "spectrogram.png", "damping_vs_airspeed.png",
                 "frequency_vs_airspeed.png"):
        assert (tmp_path / "report" / name).stat().st_size > 0
    assert "bag 2" in (tmp_path / "report" / "report.md").read_text()
    text = run_cli("analyze", bag, "--quiet")
    assert text.returncode == 0 and "flutter onset from data" in text.stdout and not text.stderr.strip()
    report = (tmp_path / "report" / "report.md").read_text()
    from vscl_rig.analysis.report import ESTIMATE_COLUMNS, SUMMARY_MEANINGS

    assert "| loop |" in report and "Run: bag 1" in report
    for name in SUMMARY_MEANINGS:
        assert f"| {name} |" in report and f"**{name}**" in report  # every row shown and explained
    header = next(ln for ln in report.splitlines() if ln.startswith("| V [m/s] |"))
    for column, _ in ESTIMATE_COLUMNS:
        assert f" {column} |" in header and f"**{column}**" in report  # every column explained


def test_loop_state_and_critical_mode_explained(ramp):
    """Open/closed loop from the recorded signals; a closed-loop run whose least damped mode is not the
    p-k flutter mode says why."""
    import dataclasses

    from vscl_rig.analysis.ramp import loop_state, pk_flutter_mode

    _, bag = ramp
    signals = extract_signals(bag)
    closed = dataclasses.replace(signals, actuator_t_s=signals.t_s[:3], actuator_v=np.array([[0.0], [2.0], [1.0]]))
    opened = dataclasses.replace(signals, actuator_t_s=signals.t_s[:3], actuator_v=np.zeros((3, 1)))
    assert loop_state(closed) == "closed loop" and loop_state(opened) == "open loop"
    switched = dataclasses.replace(signals, diagnostics=[(0.0, "vscl_rig/controller", 0, "", {"enabled": False}),
                                                         (1.0, "vscl_rig/controller", 0, "", {"enabled": True})])
    assert loop_state(switched) == "open and closed loop"
    v = np.linspace(100.0, 300.0, 41)
    curves = {"mode1": {"V_m_s": v, "g": -0.1 - 0.001 * v, "frequency_hz": 26 + 0 * v},
              "mode2": {"V_m_s": v, "g": (v - 198.5) / 1000, "frequency_hz": 51 + 0 * v}}
    assert pk_flutter_mode(curves, 198.5) == "mode2"
    analysis = analyze_ramp(closed)
    analysis = dataclasses.replace(analysis, flutter_onset_m_s=None, critical_mode="mode1", pk_flutter_mode="mode2",
                                   loop="closed loop")
    note = analysis.critical_mode_note()
    assert "closed loop" in note and "mode1" in note and "mode2" in note
    assert dataclasses.replace(analysis, critical_mode="mode2").critical_mode_note() == ""


def test_vg_axis_keeps_the_crossing_readable():
    """A mode running to g = -20 gets the main axis limited around zero (a second panel has the full range)."""
    from types import SimpleNamespace
    from typing import cast

    from vscl_rig.model.aeroelastic.flutter import PkResult
    from vscl_rig.model.plots.flutter import readable_g_range

    def damping_only(g: np.ndarray) -> PkResult:  # a stand-in p-k result: readable_g_range reads only .g
        return cast(PkResult, SimpleNamespace(g=g))

    v = np.linspace(50.0, 300.0, 51)
    g = np.vstack([-0.05 + 0 * v, (v - 200.0) / 500.0, -0.03 + 0 * v])
    assert readable_g_range(damping_only(g)) is None  # every curve fits: the full range is used
    g[0] = np.where(v > 250.0, -20.0 * (v - 250.0) / 50.0, -0.05)
    limits = readable_g_range(damping_only(g))
    assert limits is not None, "a mode at g = -20 left the full range"
    lo, hi = limits
    assert -1.0 <= lo < -0.05 and hi >= g[1].max()  # the crossing mode's whole curve is inside


def test_truncated_bag_is_recovered_and_repaired(ramp, tmp_path):
    """A bag cut like a SIGKILLed recorder's (no footer, no metadata.yaml) still analyses."""
    _, bag = ramp
    cut = tmp_path / "cut"
    cut.mkdir()
    data = (bag / f"{bag.name}.mcap").read_bytes()
    (cut / "cut.mcap").write_bytes(data[: int(len(data) * 0.9)])
    result = run_cli("analyze", cut, "--json")
    assert result.returncode == 0, result.stderr
    assert "no MCAP footer" in result.stderr
    repaired = tmp_path / "repaired"
    result = run_cli("analyze", cut, "--repair", repaired, "--json", "--quiet")
    assert result.returncode == 0, result.stderr
    assert (repaired / "metadata.yaml").exists()


def _one_line_error(result, *words):
    assert result.returncode == 2, (result.stdout, result.stderr)
    assert "Traceback" not in result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("vscl-rig analyze: error:"), result.stderr
    for word in words:
        assert word in lines[0], lines[0]


def test_bad_bags_give_one_line_errors(ramp, tmp_path):
    _, bag = ramp
    _one_line_error(run_cli("analyze", tmp_path / "nope", "--quiet"), "does not exist")

    garbage = tmp_path / "garbage"
    garbage.mkdir()
    (garbage / "garbage.mcap").write_bytes(os.urandom(5000))
    _one_line_error(run_cli("analyze", garbage, "--quiet"), "garbage")

    tiny = tmp_path / "tiny"
    tiny.mkdir()
    (tiny / "tiny.mcap").write_bytes((bag / f"{bag.name}.mcap").read_bytes()[:30])
    _one_line_error(run_cli("analyze", tiny, "--quiet"), "tiny")

    corrupt = tmp_path / "corrupt"
    shutil.copytree(bag, corrupt)
    mcap = corrupt / f"{bag.name}.mcap"
    raw = bytearray(mcap.read_bytes())
    raw[40:4040] = os.urandom(4000)  # the first chunk's record header and its schemas/channels
    mcap.write_bytes(bytes(raw))
    _one_line_error(run_cli("analyze", corrupt, "--quiet"), "corrupt")

    bad_meta = tmp_path / "bad_meta"
    shutil.copytree(bag, bad_meta)
    (bad_meta / "metadata.yaml").write_text("rosbag2_bagfile_information: [unclosed\n")
    result = run_cli("analyze", bad_meta, "--quiet")  # the MCAP itself is intact: recovered or clear error
    assert result.returncode in (0, 2) and "Traceback" not in result.stderr

    no_topics = tmp_path / "no_topics"
    writer = IncrementalBagWriter(no_topics)
    writer.add_topic("/rig/config", "std_msgs/msg/String")
    store = typestore()
    msg = store.types["std_msgs/msg/String"](data="{}")
    writer.write("/rig/config", store.serialize_cdr(msg, "std_msgs/msg/String"), 1)
    writer.close()
    _one_line_error(run_cli("analyze", no_topics, "--quiet"), "/plant/tip_displacement", "/tunnel/airspeed")

    _one_line_error(run_cli("analyze", bag, "--model", tmp_path / "missing.npz", "--quiet"), "missing.npz")


def test_noise_only_record_gives_no_onset(tmp_path):
    """No flutter in the record: onset null, no crash."""
    t = np.arange(0, 12.0, 1e-3)
    from vscl_rig.analysis.synthetic import simulate_modes

    y = simulate_modes(t, [25.0, 50.0], [0.05, 0.02], np.array([[1e-3, 1e-3], [0.4, -0.8]]),
                       force_rms=[1.0, 1.0], seed=2, block=10**6)
    data = {"t_s": t, "tip_m": y[:, 0], "sensor_v": y[:, 1:], "airspeed_m_s": 150.0 + 2.0 * t,
            "trip_time_s": None}
    write_ramp_bag(tmp_path / "stable", data)
    analysis = analyze_ramp(extract_signals(tmp_path / "stable"))
    assert analysis.flutter_onset_m_s is None and analysis.trip_airspeed_m_s is None
    assert analysis.estimates
