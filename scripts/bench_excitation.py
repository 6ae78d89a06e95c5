#!/usr/bin/env python3
"""Per-sample cost of the controller's open-loop excitation (vscl_rig/rig/core/excitation.py), beside the
closed-loop control law's, in one process, interleaved.

The controller node calls ``Excitation.command`` once per sensor sample when it excites the plate in open
loop (``vscl-rig up --open-loop --excitation V`` or ``--excitation-pulses V``), where it would otherwise run
``ObserverController.command_after`` (closed loop). Both are timed over ``--samples`` consecutive 1 kHz samples
of bkwd1's model (built into a temporary file unless ``--model`` is given), ``--rounds`` times, alternating,
and reported as microseconds per sample, as a fraction of the 1 ms sample period and as a ratio to the law.
Nothing is asserted (the machine is shared); example::

    .venv/bin/python scripts/bench_excitation.py --samples 20000 --rounds 5 [--json]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from vscl_rig.rig.core.excitation import Excitation  # noqa: E402

PERIOD_NS = 1_000_000  # 1 kHz, the rig's sample rate


def _per_sample_us(step, samples: int) -> float:
    t0 = time.perf_counter()
    for k in range(samples):
        step(k * PERIOD_NS)
    return (time.perf_counter() - t0) / samples * 1e6


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--model", default=None, help="plant model file (default: bkwd1, built now)")
    parser.add_argument("--samples", type=int, default=20000, help="samples per timing (default 20000 = 20 s)")
    parser.add_argument("--rounds", type=int, default=5, help="alternating rounds (default 5)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args()
    if args.samples < 100 or args.rounds < 1:
        parser.error("--samples must be >= 100 and --rounds >= 1")

    from vscl_rig.model.control.observer import ObserverController
    from vscl_rig.model.modelfile import load_plant_model, save_plant_model

    model_file = args.model
    if model_file is None:
        from vscl_rig.model.build import build_plant_model

        model_file = str(Path(tempfile.mkdtemp(prefix="bench_excitation_")) / "bkwd1.npz")
        save_plant_model(build_plant_model(REPO / "config" / "plates" / "bkwd1.yaml"), model_file)
    model = load_plant_model(model_file)
    schedule = model.schedule
    if schedule is None:
        raise SystemExit(f"{model_file}: open loop only ({model.open_loop_only}): the benchmark times the control "
                         "law beside the excitation")
    airspeed = 0.9 * (model.flutter_speed_m_s or model.airspeed_range_m_s[1])
    rng = np.random.default_rng(0)
    y = 0.1 * rng.standard_normal((args.samples, model.n_sensors))
    cases = {
        "pulses (--excitation-pulses 1000)": lambda: Excitation(model.n_actuators, PERIOD_NS, pulse_v=1000.0),
        "white (--excitation 300)": lambda: Excitation(model.n_actuators, PERIOD_NS, white_rms_v=300.0),
        "white + pulses": lambda: Excitation(model.n_actuators, PERIOD_NS, white_rms_v=300.0, pulse_v=1000.0),
    }
    times: dict[str, list[float]] = {name: [] for name in (*cases, "control law (closed loop)")}
    for _ in range(args.rounds):
        for name, make in cases.items():
            excitation = make()
            times[name].append(_per_sample_us(lambda t, e=excitation: e.command(t, 1000.0), args.samples))
        law = ObserverController(schedule, 1000.0)
        times["control law (closed loop)"].append(_per_sample_us(
            lambda t, law=law: law.command_after(t, y[t // PERIOD_NS], airspeed, PERIOD_NS), args.samples))
    law_us = float(np.median(times["control law (closed loop)"]))
    rows = {name: {"median_us": float(np.median(v)), "min_us": float(np.min(v)), "max_us": float(np.max(v)),
                   "fraction_of_sample_period": float(np.median(v)) / (PERIOD_NS * 1e-3),
                   "ratio_to_control_law": float(np.median(v)) / law_us} for name, v in times.items()}
    report = {"plate": model.plate_name, "n_actuators": model.n_actuators, "samples": args.samples,
              "rounds": args.rounds, "per_sample": rows}
    if args.json:
        print(json.dumps(report, indent=1))
        return 0
    print(f"{model.plate_name}: {model.n_actuators} actuators, {args.samples} samples x {args.rounds} rounds, "
          "interleaved")
    print(f"{'':36} {'median us':>10} {'min':>8} {'max':>8} {'of 1 ms':>8} {'x law':>7}")
    for name, r in rows.items():
        print(f"{name:36} {r['median_us']:10.2f} {r['min_us']:8.2f} {r['max_us']:8.2f} "
              f"{100 * r['fraction_of_sample_period']:7.2f}% {r['ratio_to_control_law']:7.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
