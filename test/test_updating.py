"""Model updating (vscl_rig.model.structure.updating, `vscl-rig modes --fit-frequencies`): material constants
fitted to natural frequencies. Checked against plates whose true constants are known: the frequencies of a
plate with changed constants are the "measurement", and the fit must find those constants again."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from conftest import PLATES, REPO

from vscl_rig.errors import ConfigError
from vscl_rig.model.config import OrthotropicMaterial, load_plate_config, plate_config_from_dict
from vscl_rig.model.structure.assembly import build_structural_model, plate_mass_kg
from vscl_rig.model.structure.updating import fit_frequencies


def _plate(name: str = "updating_test", /, **material: float):
    """A plate beyond the shipped ones: swept30_bkwd's laminate on a tapered, coarsely meshed planform."""
    data = load_plate_config(PLATES / "swept30_bkwd.yaml").model_dump(mode="json")
    data["name"] = name
    data["planform"] = {"kind": "corners", "corners_xy_m": [[0.0, 0.0], [0.3, 0.0], [0.42, 0.45], [0.22, 0.45]]}
    data["mesh"] = {"nx": 6, "ny": 8}
    data["modes"] = 4
    data["materials"]["cfrp"].update(material)
    data["aero"]["reference_chord_m"] = 0.3
    return plate_config_from_dict(data)


@pytest.fixture(scope="module")
def nominal():
    return _plate()


def test_a_fit_finds_the_constants_that_made_the_frequencies(nominal):
    true = {"E1_Pa": 128.0e9 * 1.15, "E2_Pa": 9.4e9 * 0.8, "G12_Pa": 6.3e9 * 1.3}
    measured = build_structural_model(_plate(**true)).frequencies_hz
    start = build_structural_model(nominal).frequencies_hz
    fit = fit_frequencies(nominal, measured, ("E1_Pa", "E2_Pa", "G12_Pa"), tie_shear=False)
    print(f"\nstart {np.round(start, 3)}, measured {np.round(measured, 3)}, fitted {np.round(fit.fitted_hz, 3)}; "
          f"{fit.evaluations} modal solutions")
    assert np.abs(fit.start_error).max() > 0.03  # the fit has something to do
    # four frequencies, three unknowns, noise-free: the true constants (the frequencies' sensitivity to E2 is
    # the smallest, about 0.05 %/%, hence its wider tolerance)
    for name, value in true.items():
        assert abs(fit.parameters[name][1] / value - 1) < (3e-3 if name == "E2_Pa" else 5e-4), (name, fit.parameters)
    # the modes stay those of the starting plate (MAC against its shapes; the constants changed them a little)
    assert np.abs(fit.fitted_error).max() < 1e-5 and np.all(fit.mac > 0.99)
    fitted, start_material = fit.config.materials["cfrp"], nominal.materials["cfrp"]
    assert isinstance(fitted, OrthotropicMaterial) and isinstance(start_material, OrthotropicMaterial)
    assert fitted.G13_Pa == start_material.G13_Pa  # not tied


def test_the_measured_mass_sets_the_density_before_the_fit(nominal):
    """A plate 10 % denser and 20 % stiffer in E1: with its measured mass the fit needs only the stiffness;
    the density comes out exactly."""
    true = _plate(E1_Pa=128.0e9 * 1.2, rho_kg_m3=1600.0 * 1.1)
    sm = build_structural_model(true)
    mass = plate_mass_kg(true, sm.mesh)
    fit = fit_frequencies(nominal, sm.frequencies_hz[:3], ("E1_Pa",), mass_kg=mass)
    assert abs(fit.parameters["rho_kg_m3"][1] / 1760.0 - 1) < 1e-9
    assert abs(fit.parameters["E1_Pa"][1] / (128.0e9 * 1.2) - 1) < 5e-4
    assert abs(fit.mass_kg[1] / mass - 1) < 1e-9 and "density of cfrp set to" in fit.notes[0]
    # G12 was not fitted, so G13/G23 are not tied to it
    assert set(fit.parameters) == {"E1_Pa", "rho_kg_m3"}


