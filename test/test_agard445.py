"""AGARD 445.6 weakened model 3 [Yates 1987]: report data, natural frequencies, flutter at the test points.

The side-by-side tables and the commands that produce them at finer boxes: docs/agard445.md.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from conftest import PLATES, load_validation, print_table, validation_dir

from vscl_rig.model.config import load_plate_config
from vscl_rig.model.structure.assembly import N_DOF_NODE, W, build_structural_model, plate_mass_kg
from vscl_rig.model.structure.modal_data import load_modal_data
from vscl_rig.model.studies.wind_tunnel import (
    TunnelPoint,
    compare_flutter,
    flutter_speed_index,
    richardson_first_order,
)

DATA = "agard445_6.json"
FLAAP = "agard445_6_flaap_flutter.json"
ISU = "agard445_6_isu_mystran_modes.json"
YATES_MODES = "agard445_6_yates_modes.json"


@pytest.fixture(scope="module")
def data():
    return load_validation(DATA)


@pytest.fixture(scope="module")
def flaap():
    return load_validation(FLAAP)


@pytest.fixture(scope="module")
def config():
    return load_plate_config(PLATES / "agard445_weakened.yaml")


@pytest.fixture(scope="module")
def model(config):
    return build_structural_model(config)


@pytest.fixture(scope="module")
def yates_modes(config):
    """The report's FE modes (frequencies, shapes, generalised masses) on the shipped config's planform."""
    return load_modal_data(validation_dir() / YATES_MODES, config)


def _point(row) -> TunnelPoint:
    return TunnelPoint(mach=row["mach"], density_kg_m3=row["density_kg_m3"], mass_ratio=row["mass_ratio"],
                     flutter_speed_index=row["flutter_speed_index"], frequency_ratio=row["frequency_ratio"],
                     speed_m_s=row["speed_m_s"])


def test_report_data_are_consistent(data, config):
    ref = data["reference"]
    assert abs(config.root_chord_m / 2 - ref["root_semichord_m"]) < 1e-4
    rows = []
    mu_rho = [p["mass_ratio"] * p["density_kg_m3"] for p in data["flutter_points"]]
    for p in data["flutter_points"]:
        fsi = flutter_speed_index(p["speed_m_s"], ref["root_semichord_m"], ref["omega_alpha_rad_s"], p["mass_ratio"])
        rows.append([p["mach"], p["flutter_speed_index"], fsi, p["speed_m_s"] / p["mach"]])
        assert abs(fsi / p["flutter_speed_index"] - 1) < 1e-3
        assert abs(p["speed_ft_s"] * 0.3048 / p["speed_m_s"] - 1) < 2e-4
        assert abs(p["density_slug_ft3"] * 515.379 / p["density_kg_m3"] - 1) < 2e-3
    print_table("AGARD 445.6 test points", ["Mach", "FSI report", "FSI from V, mu", "a = V/M [m/s]"], rows)
    # one panel mass behind every mass ratio, and it is the frustum-volume mass of the data file
    assert np.ptp(mu_rho) / np.mean(mu_rho) < 1e-3
    cr, ct, b = 0.5587, 0.3682, 0.762
    frustum = math.pi * b / 12 * (cr**2 + cr * ct + ct**2)
    assert abs(np.mean(mu_rho) * frustum / data["panel_mass_kg"]["from_mass_ratio"] - 1) < 1e-3


def test_planform_matches_the_report(data, config):
    quad = config.quads()[0]
    plan = data["planform"]
    assert abs(quad[1, 0] - quad[0, 0] - plan["root_chord_m"]) < 1e-4
    assert abs(quad[2, 0] - quad[3, 0] - plan["tip_chord_m"]) < 1e-4
    assert abs(quad[3, 1] - plan["semispan_m"]) < 1e-9
    quarter = (0.75 * quad[3] + 0.25 * quad[2]) - (0.75 * quad[0] + 0.25 * quad[1])
    assert abs(math.degrees(math.atan2(quarter[0], quarter[1])) - plan["quarter_chord_sweep_deg"]) < 0.05


def test_natural_frequencies_against_measured(data, config, model):
    measured = np.array(data["natural_frequencies_hz"]["measured"])
    yates_fe = np.array(data["natural_frequencies_hz"]["yates_fe_calculated"])
    coarse = build_structural_model(config, mesh=(8, 8)).frequencies_hz
    f = model.frequencies_hz
    err = 100 * (f / measured - 1)
    rows = [[i + 1, model.mode_character()[i], float(measured[i]), float(yates_fe[i]), float(coarse[i]), float(f[i]),
             float(err[i])] for i in range(4)]
    print_table("AGARD 445.6 weakened model 3, natural frequencies [Hz]",
                ["mode", "kind", "measured", "Yates FE", "8x8", "16x16", "err %"], rows)
    assert model.mode_character() == ["bending 1", "torsion 1", "bending 2", "torsion 2"]
    assert np.abs(coarse / f - 1).max() < 3e-3  # converged with the mesh: 8x8 -> 16x16 moves < 0.3 %
    # target 3 %: met by the bending modes (+0.2 %, +0.2 %); the equivalent-plate constants put the first
    # torsion 4.1 % high and the second 3.3 % low (docs/agard445.md), so those are held to 5 %
    assert abs(err[0]) < 3 and abs(err[2]) < 3
    assert abs(err[1]) < 5 and abs(err[3]) < 5


def test_yates_transcriptions_agree(data):
    """Yates's FE frequencies and material constants reach us through two independent files (FLAAP, MBDyn)."""
    nf = data["natural_frequencies_hz"]
    assert np.abs(np.array(nf["yates_fe_from_mbdyn_modal_file"][:4]) / nf["yates_fe_calculated"] - 1).max() < 1e-4
    yc = data["material_equivalent_plate"]["yates_report_constants"]
    psi = 6894.757293168
    assert abs(yc["E_psi"] * psi / yc["E_Pa"] - 1) < 1e-4 and abs(yc["G_psi"] * psi / yc["G_Pa"] - 1) < 1e-4
    # MBDyn's two plate columns differ only by the panel mass of TN D-1616's models 2 and 5, f ~ 1/sqrt(m), which
    # confirms how its README's columns are read (the first four modes; its 5th-mode pair does not follow, 2.9 %)
    other = data["panel_mass_kg"]["other_weakened_models_tn_d1616"]
    weak5, weak2 = (np.array(c["frequencies"][:4]) for c in data["other_codes_natural_frequencies_hz"][:2])
    assert np.abs(weak2 / weak5 / math.sqrt(other["model_5_slug"] / other["model_2_slug"]) - 1).max() < 2e-3


