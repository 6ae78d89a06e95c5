"""Acceptance: a bag recorded from the lockstep open-loop ramp of the real rig (bkwd1, 150 -> 240 m/s at
2 m/s^2, the plant's default disturbance: 1 mm flutter-mode initial displacement + 1 N rms tip-force
noise). The identified damping of the critical mode crosses zero within 5 % of the model's p-k flutter
speed, and the identified frequency at 0.9 x that speed is within 3 % of the p-k frequency.

Needs `vscl-rig build` and `vscl-rig up` (other issues); skipped with the reason if either is missing.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytestmark = [pytest.mark.slow, pytest.mark.ros]

ROOT = Path(__file__).resolve().parents[1]
VSCL_RIG = [sys.executable, "-m", "vscl_rig.cli"]


def test_rig_open_loop_ramp_flutter_onset(ros_env, tmp_path):
    model_file = tmp_path / "bkwd1.npz"
    build = subprocess.run([*VSCL_RIG, "build", "bkwd1", "-o", model_file, "--json"], cwd=ROOT, env=ros_env,
                           capture_output=True, text=True, timeout=1800)
    assert build.returncode == 0, build.stderr[-3000:]
    bag = tmp_path / "ramp_bag"
    up = subprocess.run([*VSCL_RIG, "up", "--model", model_file, "--lockstep", "--open-loop", "--record", bag,
                         "--allow-open-loop-above-flutter",
                         "--profile", ROOT / "config" / "profiles" / "ramp_150_240.yaml", "--json", "--quiet",
                         "--timeout", "1200", "--log-dir", tmp_path / "logs"],
                        cwd=ROOT, env=ros_env, capture_output=True, text=True, timeout=1500)
    assert up.returncode == 0, up.stderr[-3000:]
    print("vscl-rig up:", up.stdout.strip()[-600:])
    result = subprocess.run([*VSCL_RIG, "analyze", bag, "--model", model_file, "--json", "--quiet",
                             "--report", tmp_path / "report"],
                            cwd=ROOT, env=ros_env, capture_output=True, text=True, timeout=900)
    assert result.returncode == 0, result.stderr[-3000:]
    out = json.loads(result.stdout)

    from vscl_rig.model.modelfile import load_plant_model

    model = load_plant_model(model_file)
    v_f = model.flutter_speed_m_s
    assert v_f is not None and model.pk_table is not None, "the model file has no p-k flutter speed or table"
    crit = out["critical_mode"]
    rows = [e for e in out["estimates"] if e["mode"] == crit]
    at = min(rows, key=lambda e: abs(e["V_m_s"] - 0.9 * v_f))
    i_mode = int(crit.removeprefix("mode")) - 1
    f_pk = float(np.interp(at["V_m_s"], model.pk_table[i_mode, :, 0], model.pk_table[i_mode, :, 3]))
    print(f"| quantity | rig data | p-k |\n|---|---|---|\n"
          f"| flutter onset [m/s] | {out['flutter_onset_m_s']} | {v_f:.2f} |\n"
          f"| frequency at {at['V_m_s']:.1f} m/s [Hz] | {at['frequency_hz']:.3f} | {f_pk:.3f} |\n"
          f"| trip airspeed [m/s] | {out['trip_airspeed_m_s']} ({out['trip_source']}) | - |")
    assert out["flutter_onset_m_s"] == pytest.approx(v_f, rel=0.05)
    assert at["frequency_hz"] == pytest.approx(f_pk, rel=0.03)
    assert out["topics"]["/plant/tip_displacement"] > 1000