def test_a_fit_that_cannot_match_leaves_the_residual_visible(nominal):
    """One field for four frequencies whose ratios it cannot change (a density-like error): the best fit and
    its residuals are reported, not hidden."""
    measured = build_structural_model(nominal).frequencies_hz * np.array([1.0, 1.05, 0.95, 1.0])
    fit = fit_frequencies(nominal, measured, ("E2_Pa",))
    assert np.abs(fit.fitted_error).max() > 0.01


@pytest.mark.parametrize("criterion", ["lsq", "max"])
def test_both_criteria_against_their_closed_forms(nominal, criterion):
    """The density alone for four frequencies of another plate (this one has one material and no patches, so
    every frequency is exactly f_i sqrt(rho0 / rho)): with a_i = f_i / target_i and s = sqrt(rho0 / rho) the
    errors are s a_i - 1, whose sum of squares is least at s = sum(a) / sum(a^2) and whose largest magnitude is
    least at s = 2 / (max a + min a), where it is (max a - min a) / (max a + min a) (equal and opposite errors
    of the two extreme modes)."""
    start = build_structural_model(nominal).frequencies_hz
    measured = start * np.array([1.02, 0.99, 1.04, 1.0])
    a = start / measured
    s = a.sum() / (a**2).sum() if criterion == "lsq" else 2.0 / (a.max() + a.min())
    fit = fit_frequencies(nominal, measured, ("rho_kg_m3",), criterion=criterion)
    rho0, rho = fit.parameters["rho_kg_m3"]
    print(f"\n{criterion}: rho x{rho / rho0:.6f} (closed form x{s**-2:.6f}); errors "
          f"{np.round(100 * fit.fitted_error, 3)} %; {fit.evaluations} modal solutions")
    # the fit's tolerances (xtol 1e-10, SLSQP ftol 1e-10) and the 1e-4 finite-difference step: 1e-6 relative
    assert abs(rho / rho0 * s**2 - 1) < 1e-6
    assert np.allclose(fit.fitted_error, s * a - 1, atol=1e-7)
    if criterion == "max":
        worst = (a.max() - a.min()) / (a.max() + a.min())
        assert abs(np.abs(fit.fitted_error).max() - worst) < 1e-7
        assert f"criterion max: largest error {100 * worst:.2f} %" in "\n".join(fit.table_lines())


def test_the_minimax_fit_has_the_smaller_largest_error(nominal):
    """Two fields, four frequencies that no constants match exactly: the minimax fit's largest error is
    below the least-squares fit's (its start), and it is reached by more than one mode (equal ripple)."""
    measured = build_structural_model(nominal).frequencies_hz * np.array([1.05, 0.97, 1.0, 1.03])
    lsq = fit_frequencies(nominal, measured, ("E1_Pa", "G12_Pa"))
    mm = fit_frequencies(nominal, measured, ("E1_Pa", "G12_Pa"), criterion="max")
    worst_lsq, worst_mm = np.abs(lsq.fitted_error).max(), np.abs(mm.fitted_error).max()
    print(f"\nlargest error: lsq {100 * worst_lsq:.3f} % {np.round(100 * lsq.fitted_error, 3)}, "
          f"max {100 * worst_mm:.3f} % {np.round(100 * mm.fitted_error, 3)}; {mm.evaluations} modal solutions")
    assert worst_lsq > 0.005  # the frequencies cannot all be matched
    assert worst_mm < worst_lsq * 0.99
    assert np.sum(np.abs(mm.fitted_error) > worst_mm - 1e-5) >= 2
    assert mm.criterion == "max" and mm.as_dict()["criterion"] == "max"