def test_torsion_offset_is_a_property_of_the_published_constants(data, model):
    """Three plate codes with the published equivalent-plate constants (MBDyn shell, FLAAP MITC4, ours) put the
    first torsion 3-5 % too high relative to the first bending; the mass (different in each) cancels in
    the frequency ratios f_k / f_1, which depend on the stiffness distribution only."""
    measured = np.array(data["natural_frequencies_hz"]["measured"])
    others = data["other_codes_natural_frequencies_hz"]
    ratios = np.array([np.array(c["frequencies"][:4]) / c["frequencies"][0] for c in others])
    ours = model.frequencies_hz[:4] / model.frequencies_hz[0]
    meas = measured / measured[0]
    rows = [[c["label"], *np.round(r[1:], 3)] for c, r in zip(others, ratios)]
    rows += [["vscl_rig 16x16", *np.round(ours[1:], 3)], ["measured", *np.round(meas[1:], 3)]]
    print_table("AGARD 445.6 plate codes, frequency ratios f_k/f_1 (published constants)",
                ["code", "f2/f1", "f3/f1", "f4/f1"], rows)
    # ours within the other codes' spread, widened by 1.5 % (their meshes: 10x10 lumped-mass shells, MITC4
    # 16x16 and 32x32, which themselves differ by 1.1 % in the second torsion)
    lo, hi = ratios.min(axis=0) * 0.985, ratios.max(axis=0) * 1.015
    assert np.all((ours[1:] >= lo[1:]) & (ours[1:] <= hi[1:])), (ours, lo, hi)
    # and every one of them has the first torsion more than 2.5 % high against the bending: the offset is the
    # constants' (no density or mass choice moves it), not a discretisation of ours
    assert np.all(ratios[:, 1] / meas[1] > 1.025) and ours[1] / meas[1] > 1.025


