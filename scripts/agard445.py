#!/usr/bin/env python3
"""AGARD 445.6 weakened model 3: natural frequencies and flutter against the measured ones.

Reads the test points from test/data/agard445_6.json (with their sources), builds
config/plates/agard445_weakened.yaml, prints the frequency table, then p-k flutter at every subsonic
test point (the report's Mach number and density) for each box count given, the flutter speed index and
frequency ratio reduced as the report does, and the first-order extrapolation in the box count.
Supersonic points are listed without a result (the doublet-lattice method is subsonic).

    .venv/bin/python scripts/agard445.py --boxes 8x8,12x12,16x16 [--mach 0.499,0.678] [--json OUT]

Traced alternatives to the shipped inputs (docs/agard445.md, "Traced alternatives"): ``--constants yates1987``
puts the report's own material constants (E, G, nu of the data file, as E1 = E2 = E) on the plate,
``--density-from-mass`` scales the density so that the plate weighs the measured panel mass.
``--yates-modes`` flies the report's own finite-element modes (frequencies, shapes and generalised masses of
test/data/agard445_6_yates_modes.json) instead of the plate's, the standard structural input for this wing
(docs/agard445.md, "Flutter with the report's modes"); with ``--measured-frequencies`` their frequencies are
replaced by the measured ones. ``--identified`` fits E1, E2 and G12 of the plate to the measured frequencies
after setting its density from the measured mass (model updating, vscl_rig.model.structure.updating): a
calibration of the structure, whose flutter is then a prediction (docs/agard445.md, "A plate identified from the
measured frequencies"). ``--matched-mass-ratio`` instead scales the air density of every test point by
plate mass / test panel mass (the mass behind the tabulated mass ratios), so that the plate flutters at the
test's mass ratio, as FLAAP's published comparison does (docs/agard445.md, "Other codes for the same wing").
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from vscl_rig.cli.common import parse_mesh  # noqa: E402
from vscl_rig.model.config import PlateConfig, load_plate_config  # noqa: E402
from vscl_rig.model.structure.assembly import StructuralModel, build_structural_model, plate_mass_kg  # noqa: E402
from vscl_rig.model.structure.modal_data import ModalData, load_modal_data  # noqa: E402
from vscl_rig.model.structure.updating import fit_frequencies, with_density_for_mass, with_material  # noqa: E402
from vscl_rig.model.studies.wind_tunnel import (  # noqa: E402
    TunnelPoint,
    compare_flutter,
    richardson_first_order,
)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--plate", default=str(REPO / "config/plates/agard445_weakened.yaml"))
    parser.add_argument("--data", default=str(REPO / "test/data/agard445_6.json"))
    parser.add_argument("--boxes", default="8x8,12x12,16x16", help="comma-separated NCxNS list")
    parser.add_argument("--mach", default=None, help="comma-separated Mach numbers (default: all subsonic)")
    parser.add_argument("--modes", type=int, default=None)
    parser.add_argument("--mesh", default=None, help="structural mesh NXxNY (default: the config's)")
    parser.add_argument("--measured-frequencies", action="store_true",
                        help="flutter with the measured natural frequencies (the model's mode shapes kept)")
    parser.add_argument("--kernel", choices=["fast", "panelaero"], default=None,
                        help="who evaluates the DLM influence matrices (default: the config's)")
    parser.add_argument("--constants", choices=["config", "yates1987", "yates1987-e2"], default="config",
                        help="material constants: the config's; the report's E, G, nu (data file) as E1 = E2 = E; "
                             "or (yates1987-e2) the report's E as E1 and G as G12 = G13 = G23, with the config's "
                             "E2, which the report does not give")
    parser.add_argument("--density-from-mass", action="store_true",
                        help="scale the density so that the plate weighs the measured panel mass (data file)")
    parser.add_argument("--matched-mass-ratio", action="store_true",
                        help="air density x plate mass / test panel mass (data file), i.e. the test's mass ratio")
    parser.add_argument("--yates-modes", action="store_true",
                        help="flutter with the report's FE modes (test/data/agard445_6_yates_modes.json), "
                             "not the plate's")
    parser.add_argument("--identified", action="store_true",
                        help="fit E1, E2, G12 to the measured frequencies, the density from the measured mass")
    parser.add_argument("--criterion", choices=["lsq", "max"], default="lsq",
                        help="with --identified: least squares of the frequency errors, or the largest of them")
    parser.add_argument("--json", default=None, help="write the results to this JSON file")
    args = parser.parse_args()

    if args.yates_modes and (args.constants != "config" or args.density_from_mass or args.mesh or args.identified):
        parser.error("--yates-modes replaces the plate's structure: --constants, --density-from-mass, --identified "
                     "and --mesh do not apply to it")
    if args.criterion != "lsq" and not args.identified:
        parser.error("--criterion goes with --identified")
    if args.identified and (args.constants != "config" or args.density_from_mass):
        parser.error("--identified fits the constants and sets the density itself: not with --constants or "
                     "--density-from-mass")
    data = json.loads(Path(args.data).read_text())
    config = load_plate_config(args.plate)
    mesh = parse_mesh(args.mesh) if args.mesh else None
    if args.constants != "config":
        config = with_report_constants(config, data["material_equivalent_plate"]["yates_report_constants"],
                                       keep_e2=args.constants == "yates1987-e2")
    if args.density_from_mass:
        config = with_density_for_mass(config, data["panel_mass_kg"]["measured"], mesh)[0]
    measured = np.array(data["natural_frequencies_hz"]["measured"])
    yates_fe = np.array(data["natural_frequencies_hz"]["yates_fe_calculated"])
    if args.identified:
        fit = fit_frequencies(config, measured[:4], ("E1_Pa", "E2_Pa", "G12_Pa"),
                              mass_kg=data["panel_mass_kg"]["measured"], mesh=mesh, criterion=args.criterion)
        config = fit.config
        print(f"identified plate ({fit.evaluations} modal solutions; notes: {'; '.join(fit.notes)})")
        print("\n".join(fit.table_lines()))
    sm: ModalData | StructuralModel
    if args.yates_modes:
        sm = load_modal_data(REPO / "test/data/agard445_6_yates_modes.json", config)
        if args.modes is not None:
            sm = sm.truncated(args.modes)
        n = min(4, sm.n_modes)
        mass = data["panel_mass_kg"]["from_mass_ratio"]  # the report's modes are those of the tested model
        print(f"the report's FE modes ({sm.source})")
        print("| mode | measured [Hz] | report's FE modes [Hz] | vs measured |")
        print("|---|---|---|---|")
        for i in range(n):
            f = sm.frequencies_hz[i]
            print(f"| {i + 1} | {measured[i]:.2f} | {f:.4f} | {100 * (f / measured[i] - 1):+.1f} % |")
    else:
        sm = build_structural_model(config, n_modes=args.modes, mesh=mesh)
        n = min(4, sm.n_modes)
        mass = plate_mass_kg(sm.config, sm.mesh)
        print(f"structural mesh {sm.mesh.nx}x{sum(sm.mesh.ny_per_segment)}, plate mass {mass:.4f} kg (measured "
              f"{data['panel_mass_kg']['measured']} kg, from mu: {data['panel_mass_kg']['from_mass_ratio']} kg)")
        print("| mode | measured [Hz] | Yates FE [Hz] | vscl_rig [Hz] | vs measured | vs Yates FE |")
        print("|---|---|---|---|---|---|")
        chars = sm.mode_character()
        for i in range(n):
            f = sm.frequencies_hz[i]
            print(f"| {i + 1} {chars[i]} | {measured[i]:.2f} | {yates_fe[i]:.2f} | {f:.2f} | "
                  f"{100 * (f / measured[i] - 1):+.1f} % | {100 * (f / yates_fe[i] - 1):+.1f} % |")

    omega_alpha = data["reference"]["omega_alpha_rad_s"]
    boxes_list = [parse_mesh(b) for b in args.boxes.split(",")]
    machs = None if args.mach is None else [float(m) for m in args.mach.split(",")]
    results = {"frequencies_hz": sm.frequencies_hz.tolist(), "mass_kg": mass, "flutter": [],
               "flutter_frequencies": "measured" if args.measured_frequencies else "model",
               "modes": "report FE" if args.yates_modes else "plate"}
    air_scale = 1.0
    if args.matched_mass_ratio:
        air_scale = mass / data["panel_mass_kg"]["from_mass_ratio"]
        print(f"\nair density x {air_scale:.4f} (plate mass / {data['panel_mass_kg']['from_mass_ratio']} kg): "
              "the plate at the test's mass ratio")
    if args.measured_frequencies:
        print(f"\nflutter with the measured frequencies {measured[:n].tolist()} Hz and the model's mode shapes")
    print("\n| Mach | regime | boxes | FSI measured | FSI vscl_rig | error | w_f/w_a measured | w_f/w_a vscl_rig "
          "| V_f [m/s] | f_f [Hz] | Qhh+p-k [s] |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for row in data["flutter_points"]:
        if machs is not None and row["mach"] not in machs:
            continue
        point = TunnelPoint(mach=row["mach"], density_kg_m3=row["density_kg_m3"] * air_scale,
                          mass_ratio=row["mass_ratio"], flutter_speed_index=row["flutter_speed_index"],
                          frequency_ratio=row["frequency_ratio"], speed_m_s=row["speed_m_s"])
        if point.mach >= 1.0:
            print(f"| {point.mach} | supersonic | - | {point.flutter_speed_index:.4f} | (DLM is subsonic) | | "
                  f"{point.frequency_ratio:.4f} | | | | |")
            continue
        fsis, counts = [], []
        for boxes in boxes_list:
            c = compare_flutter(config, point, boxes, omega_alpha, structural_model=sm, kernel=args.kernel,
                                frequencies_hz=measured[:n] if args.measured_frequencies else None)
            results["flutter"].append({"mach": point.mach, "boxes": list(boxes), "speed_m_s": c.speed_m_s,
                                       "frequency_hz": c.frequency_hz, "fsi": c.flutter_speed_index,
                                       "frequency_ratio": c.frequency_ratio, "regime": c.regime,
                                       "seconds": c.qhh_s})
            if c.flutter_speed_index is None:
                print(f"| {point.mach} | {c.regime} | {boxes[0]}x{boxes[1]} | {point.flutter_speed_index:.4f} | "
                      "no flutter | | | | | | |")
                continue
            fsis.append(c.flutter_speed_index)
            counts.append(boxes[0])
            print(f"| {point.mach} | {c.regime} | {boxes[0]}x{boxes[1]} | {point.flutter_speed_index:.4f} | "
                  f"{c.flutter_speed_index:.4f} | {c.fsi_error_pct:+.1f} % | {point.frequency_ratio:.4f} | "
                  f"{c.frequency_ratio:.4f} | {c.speed_m_s:.1f} | {c.frequency_hz:.2f} | {c.qhh_s:.0f} |", flush=True)
        if len(fsis) >= 2:
            extrap = richardson_first_order(fsis, counts)
            err = 100 * (extrap / point.flutter_speed_index - 1)
            print(f"| {point.mach} | {regime_name(point.mach)} | extrapolated | {point.flutter_speed_index:.4f} | "
                  f"{extrap:.4f} | {err:+.1f} % | | | | | |", flush=True)
            results["flutter"].append({"mach": point.mach, "boxes": "extrapolated", "fsi": extrap})
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=1))


def with_report_constants(config: PlateConfig, constants: dict, keep_e2: bool = False) -> PlateConfig:
    """The report's E, G, nu on every orthotropic material as E1 = E2 = E, G12 = G13 = G23 = G (density kept);
    with ``keep_e2`` the material's own E2 instead of E (the report gives no chordwise modulus)."""
    e, g, nu = constants["E_Pa"], constants["G_Pa"], constants["nu"]
    for name, material in config.materials.items():
        e2 = material.model_dump()["E2_Pa"] if keep_e2 else e
        config = with_material(config, name, {"E1_Pa": e, "E2_Pa": e2, "nu12": nu, "G12_Pa": g, "G13_Pa": g,
                                              "G23_Pa": g})
    return config


def regime_name(mach: float) -> str:
    from vscl_rig.model.studies.wind_tunnel import regime

    return regime(mach)


if __name__ == "__main__":
    main()
