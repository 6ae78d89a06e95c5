"""``vscl-rig flutter PLATE``: doublet-lattice aerodynamics and p-k flutter/divergence analysis (docs/spec.md §5)."""

from __future__ import annotations

import argparse
import csv
import json
import warnings
from pathlib import Path

import numpy as np

from vscl_rig.cli.common import (
    _to_jsonable,
    add_output_flags,
    add_plate_argument,
    parse_boxes,
    parse_range,
    plate_config,
    print_json,
    progress,
    step,
)
from vscl_rig.errors import InputError


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("flutter", help="p-k flutter and divergence analysis of a plate",
                       description="Modes -> doublet-lattice Qhh(k) (panelaero) -> p-k sweep over airspeeds; "
                                   "prints the V-g-f table per mode and the flutter/divergence summary.")
    add_plate_argument(p)
    p.add_argument("--speeds", default="50:300:5", metavar="START:STOP:STEP",
                   help="airspeeds [m/s], inclusive range or comma list (default 50:300:5, around the shipped "
                        "plates' flutter speeds; `build` uses 30:320:5, the range the rig may run in)")
    p.add_argument("--modes", type=int, default=None, help="structural modes (default: the config's)")
    p.add_argument("--mach", type=float, default=None, help="Mach number (default: config aero.mach)")
    p.add_argument("--density", type=float, default=None,
                   help="air density [kg/m^3] (default: config aero.air_density_kg_m3)")
    p.add_argument("--damping", default=None, metavar="G",
                   help="structural damping g, one value or a comma list per mode (default: the config's "
                        "structural_damping_g, 0 when it has none)")
    p.add_argument("--boxes", default=None, metavar="NCxNS|auto",
                   help="DLM boxes chordwise x spanwise (the config's unless given); 'auto': refine from the "
                        "config's boxes until the flutter/divergence speed changes by less than the tolerance")
    p.add_argument("--tolerance", type=float, default=None, metavar="FRACTION",
                   help="relative change that ends --boxes auto (default: aero.boxes_auto_tolerance, 0.005)")
    p.add_argument("--kernel", choices=["fast", "panelaero"], default=None,
                   help="evaluator of the influence matrices: compiled (fast) or panelaero itself; same "
                        "matrices to round-off (default: the config's aero.kernel, fast)")
    p.add_argument("--dlm-method", choices=["parabolic", "quartic"], default="parabolic",
                   help="DLM kernel approximation across the doublet line: Rodden 1971 parabolic (default) "
                        "or Rodden 1998 quartic")
    p.add_argument("--spline", choices=["fe", "ips"], default=None,
                   help="mode-shape interpolation to the boxes: exact FE (default) or infinite-plate spline")
    p.add_argument("--modal-data", default=None, metavar="FILE.json",
                   help="fly these modes (another code's FE modes or a vibration test: frequencies, shapes, "
                        "generalised masses; format in docs/spec.md section 3) instead of the plate's own; the "
                        "config still gives the planform, the aerodynamics and the reference chord")
    p.add_argument("--no-cache", action="store_true", help="do not read or write the Qhh cache")
    p.add_argument("--out", default=None, metavar="DIR",
                   help="save the V-g-f tables (vgf_mode<i>.csv) and flutter.json to DIR")
    add_output_flags(p, "the crossings and the V-g-f table of every mode",
                     "vg.png, vf.png and the flutter mode shape(s)")
    p.set_defaults(func=run)


def _parse_damping(text: str | None):
    if text is None:
        return None
    try:
        values = [float(x) for x in text.split(",") if x.strip()]
    except ValueError as exc:
        raise InputError(f"--damping: expected a number or a comma list, got {text!r}") from exc
    if not values:
        raise InputError(f"--damping: empty value {text!r}")
    return values[0] if len(values) == 1 else np.array(values)


def summary(analysis, config) -> dict:
    """The JSON object of ``--json`` (crossings, table per mode, and context)."""
    sm, gaf, result = analysis.structural_model, analysis.gaf, analysis.result
    out = result.as_dict()
    out.update({
        "plate": config.name,
        "frequencies_hz": sm.frequencies_hz,
        "boxes": list(gaf.boxes),
        "wall_image": gaf.wall_image,
        "kernel": gaf.kernel,
        "dlm_method": gaf.method,
        "spline": gaf.spline_method,
        "k_range": [gaf.k_min, gaf.k_max],
        "n_k": int(gaf.k.size),
        "qhh_from_cache": gaf.from_cache,
        "timings_s": analysis.timings_s,
    })
    flutter, divergence = result.first("flutter"), result.first("divergence")
    out["flutter_speed_m_s"] = flutter.speed_m_s if flutter else None
    out["flutter_frequency_hz"] = flutter.frequency_hz if flutter else None
    out["divergence_speed_m_s"] = divergence.speed_m_s if divergence else None
    return out