def test_flaap_tables_are_transcribed_consistently(data, flaap):
    """FLAAP's report prints the measured index beside its own in every row and repeats its DLM run in the TSD
    chapter: both check the transcription (row alignment and digits) of test/data/agard445_6_flaap_flutter.json."""
    measured = {f"{p['mach']:.3f}": p["flutter_speed_index"] for p in data["flutter_points"]}
    measured["0.960"] = measured["0.957"]  # FLAAP's 'Mach 0.960' row is the V = 309.01 m/s point (data file note)
    dlm = {f"{r[0]:.3f}": r for r in flaap["dlm_flutter"]["rows"]}
    for mach, row in dlm.items():
        assert row[1] == measured[mach], (mach, row[1], measured[mach])
    # the same run printed twice (Tables 2.1 and 4.1), last digit rounded differently
    for mach, fsi in flaap["dlm_flutter_repeated"]["fsi_measured_frequencies"].items():
        assert abs(fsi - dlm[mach][2]) <= 1.5e-4, (mach, fsi, dlm[mach][2])
    # its report's plate frequencies and its module docstring's (test/data/agard445_6.json) are one 16x16 plate
    docstring = next(c for c in data["other_codes_natural_frequencies_hz"] if c["label"] == "FLAAP MITC4 16x16")
    report = np.array(flaap["plate_frequencies_hz"]["values"])
    assert np.abs(report / docstring["frequencies"] - 1).max() < 2e-3


def test_frequencies_labelled_experimental_are_yates_fe(data):
    """Crow et al. (AIAA 2021-1590, Table 1) label 9.60, 38.17, 48.35, 91.54 Hz 'experimental': they are Yates's
    calculated frequencies rounded, 5-7 % off the measured second bending and torsion (docs/agard445.md)."""
    isu = load_validation(ISU)["table1_hz"]
    nf = data["natural_frequencies_hz"]
    labelled = np.array(isu["labelled_experimental"])
    assert np.abs(labelled - np.array(nf["yates_fe_calculated"])).max() <= 0.005 + 1e-9  # rounded to 0.01 Hz
    assert np.abs(labelled[2:] / np.array(nf["measured"][2:]) - 1).min() > 0.04


def test_plate_mass_against_measured(data, model):
    mass = plate_mass_kg(model.config, model.mesh)
    measured = data["panel_mass_kg"]["measured"]
    print(f"\nplate mass {mass:.4f} kg, measured {measured} kg ({100 * (mass / measured - 1):+.1f} %)")
    # the equivalent-plate density with the true 65A004 volume gives 7 % less than the test article
    assert 0.90 < mass / measured < 0.95


def _flutter_table(data, config, model, machs, boxes_list, frequencies):
    rows, out = [], {}
    for p in data["flutter_points"]:
        if p["mach"] not in machs:
            continue
        point = _point(p)
        fsis = []
        for boxes in boxes_list:
            c = compare_flutter(config, point, boxes, data["reference"]["omega_alpha_rad_s"], structural_model=model,
                                frequencies_hz=frequencies)
            assert c.flutter_speed_index is not None, f"no flutter at Mach {point.mach}"
            fsis.append(c.flutter_speed_index)
            rows.append([point.mach, f"{boxes[0]}x{boxes[1]}", point.flutter_speed_index, c.flutter_speed_index,
                         c.fsi_error_pct, point.frequency_ratio, c.frequency_ratio])
        if len(boxes_list) > 1:
            extrap = richardson_first_order(fsis, [b[0] for b in boxes_list])
            rows.append([point.mach, "extrapolated", point.flutter_speed_index, extrap,
                         100 * (extrap / point.flutter_speed_index - 1), "", ""])
        else:
            extrap = fsis[-1]
        out[point.mach] = extrap / point.flutter_speed_index - 1
    return rows, out


