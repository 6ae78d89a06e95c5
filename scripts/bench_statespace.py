#!/usr/bin/env python3
"""Benchmark of the model-file build (cold and warm AIC cache) and of one plant step.

Target: one discrete plant step (4 modes + lag states, plain numpy) below 20 us.
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--plate", default=str(REPO / "config/plates/bkwd1.yaml"))
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as cache:
        os.environ["VSCL_RIG_CACHE"] = cache  # a cold cache: nothing computed before
        from vscl_rig.model.build import build_with_report
        from vscl_rig.model.modelfile import save_plant_model

        out = Path(cache) / "plant.npz"
        t0 = time.perf_counter()
        plant, report = build_with_report(args.plate)
        save_plant_model(plant, out)
        cold = time.perf_counter() - t0
        t0 = time.perf_counter()
        plant, report = build_with_report(args.plate)
        save_plant_model(plant, out)
        warm = time.perf_counter() - t0
    print(f"model file build: cold cache {cold:.2f} s, warm cache {warm:.2f} s "
          f"(qhh {report.timings_s.get('qhh_s', float('nan')):.2f} s warm)")
    flutter_m_s = plant.flutter_speed_m_s
    if flutter_m_s is None:
        raise SystemExit(f"{args.plate}: no flutter speed in the model's airspeed range (the step is timed at "
                         "1.1 x the flutter speed)")
    Ad, Bd = plant.discrete(1.1 * flutter_m_s, 1e-3)
    x = np.zeros(plant.n_states)
    u = np.zeros(Bd.shape[1])
    reps = 20000
    samples = []
    for _ in range(5):
        t0 = time.perf_counter_ns()
        for _ in range(reps):
            x = Ad @ x + Bd @ u
        samples.append((time.perf_counter_ns() - t0) / reps / 1e3)
    step_us = statistics.median(samples)
    print(f"plant step ({plant.n_states} states = {plant.n_modes} modes x (2 + {plant.n_lags} lags)): "
          f"{step_us:.2f} us median (target < 20 us: {'met' if step_us < 20 else 'NOT met'}, "
          f"ratio {step_us / 20:.2f})")


if __name__ == "__main__":
    main()