@pytest.mark.parametrize("kwargs, message", [
    ({"target_hz": [10.0, -1.0]}, r"measured frequency 2 = -1\.0: must be a positive number"),
    ({"target_hz": []}, "at least one measured frequency"),
    ({"parameters": ("E_Pa",)}, r"'E_Pa' is not a field of the orthotropic material 'cfrp' that can be fitted"),
    ({"parameters": ("thickness_m",)}, r"'thickness_m' is not a field"),
    ({"parameters": ()}, "at least one material field"),
    ({"material": "steel"}, r"material 'steel' is not in updating_test \(it has \['cfrp'\]\)"),
    ({"mass_kg": 0.0}, r"measured mass 0\.0 kg: must be a positive number"),
    ({"parameters": ("rho_kg_m3",), "mass_kg": 1.0}, "do not fit rho_kg_m3 as well"),
    ({"criterion": "minimax"}, r"criterion 'minimax': one of \['lsq', 'max'\]"),
])
def test_bad_fit_input_names_the_value(nominal, kwargs, message):
    args = {"target_hz": [10.0, 20.0], "parameters": ("E1_Pa",), **kwargs}
    with pytest.raises(ConfigError, match=message):
        fit_frequencies(nominal, **args)


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "vscl_rig.cli", *args], capture_output=True, text=True, cwd=REPO,
                          timeout=600)


def test_cli_fit_writes_a_config_that_reproduces_the_fit(tmp_path):
    """`vscl-rig modes PLATE --fit-frequencies ... --write-config`: the written config is a plate like any other
    (it loads, solves to the fitted frequencies and builds)."""
    # G13 and G23 follow G12 in the CLI's fit (the default), so they do in the true plate
    true = _plate(E1_Pa=128.0e9 * 0.9, G12_Pa=6.3e9 * 1.2, G13_Pa=6.3e9 * 1.2, G23_Pa=3.15e9 * 1.2)
    measured = build_structural_model(true).frequencies_hz
    plate = tmp_path / "nominal.yaml"
    import yaml

    plate.write_text(yaml.safe_dump(_plate().model_dump(mode="json"), sort_keys=False))
    out = tmp_path / "fitted.yaml"
    proc = _cli("modes", str(plate), "--fit-frequencies", ",".join(f"{f:.6f}" for f in measured),
                "--fit-fields", "E1_Pa,G12_Pa", "--write-config", str(out), "--json", "--quiet")
    assert proc.returncode == 0, proc.stderr
    res = json.loads(proc.stdout)
    assert abs(res["fit"]["parameters"]["E1_Pa"]["factor"] - 0.9) < 1e-3
    assert abs(res["fit"]["parameters"]["G12_Pa"]["factor"] - 1.2) < 1e-3
    assert np.allclose(res["frequencies_hz"], measured, rtol=1e-5)
    assert out.read_text().startswith("# updating_test, material cfrp fitted to measured natural frequencies")
    again = build_structural_model(load_plate_config(out)).frequencies_hz
    assert np.allclose(again, measured, rtol=1e-5)
    built = _cli("build", str(out), "-o", str(tmp_path / "fitted.npz"), "--quiet", "--json")
    assert built.returncode == 0, built.stderr
    for extra, message in ((["--fit-frequencies", "ten"], "--fit-frequencies 'ten': give comma-separated numbers"),
                           (["--fit-frequencies", "10", "--fit-fields", "E9_Pa"], "'E9_Pa' is not a field"),
                           (["--write-config", str(out)], "go with --fit-frequencies"),
                           (["--fit-criterion", "max"], "go with --fit-frequencies"),
                           (["--fit-frequencies", "10", "--fit-criterion", "minimax"], "invalid choice: 'minimax'"),
                           (["--fit-frequencies", "10", "--write-config", str(tmp_path / "x.json")],
                            "the plate config is YAML")):
        bad = _cli("modes", str(plate), *extra)
        assert bad.returncode == 2 and message in bad.stderr and "Traceback" not in bad.stderr, bad.stderr
