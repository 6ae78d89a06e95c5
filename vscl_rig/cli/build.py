"""``vscl-rig build PLATE -o FILE``: write the plant model file the rig runs on."""

from __future__ import annotations

import argparse
from pathlib import Path

from vscl_rig.cli.common import (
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
from vscl_rig.model.defaults import MODEL_SPEEDS, RFA_LAGS, RIG_SIGMA_1_S, VOLTAGE_LIMIT_V


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("build", help="build the plant model file (modes, Qhh, p-k, RFA, gain schedule)",
                       description="Build everything the rig needs into one versioned NPZ file.")
    add_plate_argument(p)
    p.add_argument("-o", "--output", required=True, help="model file to write (.npz)")
    p.add_argument("--speeds", default=DEFAULT_SPEEDS, metavar="START:STOP:STEP",
                   help=f"p-k airspeeds [m/s] = the model's range (default {DEFAULT_SPEEDS})")
    p.add_argument("--sigma", type=float, default=RIG_SIGMA_1_S,
                   help="pole shift of the controller [1/s]: every closed-loop pole at Re <= -sigma "
                        f"(default {RIG_SIGMA_1_S:g})")
    p.add_argument("--lags", type=int, default=RFA_LAGS, help=f"RFA lag roots (default {RFA_LAGS})")
    p.add_argument("--boxes", default=None, metavar="NCxNS|auto",
                   help="DLM boxes override; 'auto': refine until the flutter/divergence speed changes by "
                        "< aero.boxes_auto_tolerance (0.5 %% unless the config says)")
    p.add_argument("--kernel", choices=["fast", "panelaero"], default=None,
                   help="evaluator of the DLM influence matrices (default: the config's aero.kernel, fast)")
    p.add_argument("--voltage-limit", type=float, default=VOLTAGE_LIMIT_V,
                   help=f"actuator saturation [V] (default {VOLTAGE_LIMIT_V:g})")
    p.add_argument("--no-cache", action="store_true", help="recompute the AICs even if cached")
    p.add_argument("--mach", type=float, default=None,
                   help="Mach number of the model's flow (default: the config's aero.mach)")
    p.add_argument("--density", type=float, default=None, metavar="KG_M3",
                   help="air density of the model's flow [kg/m^3] (default: the config's aero.air_density_kg_m3; "
                        "e.g. a test point of a tunnel with another medium)")
    p.add_argument("--modal-data", default=None, metavar="FILE.json",
                   help="modes given from outside (another code's FE modes, a vibration test; format in docs/spec.md "
                        "section 3) in place of the plate's, on its planform: an open-loop model (the modes carry "
                        "no actuator or sensor coupling)")
    add_output_flags(p, "the model file's path, hash and flutter summary")
    p.set_defaults(func=run)


DEFAULT_SPEEDS = ":".join(f"{v:g}" for v in MODEL_SPEEDS)


def run(args: argparse.Namespace) -> int:
    # here, not at the top: the physics (scipy, panelaero, python-control) would add 1-4 s to `vscl-rig --help`
    from vscl_rig.model.build import build_with_report
    from vscl_rig.model.modelfile import save_plant_model

    config = plate_config(args)
    options = _build_options(args)
    out = Path(args.output)
    if out.suffix != ".npz":
        raise InputError(f"-o/--output: the model file must end in .npz, got {str(out)!r}")
    given = None
    if args.modal_data is not None:
        from vscl_rig.model.structure.modal_data import load_modal_data

        given = load_modal_data(args.modal_data, config)
    with step(f"building the plant model of {config.name}", quiet=args.quiet):
        plant, report = build_with_report(config, options, progress=lambda m: progress(m, args.quiet),
                                          modal_data=given)
    sha = save_plant_model(plant, out)
    result = {
        "path": str(out),
        "sha256": sha,
        "plate": config.name,
        "flutter_speed_m_s": plant.flutter_speed_m_s,
        "flutter_frequency_hz": plant.flutter_frequency_hz,
        "divergence_speed_m_s": plant.divergence_speed_m_s,
        "rfa_flutter_speed_m_s": report.rfa_flutter_speed_m_s,
        "rfa_max_error": report.rfa_max_error,
        "airspeed_range_m_s": list(plant.airspeed_range_m_s),
        "n_states": plant.n_states,
        "closed_loop_verified_max_m_s": report.closed_loop_verified_max_m_s,
        "schedule_airspeeds_m_s": None if plant.schedule is None else plant.schedule.airspeeds_m_s,
        "open_loop_only": plant.open_loop_only,
        "timings_s": report.timings_s,
        "boxes": list(report.flutter.gaf.boxes),
        "kernel": report.flutter.gaf.kernel,
        "mesh_convergence": report.mesh_convergence,
        "mach": plant.mach, "air_density_kg_m3": plant.air_density_kg_m3,
        "modal_data": None if given is None else {"file": str(args.modal_data), **given.provenance()},
    }
    if args.json:
        print_json(result)
        return 0
    _print_summary(out, sha, plant, report, options.control_rate_hz)
    return 0


def _build_options(args: argparse.Namespace):
    """The :class:`~vscl_rig.model.build.BuildOptions` of the command line."""
    from vscl_rig.model.build import BuildOptions, check_flow

    options = BuildOptions(speeds_m_s=parse_range(args.speeds, "--speeds"), use_cache=not args.no_cache,
                           sigma=args.sigma, n_lags=args.lags, voltage_limit_v=args.voltage_limit)
    auto, boxes = parse_boxes(args.boxes)
    if auto is not None:
        options.boxes_auto = auto
    if boxes is not None:
        options.boxes = boxes
    options.kernel = args.kernel
    check_flow(args.mach, args.density, ("--mach", "--density"))
    options.mach, options.air_density_kg_m3 = args.mach, args.density
    return options


def _print_summary(out: Path, sha: str, plant, report, control_rate_hz: float) -> None:
    fmt = lambda v, unit: "none in range" if v is None else f"{v:.2f} {unit}"  # noqa: E731
    print(f"model file {out} (sha256 {sha[:16]}...)")
    print(f"  p-k flutter speed   {fmt(plant.flutter_speed_m_s, 'm/s')} at {fmt(plant.flutter_frequency_hz, 'Hz')}")
    print(f"  RFA flutter speed   {fmt(report.rfa_flutter_speed_m_s, 'm/s')} "
          f"(fit error {100 * report.rfa_max_error:.2f} %)")
    print(f"  divergence speed    {fmt(plant.divergence_speed_m_s, 'm/s')}")
    print(f"  airspeed range      {plant.airspeed_range_m_s[0]:g} - {plant.airspeed_range_m_s[1]:g} m/s, "
          f"{plant.n_states} states")
    if plant.schedule is None:
        print(f"  controller          none: {plant.open_loop_only}; the rig runs it open loop")
        return
    print(f"  controller schedule at {plant.schedule.airspeeds_m_s.size} airspeeds; closed loop (observer-based, "
          f"RFA plant) verified stable up to {fmt(report.closed_loop_verified_max_m_s, 'm/s')}")
    margins = [(c.airspeed_m_s, c.delay_margin_steps) for c in report.schedule_checks]
    print("  extra loop delay tolerated at " + ", ".join(
        f"{v:g} m/s: {1e3 * m / control_rate_hz:g} ms" for v, m in margins if plant.flutter_speed_m_s is None
        or 0.9 * plant.flutter_speed_m_s <= v <= 1.2 * plant.flutter_speed_m_s))
