"""``vscl-rig transient PLATE``: the docs/spec.md §4 tip-load response, uncontrolled or controlled."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import cast

import numpy as np

from vscl_rig.cli.common import add_output_flags, add_plate_argument, plate_config, print_json, progress, step
from vscl_rig.errors import InputError
from vscl_rig.model.aeroelastic.modal import ModalModel
from vscl_rig.model.defaults import TRANSIENT_SIGMA_1_S


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("transient", help="tip-load transient response (Newmark and state space)",
                       description="Tip load of docs/spec.md §4: 100 sin(2 pi 50 t) N at the tip mid-point for "
                                   "0.1 s, 0.5 s simulated, the config's modes; Newmark and state space. "
                                   "--controlled adds the source paper's idealised modal-force pole placement.")
    add_plate_argument(p)
    p.add_argument("--controlled", action="store_true", help="also run with pole-placement control")
    p.add_argument("--sigma", type=float, default=TRANSIENT_SIGMA_1_S,
                   help=f"pole shift for control [1/s] (default {TRANSIENT_SIGMA_1_S:g}, larger than the rig's "
                        "controller so that the 0.5 s record shows the shorter decay)")
    p.add_argument("--rule", choices=["paper", "reflect"], default="paper", help="pole target rule (default paper)")
    add_output_flags(p, "the peaks, amplitudes and poles", "transient.png")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    # here, not at the top: the physics (scipy, panelaero, python-control) would add 1-4 s to `vscl-rig --help`
    from vscl_rig.model.structure.assembly import build_structural_model
    from vscl_rig.model.studies.scenarios import transient_scenario

    if args.sigma < 0:
        raise InputError(f"--sigma must be >= 0, got {args.sigma}")
    config = plate_config(args)
    with step(f"structural model of {config.name}", quiet=args.quiet):
        model = ModalModel.from_structural(build_structural_model(config))
    with step("transient response", quiet=args.quiet):
        free = transient_scenario(model)
        ctrl = transient_scenario(model, True, args.sigma, args.rule) if args.controlled else None
    main = ctrl or free
    if args.plot:
        import matplotlib  # only with --plot: matplotlib (+0.6 s)

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        out = Path(args.plot)
        out.mkdir(parents=True, exist_ok=True)
        fig, ax = plt.subplots(figsize=(7, 3.5))
        ax.plot(free.t_s, 1e3 * free.tip_newmark_m, label="uncontrolled")
        if ctrl:
            ax.plot(ctrl.t_s, 1e3 * ctrl.tip_newmark_m, label=f"controlled (sigma = {args.sigma:g} 1/s)")
        ax.set_xlabel("time [s]")
        ax.set_ylabel("tip mid-point displacement [mm]")
        ax.set_title(f"{config.name}: tip load 100 sin(2 pi 50 t) N, 0.1 s")
        ax.grid(alpha=0.3)
        ax.legend()
        fig.savefig(out / "transient.png", dpi=110, bbox_inches="tight")
        plt.close(fig)
        progress(f"plot written to {out / 'transient.png'}", args.quiet)
    result = {
        "plate": config.name,
        "controlled": bool(ctrl),
        "tip_peak_m": main.tip_peak_m,
        "tip_amplitude_last_0p1s_m": main.tip_amplitude_last_0p1s_m,
        "uncontrolled_tip_amplitude_last_0p1s_m": free.tip_amplitude_last_0p1s_m,
        "newmark_vs_statespace_rel": main.newmark_vs_statespace,
        "open_loop_poles": [[p.real, p.imag] for p in main.open_loop_poles],
    }
    closed_loop_poles = np.zeros(0, complex)
    if ctrl:
        # a controlled transient has its closed-loop poles
        closed_loop_poles = np.sort_complex(cast(np.ndarray, ctrl.closed_loop_poles))
        result["closed_loop_poles"] = [[p.real, p.imag] for p in closed_loop_poles]
        result["sigma"] = args.sigma
    if args.json:
        print_json(result)
        return 0
    print(f"{config.name}: tip peak {1e3 * main.tip_peak_m:.3f} mm, amplitude over the last 0.1 s "
          f"{1e3 * main.tip_amplitude_last_0p1s_m:.4f} mm ({'controlled' if ctrl else 'uncontrolled'})")
    if ctrl:
        print(f"uncontrolled amplitude over the last 0.1 s: {1e3 * free.tip_amplitude_last_0p1s_m:.4f} mm "
              f"(ratio {free.tip_amplitude_last_0p1s_m / ctrl.tip_amplitude_last_0p1s_m:.1f})")
        print("closed-loop poles: " + ", ".join(f"{p:.2f}" for p in closed_loop_poles))
    print(f"Newmark vs state space: max difference {100 * main.newmark_vs_statespace:.4f} % of peak")
    return 0