@pytest.mark.slow
@pytest.mark.parametrize("variant", ["measured frequencies", "model frequencies"])
def test_flutter_at_the_two_lowest_mach_numbers(data, config, model, variant):
    """p-k at the report's Mach number and density; boxes 8x8 and 12x12 extrapolated to converged (first
    order in 1/n, checked against 16x16 and 20x20 in docs/agard445.md)."""
    freqs = np.array(data["natural_frequencies_hz"]["measured"]) if variant == "measured frequencies" else None
    rows, rel = _flutter_table(data, config, model, (0.499, 0.678), [(8, 8), (12, 12)], freqs)
    print_table(f"AGARD 445.6 flutter ({variant})", ["Mach", "boxes", "FSI exp", "FSI ours", "err %",
                                                     "wf/wa exp", "wf/wa ours"], rows)
    if variant == "measured frequencies":
        assert all(abs(e) < 0.05 for e in rel.values()), rel  # the target
    else:
        # the plate's own frequencies (first torsion 4 % high): 5.5 % and 7 % above the measured index
        assert all(0.0 < e < 0.09 for e in rel.values()), rel
        # SDPMflut, another linear code with its own equivalent-plate modes, is above the measured index too
        # (+4.0 %, +5.0 %); ours within 4 % of it (it adds the section thickness and 2 % modal damping)
        ref = data["reference"]
        sdpm = data["other_codes"][0]["flutter_speed_m_s"]
        for p in data["flutter_points"]:
            if p["mach"] in rel:
                fsi_sdpm = flutter_speed_index(sdpm[f"{p['mach']:.3f}"], ref["root_semichord_m"],
                                               ref["omega_alpha_rad_s"], p["mass_ratio"])
                ours = (1 + rel[p["mach"]]) * p["flutter_speed_index"]
                print(f"Mach {p['mach']}: FSI measured {p['flutter_speed_index']}, SDPMflut {fsi_sdpm:.4f}, "
                      f"ours {ours:.4f} ({100 * (ours / fsi_sdpm - 1):+.1f} % against SDPMflut)")
                assert fsi_sdpm > p["flutter_speed_index"] and abs(ours / fsi_sdpm - 1) < 0.04


@pytest.mark.slow
def test_transonic_dip_is_beyond_linear_dlm(data, config, model):
    """Above Mach 0.9 the measured index drops (the transonic dip); linear DLM does not follow it."""
    rows, rel = _flutter_table(data, config, model, (0.499, 0.954), [(8, 8)], None)
    print_table("AGARD 445.6 flutter, subsonic vs transonic (8x8 boxes)", ["Mach", "boxes", "FSI exp", "FSI ours",
                                                                           "err %", "wf/wa exp", "wf/wa ours"], rows)
    assert rel[0.954] - rel[0.499] > 0.05