def _print_tables(analysis, config) -> None:
    result, gaf = analysis.result, analysis.gaf
    print(f"{config.name}: p-k, {result.n_modes} modes, Mach {gaf.mach:g}, rho {result.air_density_kg_m3:g} "
          f"kg/m^3, c_ref {result.reference_chord_m:g} m, DLM {gaf.boxes[0]}x{gaf.boxes[1]} boxes"
          f"{' + wall image' if gaf.wall_image else ''}, {gaf.k.size} k in [{gaf.k_min:g}, {gaf.k_max:.3g}]")
    for m in range(result.n_modes):
        print(f"\nmode {m + 1}")
        print(f"{'V [m/s]':>9} {'k':>8} {'g':>9} {'f [Hz]':>9} {'Re(p)':>10} {'Im(p)':>10}")
        for row in result.table(m + 1):
            print(f"{row[0]:9.2f} {row[1]:8.4f} {row[2]:9.4f} {row[3]:9.3f} {row[4]:10.4f} {row[5]:10.4f}")
    print()
    if not result.crossings:
        v = result.speeds_m_s
        print(f"no flutter or divergence between {v[0]:g} and {v[-1]:g} m/s")
    for c in result.crossings:
        freq = f", {c.frequency_hz:.2f} Hz, k = {c.k:.4f}" if c.type == "flutter" else " (real root)"
        print(f"{c.type.upper()} in mode {c.mode} at {c.speed_m_s:.2f} m/s{freq}; between "
              f"{c.bracket_m_s[0]:g} and {c.bracket_m_s[1]:g} m/s of the sweep "
              f"(grid interpolation {c.speed_interpolated_m_s:.2f} m/s)")
    if not result.converged.all():
        bad = np.argwhere(~result.converged)
        print(f"warning: k iteration not converged at {len(bad)} (mode, speed) points, e.g. mode "
              f"{bad[0][0] + 1} at {result.speeds_m_s[bad[0][1]]:g} m/s")


def save_tables(analysis, config, out_dir: Path) -> list[Path]:
    """vgf_mode<i>.csv (paper's columns) and flutter.json in ``out_dir``."""
    out_dir.mkdir(parents=True, exist_ok=True)
    result = analysis.result
    paths = []
    for m in range(result.n_modes):
        path = out_dir / f"vgf_mode{m + 1}.csv"
        with path.open("w", newline="") as fh:
            writer = csv.writer(fh)
            writer.writerow(["V_m_s", "k", "g", "f_hz", "re_p", "im_p"])
            writer.writerows(result.table(m + 1).tolist())
        paths.append(path)
    path = out_dir / "flutter.json"
    path.write_text(json.dumps(_to_jsonable(summary(analysis, config)), indent=1))
    paths.append(path)
    return paths


def run(args: argparse.Namespace) -> int:
    # here, not at the top: the physics (scipy, panelaero, python-control) would add 1-4 s to `vscl-rig --help`
    from vscl_rig.model.aero.gaf import ExtrapolationWarning
    from vscl_rig.model.aeroelastic.convergence import mesh_convergence
    from vscl_rig.model.aeroelastic.flutter import flutter_analysis

    config = plate_config(args)
    speeds, auto, boxes = _checked_arguments(args, config)
    quiet = args.quiet
    given = _given_modes(args, config)
    common = dict(n_modes=args.modes, mach=args.mach, rho=args.density, damping_g=_parse_damping(args.damping),
                  method=args.dlm_method, spline=args.spline, use_cache=not args.no_cache, kernel=args.kernel)
    if given is not None:
        common["structural_model"] = given
        progress(f"modes from {args.modal_data}: {given.n_modes} modes at {given.nodes_xy.shape[0]} points "
                 f"({given.source})", quiet)
    convergence = None
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", ExtrapolationWarning)
        if auto:
            with step(f"flutter analysis of {config.name}, box mesh refined until converged", quiet=quiet):
                convergence = mesh_convergence(config, speeds, tolerance=args.tolerance,
                                               progress=lambda m: progress(m, quiet), **common)
            analysis = convergence.analysis
        else:
            with step(f"flutter analysis of {config.name}", quiet=quiet):
                analysis = flutter_analysis(config, speeds, boxes=boxes, **common)
    for w in caught:  # stderr, one line each (also with --json: the warning is the user's to see)
        progress(f"warning: {w.message}")
    t = analysis.timings_s
    progress(f"structure {t['structure_s']:.2f} s, Qhh {t['qhh_s']:.2f} s"
             f"{' (cache)' if analysis.gaf.from_cache else ''}, p-k {t['pk_s']:.2f} s", quiet)
    extra: dict[str, object] = {}
    if given is not None:
        extra["modal_data"] = {"file": str(args.modal_data), **given.provenance(), "spline": "ips"}
    if convergence is not None:
        extra["mesh_convergence"] = convergence.as_dict()
    if args.plot:
        extra["plots"] = _write_plots(analysis, config.name, Path(args.plot))
        progress(f"plots written to {Path(args.plot)}", quiet)
    if args.out:
        extra["tables"] = [str(p) for p in save_tables(analysis, config, Path(args.out))]
        progress(f"tables written to {args.out}", quiet)
    if args.json:
        print_json({**summary(analysis, config), **extra})
        return 0
    _print_tables(analysis, config)
    if convergence is not None:
        _print_convergence(convergence)
    return 0


