"""Acceptance of the live flutter-test monitor on the real rig (real node processes, lockstep).

Runs (each shared by the tests that read it; the plant's default disturbance: a 1 mm flutter-mode
initial tip displacement and 1 N rms white tip-force noise; no added excitation except where said):

- bkwd1 open loop, ramp 150 -> 220 m/s at 2 m/s^2, monitor, recorded: the summary's predictions, and
  ``vscl-rig analyze --monitor`` on the bag gives the same estimates as the live monitor published;
- bkwd1 open loop with ``--envelope-protection``: holds, never trips, tip below 2 mm;
- bkwd1 closed loop with the monitor: the identified damping of the critical mode stays negative
  (within its spread) past 1.1 x the flutter speed;
- bkwd2 open loop with ``--envelope-protection`` (another plate) and AFC pulse excitation
  (``--excitation-pulses 1000``: 5 ms pulses of 1000 V, random sign, every 0.5 s on average): holds at
  0.90-1.00 x, never trips, tip below 2 mm, and the predictions up to the hold meet the accuracy targets;
- the AGARD 445.6 wing on the report's own FE modes (``vscl-rig build --modal-data``: no patches, so open
  loop, nothing to excite it with but the rig's tip exciter), ramp 140 -> 180 m/s at 1 m/s^2 with
  ``--envelope-protection`` and tip-force pulses (``--tip-excitation-pulses 30``: 5 ms pulses of 30 N,
  random sign, every 0.5 s on average): holds at 0.95-1.00 x, never trips;
- frwd1 open loop, ramp 60 -> 120 m/s (static divergence at 109.0 m/s p-k), monitor: a divergence is
  predicted before 0.8 x the divergence speed, no flutter is reported, and the p-k divergence speed is
  inside every interval.

The reference is the model file's p-k flutter (divergence) speed; the monitor never sees it. In these
lockstep runs the monitor is part of the lockstep (the tunnel waits for its updates), so the results do
not depend on the machine's load.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

# each test runs (or shares) one lockstep ramp of the real graph: about a minute on a quiet 2-core
# machine, many more when it is shared; the suite-wide 600 s limit would cut them
pytestmark = [pytest.mark.slow, pytest.mark.ros, pytest.mark.timeout(2400)]

ROOT = Path(__file__).resolve().parents[1]
VSCL_RIG = [sys.executable, "-m", "vscl_rig.cli"]
PROFILES = ROOT / "config" / "profiles"


def _run(cmd, env, timeout=1500):
    out = subprocess.run([str(c) for c in cmd], cwd=ROOT, env=env, capture_output=True, text=True, timeout=timeout)
    assert out.returncode == 0, out.stderr[-3000:]
    return out


@pytest.fixture(scope="module")
def models(ros_env, tmp_path_factory):
    base = tmp_path_factory.mktemp("models")
    out = {}
    for plate in ("bkwd1", "bkwd2", "frwd1"):
        out[plate] = base / f"{plate}.npz"
        _run([*VSCL_RIG, "build", plate, "-o", out[plate], "--json"], ros_env)
    return out


def _up(models, plate, env, tmp, *extra, profile="ramp_150_220.yaml"):
    res = _run([*VSCL_RIG, "up", "--model", models[plate], "--lockstep", "--json", "--quiet", "--timeout", "1200",
                "--profile", PROFILES / profile, "--log-dir", tmp / "logs", *extra], env)
    return json.loads(res.stdout)


@pytest.fixture(scope="module")
def open_loop(models, ros_env, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("open_loop")
    summary = _up(models, "bkwd1", ros_env, tmp, "--open-loop", "--allow-open-loop-above-flutter", "--monitor",
                  "--record", tmp / "bag")
    return summary, tmp / "bag"


def _rising_predictions(summary, kinds=("flutter",)):
    """Predictions made on the way up (before the trip or the airspeed maximum), of the given kinds."""
    rows, v_max = [], -math.inf
    for p in summary["predictions"]:
        if p["airspeed_m_s"] is None or p["airspeed_m_s"] < v_max - 0.5:
            break  # the ramp-down after a trip
        v_max = max(v_max, p["airspeed_m_s"])
        if p["kind"] in kinds and p["predicted_flutter_m_s"] is not None:
            rows.append(p)
    return rows


def _table(rows, v_ref):
    lines = ["| V [m/s] | V/V_pk | method | predicted | 95 % interval | error | p-k inside |",
             "|---|---|---|---|---|---|---|"]
    for p in rows:
        hi = "inf" if p["high_m_s"] is None else f"{p['high_m_s']:.1f}"
        inside = p["low_m_s"] <= v_ref <= (p["high_m_s"] or math.inf)
        lines.append(f"| {p['airspeed_m_s']:.1f} | {p['airspeed_m_s'] / v_ref:.3f} | {p['method']} | "
                     f"{p['predicted_flutter_m_s']:.1f} | {p['low_m_s']:.1f}-{hi} | "
                     f"{100 * (p['predicted_flutter_m_s'] / v_ref - 1):+.1f} % | {inside} |")
    print("\n" + "\n".join(lines))


def test_open_loop_monitor_predicts_and_analyze_reproduces_it(open_loop, ros_env):
    summary, bag = open_loop
    v_f = summary["flutter_speed_m_s"]
    rows = _rising_predictions(summary)
    _table(rows, v_f)
    assert summary["estimates_count"] > 100
    assert {p["method"] for p in summary["predictions"]} == {"damping_extrapolation", "flutter_margin",
                                                             "frequency_extrapolation"}
    early = [p for p in rows if p["airspeed_m_s"] <= 0.95 * v_f]
    assert "flutter_margin" in {p["method"] for p in early}, "the flutter margin predicts before 0.95 x"
    # the flutter mode's damping falls until about 0.93 x before it turns (a hard flutter): its damping
    # fit has no rising trend to extrapolate before then
    assert "damping_extrapolation" in {p["method"] for p in rows if p["airspeed_m_s"] <= 0.97 * v_f}
    assert all(p["low_m_s"] <= p["predicted_flutter_m_s"] <= (p["high_m_s"] or math.inf) for p in rows)
    # the same estimates from the bag (one code path: the node's FlutterMonitor replayed)
    res = _run([*VSCL_RIG, "analyze", bag, "--monitor", "--json", "--quiet"], ros_env)
    cmp = json.loads(res.stdout)["monitor"]["live_comparison"]
    print("live monitor vs analyze --monitor:", cmp)
    # every window the live monitor published is in the replay, row for row; the replay may have a few
    # more at the ends (the monitor joined a few steps late, or was stopped before its last update)
    assert cmp["live_rows"] >= 0.9 * summary["estimates_count"]
    assert cmp["windows_only_live"] == 0
    assert cmp["rows_compared"] == cmp["live_rows"]
    assert cmp["windows_only_replay"] <= 3
    assert cmp["max_abs_diff"]["frequency_hz"] < 1e-6
    assert cmp["max_abs_diff"]["damping_g"] < 1e-6
    assert cmp["max_abs_diff"]["airspeed_m_s"] < 1e-6


def test_open_loop_prediction_accuracy(open_loop):
    summary, _ = open_loop
    v_f = summary["flutter_speed_m_s"]
    rows = _rising_predictions(summary)
    # the targets are about predictions that are made: there must be some before 0.9 x and in 0.9-0.95 x
    assert any(p["airspeed_m_s"] <= 0.9 * v_f for p in rows)
    assert sum(0.9 * v_f < p["airspeed_m_s"] <= 0.95 * v_f for p in rows) >= 5
    for p in rows:
        v = p["airspeed_m_s"]
        if v <= 0.95 * v_f:
            assert p["predicted_flutter_m_s"] == pytest.approx(v_f, rel=0.05 if v <= 0.9 * v_f else 0.03)
            assert p["low_m_s"] <= v_f <= (p["high_m_s"] or math.inf)


@pytest.fixture(scope="module")
def protected(models, ros_env, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("protected")
    return _up(models, "bkwd1", ros_env, tmp, "--open-loop", "--allow-open-loop-above-flutter",
               "--envelope-protection")


def test_envelope_protection_holds_before_flutter_and_never_trips(protected):
    s = protected
    v_f = s["flutter_speed_m_s"]
    print(f"\nheld at {s['hold_airspeed_m_s']} m/s = {s['hold_airspeed_m_s'] / v_f:.3f} x p-k; reason: "
          f"{s['hold_reason']}; max tip {1e3 * s['max_tip_amplitude_m']:.3f} mm; end {s['end_reason']}")
    assert s["held"] is True and s["tripped"] is False
    assert s["hold_reason"].startswith("envelope protection: ")
    assert s["hold_airspeed_m_s"] < v_f
    assert s["max_tip_amplitude_m"] < 2e-3
    assert s["max_airspeed_m_s"] == pytest.approx(s["hold_airspeed_m_s"], abs=0.01)
    assert s["sim_time_s"] < 1.0 + 70.0 / 2.0 + 3.0  # the unlifted hold ended the run before the profile
    # the monitor was part of the lockstep throughout (the tunnel never went on without it)
    assert s["monitor"]["lockstep"] is True and s["monitor"]["lockstep_timeouts"] == 0


def test_envelope_protection_hold_window(protected):
    v_f = protected["flutter_speed_m_s"]
    assert 0.90 * v_f <= protected["hold_airspeed_m_s"] <= 1.00 * v_f


@pytest.fixture(scope="module")
def closed_loop(models, ros_env, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("closed_loop")
    s = _up(models, "bkwd1", ros_env, tmp, "--monitor")
    m = s["monitor"]
    print(f"\nclosed loop: critical-mode g max {m['critical_max_g']}, negative up to "
          f"{m['damping_negative_up_to_m_s']} m/s = {m['damping_negative_up_to_fraction']} x p-k; "
          f"tripped {s['tripped']}")
    return s


def test_closed_loop_summary_reports_the_identified_damping(closed_loop):
    m = closed_loop["monitor"]
    assert closed_loop["estimates_count"] > 50
    assert m["damping_negative_up_to_m_s"] is not None and m["damping_negative_up_to_fraction"] is not None
    assert m["critical_max_g"] is not None


def test_closed_loop_identified_damping_stays_negative_past_flutter(closed_loop):
    """Negative within its spread: two successive estimates with g - 2 g_std >= 0 end the range."""
    assert not closed_loop["tripped"]
    assert closed_loop["monitor"]["damping_negative_up_to_fraction"] >= 1.1


def test_closed_loop_critical_damping_nominally_negative(closed_loop):
    assert closed_loop["monitor"]["critical_max_g"] < 0


def _accuracy_targets(rows, v_ref, min_coverage=1.0):
    """The issue's accuracy targets: at or below 0.9 x within 5 %, at or below 0.95 x within 3 %, and
    the p-k value inside the intervals (at least ``min_coverage`` of them)."""
    early = [p for p in rows if p["airspeed_m_s"] <= 0.95 * v_ref]
    for p in early:
        v = p["airspeed_m_s"]
        assert p["predicted_flutter_m_s"] == pytest.approx(v_ref, rel=0.05 if v <= 0.9 * v_ref else 0.03), p
    inside = [p["low_m_s"] <= v_ref <= (p["high_m_s"] or math.inf) for p in early]
    assert early and sum(inside) >= min_coverage * len(inside), [p for p, ok in zip(early, inside) if not ok]


def test_bkwd2_envelope_protection(models, ros_env, tmp_path_factory):
    """With the rig's disturbance alone the first predictions (0.88-0.89 x) are 2-3.4 % low with lower
    bounds about 6.5 % below the p-k value, and the hold came at 0.894 x: the random response of 2 s
    windows gives the flutter mode's g to about +/-0.02. A flutter test excites the structure: AFC
    pulses followed by free decays give it to about +/-0.003 (offline, on the model's state matrix),
    and the test uses them."""
    tmp = tmp_path_factory.mktemp("bkwd2")
    s = _up(models, "bkwd2", ros_env, tmp, "--open-loop", "--allow-open-loop-above-flutter",
            "--envelope-protection", "--excitation-pulses", "1000")
    v_f = s["flutter_speed_m_s"]
    rows = _rising_predictions(s)
    _table(rows, v_f)
    print(f"bkwd2 held at {s['hold_airspeed_m_s']} m/s = {s['hold_airspeed_m_s'] / v_f:.3f} x p-k: {s['hold_reason']}; "
          f"max tip {1e3 * s['max_tip_amplitude_m']:.3f} mm; pulses {s['monitor']['excitation_pulse_v']} V")
    assert s["monitor"]["excitation_pulse_v"] == 1000.0
    assert s["held"] and not s["tripped"] and s["max_tip_amplitude_m"] < 2e-3
    assert s["hold_reason"].startswith("envelope protection: ")
    assert 0.90 * v_f <= s["hold_airspeed_m_s"] <= 1.00 * v_f
    assert s["monitor"]["lockstep"] is True and s["monitor"]["lockstep_timeouts"] == 0
    # the predictions that led to the hold (and those during it) meet the accuracy targets
    # 95 % intervals: 51 of 51 held the p-k value in the measured run (up to the end of the hold, most
    # of them at the hold airspeed, so strongly correlated); 90 % leaves room for the misses a 95 %
    # interval is allowed
    _accuracy_targets(rows, v_f, min_coverage=0.9)


def test_frwd1_divergence_is_recognised(models, ros_env, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("frwd1")
    # above the verified range (110 m/s) and the divergence speed open loop: both overrides
    s = _up(models, "frwd1", ros_env, tmp, "--open-loop", "--allow-open-loop-above-flutter", "--allow-beyond-verified",
            "--monitor", profile="ramp_60_120.yaml")
    v_d = s["divergence_speed_m_s"]
    assert s["flutter_speed_m_s"] is None and v_d is not None
    div = _rising_predictions(s, kinds=("divergence",))
    _table(div, v_d)
    flutter = [p for p in _rising_predictions(s) if p["airspeed_m_s"] <= 0.95 * v_d]
    print(f"frwd1: {len(div)} divergence predictions, {len(flutter)} flutter predictions below 0.95 x V_D")
    assert any(p["airspeed_m_s"] <= 0.8 * v_d for p in div), "a divergence is predicted well before it happens"
    assert not flutter, "a static divergence is not reported as a flutter"
    # calibrated intervals (the omega^2 line's model form included): the p-k divergence speed lies in
    # every interval on the way up (before: outside 14 of 34 at 0.70-0.85 x)
    outside = [p for p in div if not p["low_m_s"] <= v_d <= (p["high_m_s"] or math.inf)]
    assert not outside, outside


def test_tip_exciter_lets_the_monitor_protect_a_wing_on_given_modes(ros_env, tmp_path):
    """The AGARD 445.6 weakened wing flown on the report's FE modes (the config's flow: the report's first
    test point, Mach 0.499 at 0.42776 kg/m^3, measured flutter 172.46 m/s; p-k 173.2 m/s on the config's
    boxes), a model with no actuator: the rig's tip exciter (30 N pulses at the tip
    mid-point, free decays in between) is what the monitor identifies from. Measured: held at 171.6 m/s
    (0.991 x), max tip 5.1 mm (the pulses' own response), no trip. Without the exciter, the same ramp with
    the rig's disturbance alone (1 N rms white tip force) tripped at 175.3 m/s (1.012 x) with no hold; with
    10 N pulses it tripped at 173.6 m/s as the hold came (docs/analysis.md, "Tip exciter")."""
    model = tmp_path / "agard_yates.npz"
    _run([*VSCL_RIG, "build", "agard445_weakened", "--modal-data", ROOT / "test/data/agard445_6_yates_modes.json",
          "-o", model, "--json"], ros_env)
    profile = tmp_path / "ramp.yaml"
    profile.write_text("initial_airspeed_m_s: 140.0\nsegments:\n  - ramp: {to_m_s: 180.0, rate_m_s2: 1.0}\n")
    res = _run([*VSCL_RIG, "up", "--model", model, "--lockstep", "--json", "--quiet", "--timeout", "1200",
                "--profile", profile, "--log-dir", tmp_path / "logs", "--envelope-protection",
                "--allow-open-loop-above-flutter", "--tip-excitation-pulses", "30"], ros_env)
    s = json.loads(res.stdout)
    v_f = s["flutter_speed_m_s"]
    _table(_rising_predictions(s), v_f)
    print(f"AGARD 445.6 on the report's modes held at {s['hold_airspeed_m_s']} m/s = "
          f"{(s['hold_airspeed_m_s'] or math.nan) / v_f:.3f} x p-k {v_f:.2f} m/s: {s['hold_reason']}; "
          f"max tip {1e3 * s['max_tip_amplitude_m']:.3f} mm; tip pulses {s['monitor']['tip_excitation_pulse_n']} N")
    assert "given from outside" in s["open_loop_only"]
    assert s["monitor"]["tip_excitation_pulse_n"] == 30.0 and s["monitor"]["excitation_pulse_v"] == 0.0
    assert s["held"] and not s["tripped"] and s["hold_reason"].startswith("envelope protection: ")
    assert 0.95 * v_f <= s["hold_airspeed_m_s"] <= 1.00 * v_f
    assert s["monitor"]["lockstep"] is True and s["monitor"]["lockstep_timeouts"] == 0
