"""``vscl-rig modes PLATE``: natural frequencies and mode shapes of a plate (docs/spec.md §1-§3)."""

from __future__ import annotations

import argparse
from pathlib import Path

from vscl_rig.cli.common import (
    add_output_flags,
    add_plate_argument,
    parse_mesh,
    plate_config,
    print_json,
    progress,
    step,
)
from vscl_rig.errors import InputError


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("modes", help="natural frequencies and mode shapes of a plate",
                       description="Build the plate FE model (FSDT Q8 + AFC patches) and solve its first modes.")
    add_plate_argument(p)
    p.add_argument("--modes", type=int, default=None, help="number of modes (default: the config's)")
    p.add_argument("--mesh", default=None, metavar="NXxNY",
                   help="override the mesh, e.g. 12x24: NX chordwise, NY spanwise over the whole span (a cranked "
                        "plate splits NY between its segments like its configured counts)")
    p.add_argument("--no-patches", action="store_true", help="remove the AFC patches")
    p.add_argument("--sensor-circuit", choices=["open", "short"], default=None,
                   help="sensor electrodes open (default) or short circuit")
    fit = p.add_argument_group("model updating (docs/spec.md section 3): fit material constants to measured "
                               "frequencies; the modes, plots and JSON are then those of the fitted plate")
    fit.add_argument("--fit-frequencies", default=None, metavar="F1,F2,...",
                     help="measured natural frequencies [Hz] of the first modes, in the plate's mode order")
    fit.add_argument("--fit-fields", default="E1_Pa,E2_Pa,G12_Pa", metavar="FIELD,...",
                     help="material fields to scale (default E1_Pa,E2_Pa,G12_Pa; G13/G23 follow G12)")
    fit.add_argument("--fit-material", default=None, metavar="NAME", help="the material (default: the only one)")
    fit.add_argument("--fit-mass", type=float, default=None, metavar="KG",
                     help="measured mass: the density is set so that the plate weighs it, before the fit")
    fit.add_argument("--fit-criterion", choices=["lsq", "max"], default="lsq",
                     help="minimise the sum of squares of the relative frequency errors (lsq, default) or the "
                          "largest of them (max: for a target such as 'every frequency within 3 %%')")
    fit.add_argument("--write-config", default=None, metavar="FILE.yaml", help="write the fitted plate config")
    add_output_flags(p, "the frequencies, mode characters and mesh", "mesh.png, modes.png and thickness.png")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    # here, not at the top: the physics (scipy, panelaero, python-control) would add 1-4 s to `vscl-rig --help`
    from vscl_rig.model.structure.assembly import build_structural_model

    config = plate_config(args)
    mesh = parse_mesh(args.mesh) if args.mesh else None
    if args.modes is not None and args.modes < 1:
        raise InputError(f"--modes must be >= 1, got {args.modes}")
    quiet = args.quiet
    fit = None
    if args.fit_frequencies is not None:
        config, fit = _fit(args, config, mesh)
    elif (args.write_config or args.fit_mass is not None or args.fit_material is not None
          or args.fit_criterion != "lsq"):
        raise InputError("--write-config, --fit-mass, --fit-material and --fit-criterion go with --fit-frequencies")
    with step(f"building and solving {config.name}", quiet=quiet):
        model = build_structural_model(config, n_modes=args.modes, mesh=mesh,
                                       include_patches=not args.no_patches, sensor_circuit=args.sensor_circuit)
    chars = model.mode_character()
    coverage = model.patch_coverage()
    for name, cov in coverage.items():
        if not cov["exact"]:
            progress(f"note: patch {name!r} covers s={cov['covered_s']}, t={cov['covered_t']} on this mesh "
                     f"(requested s={cov['requested_s']}, t={cov['requested_t']}); choose a mesh aligned with "
                     "the patch edges for the exact region", quiet)
    plots = {}
    if args.plot:
        from vscl_rig.model.plots.structure import (  # only with --plot: matplotlib (+0.6 s)
            plot_mesh,
            plot_modes,
            plot_thickness,
        )

        out = Path(args.plot)
        out.mkdir(parents=True, exist_ok=True)
        plots = {"mesh": str(plot_mesh(model, out / "mesh.png")), "modes": str(plot_modes(model, out / "modes.png")),
                 "thickness": str(plot_thickness(model, out / "thickness.png"))}
        progress(f"plots written to {out}", quiet)
    if args.json:
        print_json(
            {
                "plate": config.name,
                "frequencies_hz": model.frequencies_hz,
                "character": chars,
                "n_dof": model.n_dof,
                "n_free_dof": int(model.free_dofs.size),
                "n_nodes": model.mesh.n_nodes,
                "n_elements": model.mesh.n_elements,
                "mesh": [model.mesh.nx, sum(model.mesh.ny_per_segment)],
                "tip_node": model.tip_node,
                "tip_xy_m": model.tip_xy,
                "actuators": model.actuator_names,
                "sensors": model.sensor_names,
                "patch_coverage": coverage,
                "plots": plots,
                **({"fit": fit.as_dict()} if fit is not None else {}),
            }
        )
        return 0
    if fit is not None:
        _print_fit(fit)
    print(f"{config.name}: {model.mesh.n_elements} elements ({model.mesh.nx} x {sum(model.mesh.ny_per_segment)}), "
          f"{model.n_dof} DOF, tip mid-point node {model.tip_node} at "
          f"({model.tip_xy[0]:.4f}, {model.tip_xy[1]:.4f}) m")
    print(f"{'mode':>4}  {'f [Hz]':>10}  character")
    for i, (f, c) in enumerate(zip(model.frequencies_hz, chars, strict=True)):
        print(f"{i + 1:>4}  {f:>10.3f}  {c}")
    return 0


def _fit(args: argparse.Namespace, config, mesh):
    """The plate fitted to ``--fit-frequencies`` (written to ``--write-config``), and the fit."""
    from vscl_rig.model.structure.updating import fit_frequencies

    try:
        target = [float(v) for v in args.fit_frequencies.split(",")]
    except ValueError:
        raise InputError(f"--fit-frequencies {args.fit_frequencies!r}: give comma-separated numbers in Hz") from None
    fields = [f.strip() for f in args.fit_fields.split(",") if f.strip()]
    if args.write_config and Path(args.write_config).suffix not in (".yaml", ".yml"):
        raise InputError(f"--write-config {args.write_config!r}: the plate config is YAML (.yaml or .yml)")
    with step(f"fitting {', '.join(fields)} of {config.name} to {len(target)} measured frequencies", quiet=args.quiet):
        fit = fit_frequencies(config, target, fields, material=args.fit_material, mass_kg=args.fit_mass, mesh=mesh,
                              criterion=args.fit_criterion)
    for note in fit.notes:
        progress(f"note: {note}", args.quiet)
    if args.write_config:
        _write_config(fit, Path(args.write_config))
        progress(f"fitted plate config written to {args.write_config}", args.quiet)
    return fit.config, fit


def _write_config(fit, path: Path) -> None:
    import yaml

    lines = [f"# {fit.config.name}, material {fit.material} fitted to measured natural frequencies "
             "(vscl-rig modes --fit-frequencies): a calibration, see docs/spec.md section 3"]
    lines += [f"#   {line}" for line in fit.table_lines()]
    body = yaml.safe_dump(fit.config.model_dump(mode="json"), sort_keys=False)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines) + "\n" + body)


def _print_fit(fit) -> None:
    print(f"fit of material {fit.material} ({fit.evaluations} modal solutions):")
    print("\n".join(f"  {line}" for line in fit.table_lines()) + "\n")