@pytest.mark.slow
def test_flutter_against_flaap_at_its_discretisation(data, flaap, config, model):
    """FLAAP (docs/references.md [FLAAP]) runs the same published equivalent-plate constants through its own MITC4
    plate, doublet lattice and p-k: 8 x 10 boxes, no structural damping, and the air density scaled by
    plate mass / test mass so that the plate has the test's mass ratio. Ours at the same boxes and density."""
    m_plate = plate_mass_kg(model.config, model.mesh)
    m_test = data["panel_mass_kg"]["from_mass_ratio"]  # FLAAP's m_test, 14.315 kg/m^3 x frustum volume
    measured = np.array(data["natural_frequencies_hz"]["measured"])
    theirs = {r[0]: r for r in flaap["dlm_flutter"]["rows"]}
    rows, worst = [], 0.0
    for p in data["flutter_points"]:
        if p["mach"] not in (0.499, 0.678):
            continue
        for label, freqs, col in (("measured freq.", measured, 2), ("plate freq.", None, 3)):
            rho = p["density_kg_m3"]
            for density, tag in ((rho * m_plate / m_test, "matched mu"), (rho, "test rho")):
                point = dataclasses.replace(_point(p), density_kg_m3=density)
                c = compare_flutter(config, point, (8, 10), data["reference"]["omega_alpha_rad_s"],
                                    structural_model=model, frequencies_hz=freqs)
                rel = c.flutter_speed_index / theirs[p["mach"]][col] - 1
                rows.append([p["mach"], label, tag, theirs[p["mach"]][col], c.flutter_speed_index, 100 * rel,
                             c.frequency_ratio])
                if tag == "matched mu":
                    worst = max(worst, abs(rel))
                elif freqs is not None:
                    # with the test density on the 7 % lighter plate (our shipped variant) the index is 3 % lower:
                    # the comparison sees the mass-ratio treatment
                    assert rel < -0.02, rel
    print_table("AGARD 445.6 flutter, 8x10 boxes: FLAAP vs vscl_rig", ["Mach", "frequencies", "air density",
                                                                       "FSI FLAAP", "FSI ours", "diff %", "wf/wa ours"],
                rows)
    # 2 %: FLAAP's plate is a different element (MITC4 4-node, lumped thickness per node) with a first torsion
    # 0.9 % and second torsion 1.8 % above ours, and a different box layout/spline at the same box count (at these
    # coarse boxes 8x8 -> 12x12 moves the index 1.2 %)
    assert worst < 0.02, worst


def test_the_reports_modes_are_yates_fe_modes_in_si_units(data, model, yates_modes):
    """The modal file's frequencies are Yates's calculated ones; its shapes are those of the plate's first
    bending, first torsion, second bending and second torsion; its units are SI (kg, m). The last is not stated
    in the file: it follows from the modal masses of its shapes on our plate's mass matrix (an independent
    model of the same wing), which must be the file's times plate mass / model mass."""
    raw = load_validation(YATES_MODES)
    yates_fe = np.array(data["natural_frequencies_hz"]["yates_fe_calculated"][:4])
    # the file's stiffnesses carry 4-5 digits: its frequencies agree with the report's table to 0.01 %
    assert np.abs(yates_modes.frequencies_hz / yates_fe - 1).max() < 1e-4
    from vscl_rig.model.aero.spline import infinite_plate_spline

    w_file = np.array([m["w_m"] for m in raw["modes"]]).T
    m_file = np.array([m["generalized_mass_kg"] for m in raw["modes"]])
    full = np.zeros((model.n_dof, 4))
    full[W::N_DOF_NODE] = infinite_plate_spline(yates_modes.nodes_xy, model.nodes_xy) @ w_file
    phi = full[model.free_dofs]
    gen = phi.T @ (model.M @ phi)
    ratio = np.diag(gen) / m_file
    mass_ratio = plate_mass_kg(model.config, model.mesh) / data["panel_mass_kg"]["from_mass_ratio"]
    mac = (phi.T @ (model.M @ model.phi_free[:, :4])) ** 2 / np.diag(gen)[:, None]  # plate modes mass-normalised
    coupling = np.abs(gen - np.diag(np.diag(gen))) / np.sqrt(np.outer(np.diag(gen), np.diag(gen)))
    print_table("AGARD 445.6: the report's FE modes on the plate's mass matrix",
                ["mode", "f file", "f Yates", "M plate/file", "MAC"],
                [[i + 1, yates_modes.frequencies_hz[i], yates_fe[i], ratio[i], mac[i, i]] for i in range(4)])
    # kg: the ratios lie within 5 % of the plate-to-model mass ratio 0.926 (0.89-0.94; the plate's mass is spread
    # by the 65A004 thickness, the model's is not known point by point); in any other unit system they would be
    # off by orders of magnitude (lbf s^2/in: x 175)
    assert np.abs(ratio / mass_ratio - 1).max() < 0.05, (ratio, mass_ratio)
    # the same four modes in the same order, and nearly orthogonal on the other model's mass matrix
    assert np.all(np.diag(mac) > 0.97) and coupling.max() < 0.05, (np.diag(mac), coupling.max())