def _given_modes(args: argparse.Namespace, config):
    """The modes of ``--modal-data`` (truncated to ``--modes``), None without it; checked before any work."""
    if args.modal_data is None:
        return None
    from vscl_rig.model.structure.modal_data import load_modal_data

    if args.spline == "fe":
        raise InputError("--spline fe: given modes have no element shape functions; they are splined with 'ips'")
    given = load_modal_data(args.modal_data, config)
    return given if args.modes is None else given.truncated(args.modes)


def _checked_arguments(args: argparse.Namespace, config) -> tuple[np.ndarray, bool, tuple[int, int] | None]:
    """(airspeeds, refine the boxes until converged, boxes override) from the arguments, checked before any
    work starts."""
    from vscl_rig.model.aeroelastic.flutter import check_speeds

    speeds = parse_range(args.speeds, "--speeds")
    try:
        check_speeds(speeds)
    except InputError as exc:
        raise InputError(f"--speeds {args.speeds!r}: {exc}") from exc
    if args.modes is not None and args.modes < 1:
        raise InputError(f"--modes must be >= 1, got {args.modes}")
    auto, boxes = parse_boxes(args.boxes)
    if auto is None:
        auto = config.aero.boxes_auto
    if args.tolerance is not None and not 0.0 < args.tolerance < 0.5:
        raise InputError(f"--tolerance must be in (0, 0.5), got {args.tolerance!r}")
    return speeds, bool(auto), boxes


def _write_plots(analysis, name: str, out: Path) -> dict[str, str]:
    """V-g, V-f and every crossing's mode shape as PNG files in ``out``: {plot: path}."""
    from vscl_rig.model.plots.flutter import (  # only with --plot: matplotlib (+0.6 s)
        plot_flutter_mode,
        plot_vf,
        plot_vg,
    )

    out.mkdir(parents=True, exist_ok=True)
    plots = {"vg": str(plot_vg(analysis.result, out / "vg.png", f"{name}: V-g")),
             "vf": str(plot_vf(analysis.result, out / "vf.png", f"{name}: V-f"))}
    if not hasattr(analysis.structural_model, "mesh"):  # --modal-data: no plate mesh to draw a shape on
        return plots
    for i, c in enumerate(analysis.result.crossings):
        plot_name = f"{c.type}_mode{c.mode}_{i + 1}"
        plots[plot_name] = str(plot_flutter_mode(analysis.structural_model, c, out / f"{plot_name}.png"))
    return plots


def _print_convergence(convergence) -> None:
    ratio = convergence.as_dict()["refinement_ratio"]
    steps = (f"meshes on the lattice of x{ratio:.3g} refinements, the result refining its parent in both directions"
             if convergence.strategy == "predictive" else f"each step x{ratio:.3g} boxes per refined direction")
    print(f"\nmesh convergence (--boxes auto, {convergence.strategy}, tolerance {100 * convergence.tolerance:g} %, "
          f"{steps}):")
    print(f"{'boxes':>9} {'n':>6} {'crossing':>11} {'V [m/s]':>9} {'f [Hz]':>8} {'change':>8} {'refines':>19} "
          f"{'Qhh [s]':>8}")
    for lv in convergence.levels:
        speed = f"{lv.speed_m_s:9.2f}" if lv.speed_m_s is not None else f"{'-':>9}"
        freq = f"{lv.frequency_hz:8.2f}" if lv.frequency_hz is not None else f"{'-':>8}"
        change = f"{100 * lv.relative_change:7.2f}%" if lv.relative_change is not None else f"{'':>8}"
        kind = f"{lv.kind} m{lv.mode}" if lv.kind else "none"
        refines = "" if lv.parent is None else f"{lv.parent[0]}x{lv.parent[1]} {lv.refined}"
        mark = "  <- result" if lv is convergence.final else ""
        print(f"{lv.boxes[0]:>4}x{lv.boxes[1]:<4} {lv.n_boxes:6d} {kind:>11} {speed} {freq} {change} {refines:>19} "
              f"{lv.qhh_s:8.2f}{' (cache)' if lv.qhh_from_cache else ''}{mark}")
    state = "converged" if convergence.converged else "NOT converged"
    print(f"{state}: {convergence.reason}")
    if convergence.extrapolated_m_s is not None:
        print(f"Richardson estimate (first order, from the result and the mesh it refines): "
              f"{convergence.extrapolated_m_s:.2f} m/s")