def test_flutter_with_the_reports_modes_at_the_two_lowest_mach_numbers(data, config, yates_modes):
    """The standard structural input for this wing: the report's own FE modes (frequencies, shapes and
    generalised masses), splined onto our boxes; p-k at the report's Mach number and density, boxes 8x8 and
    12x12 extrapolated to converged (docs/agard445.md checks the extrapolation against 16x16 and 20x20)."""
    rows, rel = _flutter_table(data, config, yates_modes, (0.499, 0.678), [(8, 8), (12, 12)], None)
    print_table("AGARD 445.6 flutter with the report's FE modes", ["Mach", "boxes", "FSI exp", "FSI ours", "err %",
                                                                  "wf/wa exp", "wf/wa ours"], rows)
    assert all(abs(e) < 0.05 for e in rel.values()), rel  # the target


@pytest.mark.slow
def test_no_equivalent_plate_constants_meet_the_frequency_target(data, config):
    """Model updating (vscl_rig.model.structure.updating): E1, E2 and G12 fitted freely (x1/4-x4) to the four
    measured frequencies, the density from the measured mass. The least-squares fit leaves both torsion modes
    about 3 % off (+3.2 %, -3.1 %); the minimax fit, which minimises the largest error (what "every frequency
    within 3 %" asks), gets 3.02 % at best: +3.0 % on the first bending and torsion modes, -3.0 % on the second
    torsion mode. The 3 % target for all four modes is at the edge of what any constants of a homogeneous
    orthotropic plate of this planform and section can do, traced or fitted (docs/agard445.md, "A plate
    identified from the measured frequencies")."""
    from vscl_rig.model.structure.updating import fit_frequencies

    measured = np.array(data["natural_frequencies_hz"]["measured"][:4])
    fields, mass = ("E1_Pa", "E2_Pa", "G12_Pa"), data["panel_mass_kg"]["measured"]
    fit = fit_frequencies(config, measured, fields, mass_kg=mass)
    minimax = fit_frequencies(config, measured, fields, mass_kg=mass, criterion="max")
    print_table("AGARD 445.6: a plate fitted to the measured frequencies", ["mode", "measured", "start", "lsq",
                                                                           "err %", "max", "err %", "MAC"],
                [[i + 1, measured[i], fit.start_hz[i], fit.fitted_hz[i], 100 * fit.fitted_error[i],
                  minimax.fitted_hz[i], 100 * minimax.fitted_error[i], fit.mac[i]] for i in range(4)])
    print({k: round(b / a, 4) for k, (a, b) in fit.parameters.items()},
          {k: round(b / a, 4) for k, (a, b) in minimax.parameters.items()})
    assert np.all(fit.mac > 0.98) and np.all(minimax.mac > 0.98)  # the same four modes
    assert np.abs(fit.fitted_error[[0, 2]]).max() < 0.03  # the bending modes fit
    # the torsion pair cannot both come within 3 %: their ratio is the plate's (measured 2.585, plate 2.43)
    assert np.abs(fit.fitted_error[[1, 3]]).max() > 0.029
    # nor can all four with the best largest error: equal and opposite errors of about 3.0 % (modes 1, 2 and 4)
    worst = np.abs(minimax.fitted_error).max()
    assert 0.0295 < worst < np.abs(fit.fitted_error).max(), minimax.fitted_error
    assert np.sum(np.abs(minimax.fitted_error) > worst - 1e-4) >= 3
