"""Thickness laws over the planform: tapered beam, airfoil-section mass and moments, bevels, tables, errors."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
import yaml
from conftest import PLATES, REPO, load_validation, print_table

from vscl_rig.errors import ConfigError
from vscl_rig.model.config import config_yaml, load_plate_config, plate_config_from_dict
from vscl_rig.model.structure.airfoils import (
    NACA65A004_HALF_THICKNESS,
    NACA65A004_X,
    naca4_form,
    naca4_form_moments,
    naca65a_form,
)
from vscl_rig.model.structure.assembly import assemble, build_structural_model
from vscl_rig.model.structure.mesh import build_mesh

RHO = 2700.0


def _plate(corners, mesh, law=None, ply_law=None, nominal_m=0.004, E=70e9, nu=0.3, modes=4, **ply):
    ply_d = dict(material="m", thickness_m=nominal_m, angle_deg=0.0, **ply)
    if ply_law is not None:
        ply_d["thickness_law"] = ply_law
    lam = dict(plies=[ply_d])
    if law is not None:
        lam["thickness_law"] = law
    return dict(name="t", planform=dict(kind="corners", corners_xy_m=corners), mesh=dict(nx=mesh[0], ny=mesh[1]),
                modes=modes, materials=dict(m=dict(E_Pa=E, nu=nu, rho_kg_m3=RHO)), laminate=lam)


def _mass_and_moments(cfg):
    """Mass and first moments from the assembled consistent mass matrix: rigid Z-translation fields 1, X, Y."""
    mesh = build_mesh(cfg.quads(), cfg.mesh.nx, [cfg.mesh.ny])
    M = assemble(cfg, mesh).M
    Mww = M[2::5][:, 2::5]
    one = np.ones(mesh.n_nodes)
    return float(one @ Mww @ one), float(one @ Mww @ mesh.nodes_xy[:, 0]), float(one @ Mww @ mesh.nodes_xy[:, 1])


# ------------------------------------------------------------------ tapered beam
def tapered_cantilever_ritz(L, b, h0, h1, E, rho, n_modes=3, n_basis=14):
    """Bending frequencies [Hz] of a clamped-free Euler-Bernoulli beam of width b whose thickness falls
    linearly from h0 (root) to h1 (tip): Rayleigh-Ritz with w = xi^2 P_k(2 xi - 1) (shifted Legendre),
    K = int E b h^3/12 w'' w'' dy, M = int rho b h w w dy, exact Gauss-Legendre quadrature."""
    from numpy.polynomial import legendre as leg
    from scipy.linalg import eigh

    xg, wg = leg.leggauss(n_basis + 8)
    xi = 0.5 * (xg + 1.0)
    wq = 0.5 * wg * L
    h = h0 + (h1 - h0) * xi
    phi_rows, d2_rows = [], []
    for k in range(n_basis):
        c = np.zeros(k + 1)
        c[k] = 1.0
        p = leg.Legendre(c, domain=[0, 1])
        w = np.polynomial.Polynomial([0, 0, 1]) * p.convert(kind=np.polynomial.Polynomial)
        phi_rows.append(w(xi))
        d2_rows.append(w.deriv(2)(xi) / L**2)
    phi, d2 = np.array(phi_rows), np.array(d2_rows)
    K = (d2 * (E * b * h**3 / 12.0) * wq) @ d2.T
    M = (phi * (rho * b * h) * wq) @ phi.T
    lam = eigh(K, M, eigvals_only=True)[:n_modes]
    return np.sqrt(lam) / (2 * np.pi)


def test_ritz_reference_reproduces_uniform_cantilever():
    # the reference itself: a uniform beam gives (beta L)^2 = 3.5160, 22.0345, 61.6972 (Euler-Bernoulli)
    L, b, h, E = 1.0, 0.04, 0.003, 70e9
    f = tapered_cantilever_ritz(L, b, h, h, E, RHO)
    beta_l2 = np.array([3.516015, 22.034492, 61.697214])
    exact = beta_l2 / (2 * np.pi) * np.sqrt(E * b * h**3 / 12 / (RHO * b * h * L**4))
    np.testing.assert_allclose(f, exact, rtol=1e-6)


def test_linear_taper_strip_against_tapered_beam():
    """A narrow strip, thickness 4 -> 2 mm along the span (tabulated law, bilinear), nu = 0 so that the
    plate's D = E h^3 / 12 is the beam's EI per unit width: first three bending modes."""
    L, b, h0, h1, E = 1.0, 0.04, 0.004, 0.002, 70e9
    ref = tapered_cantilever_ritz(L, b, h0, h1, E, RHO)
    assert np.allclose(ref, tapered_cantilever_ritz(L, b, h0, h1, E, RHO, n_basis=12), rtol=1e-7)
    law = dict(kind="table", s=[0, 1], eta=[0, 1], ratio=[[1.0, 1.0], [0.5, 0.5]])
    rows, errors, fes = [], [], []
    for ny in (10, 20, 40):
        d = _plate([[0, 0], [b, 0], [b, L], [0, L]], (2, ny), law=law, nominal_m=h0, E=E, nu=0.0, modes=6)
        sm = build_structural_model(plate_config_from_dict(d))
        bending = [f for f, c in zip(sm.frequencies_hz, sm.mode_character(), strict=True) if c.startswith("bending")]
        fe = np.array(bending[:3])
        err = 100 * (fe / ref - 1)
        errors.append(np.abs(err).max())
        fes.append(fe)
        rows += [[f"2x{ny}", i + 1, float(r), float(v), float(e)] for i, (r, v, e) in enumerate(zip(ref, fe, err))]
    print_table("linear-taper strip vs tapered Euler-Bernoulli beam (Ritz) [Hz]",
                ["mesh", "mode", "beam", "vscl_rig", "err %"], rows)
    # within 0.1 % on every mesh; the FE converges with the mesh (to the FSDT plate, whose shear and
    # rotary inertia put it about 0.01 % below Euler-Bernoulli at L/h >= 250)
    assert max(errors) < 0.1
    assert np.abs(fes[0] - fes[2]).max() > np.abs(fes[1] - fes[2]).max()


# ------------------------------------------------------------------ airfoil sections
def test_naca4_form_against_its_definition():
    xi = np.linspace(0, 1, 2001)
    f = naca4_form(xi)
    assert abs(xi[np.argmax(f)] - 0.30) < 0.005  # maximum thickness at 30 % chord [Abbott & von Doenhoff]
    assert abs(f.max() - 1.0) < 1e-3
    assert abs(naca4_form(1.0) - 0.021) < 1e-9  # open trailing edge: 2 y_t(1) = 10 tc 0.0021
    assert abs(naca4_form(1.0, closed_trailing_edge=True)) < 1e-9
    m0, m1, _ = naca4_form_moments()
    from scipy.integrate import quad

    assert abs(quad(lambda x: naca4_form(x), 0, 1, points=[1e-6])[0] - m0) < 1e-8
    assert abs(quad(lambda x: x * naca4_form(x), 0, 1)[0] - m1) < 1e-8


def test_naca65a004_table_against_a_second_tabulation():
    # interpolant through the shipped (AGARD R-765) table, and the NACA TN 3047 ordinates of the section
    np.testing.assert_allclose(0.04 * naca65a_form(NACA65A004_X), 2 * NACA65A004_HALF_THICKNESS, atol=1e-12)
    tn = load_validation("naca65a004_tn3047.json")
    x, y = np.array(tn["x_over_c"]), np.array(tn["half_thickness_over_c"])
    ours = 0.02 * naca65a_form(x)
    diff = np.abs(ours - y)
    print_table("NACA 65A004 half thickness / c", ["x/c", "TN 3047", "shipped", "diff"],
                [[float(a), float(b_), float(c), float(d)]
                 for a, b_, c, d in zip(x[::4], y[::4], ours[::4], diff[::4], strict=True)])
    # the two tabulations differ by up to 0.00017 c (0.4 % of the maximum thickness, at the nose)
    assert diff.max() < 2e-4
    xi = np.linspace(0, 1, 4001)
    assert 0.38 < xi[np.argmax(naca65a_form(xi))] < 0.46  # 65A004: maximum thickness near 40 % chord


TRAPEZOID = [[0.0, 0.0], [0.5, 0.0], [0.75, 0.8], [0.45, 0.8]]  # swept, tapered: chord 0.5 -> 0.3


def _trapezoid_integrals(tc, moments):
    """Closed form of int rho h (1, X, Y) dA for h = tc c(y) F(xi), c and X_le linear in y."""
    P = np.polynomial.Polynomial
    L = 0.8
    c = P([0.5, (0.3 - 0.5) / L])
    x_le = P([0.0, 0.45 / L])
    y = P([0, 1])
    m0, m1, _ = moments
    mass = RHO * tc * m0 * (c**2).integ()(L)
    s_x = RHO * tc * (m0 * x_le * c**2 + m1 * c**3).integ()(L)
    s_y = RHO * tc * m0 * (y * c**2).integ()(L)
    return np.array([mass, s_x, s_y])


@pytest.mark.parametrize("where", ["laminate", "ply"])
def test_airfoil_section_plate_mass_and_first_moments(where):
    """NACA 0006 section on a swept tapered plate: mass and first moments against the closed-form integral
    of the 4-digit thickness form, converging with the mesh (the sqrt(xi) nose limits the rate)."""
    law = dict(kind="naca4", thickness_to_chord=0.06)
    exact = _trapezoid_integrals(0.06, naca4_form_moments())
    rows: list[list] = []  # nx, mass, S_x, S_y, max rel err; the last row "exact"
    errs = []
    for n in (4, 8, 16, 32):
        kw = {"law": law} if where == "laminate" else {"ply_law": law}
        cfg = plate_config_from_dict(_plate(TRAPEZOID, (n, 4), **kw))
        got = np.array(_mass_and_moments(cfg))
        err = np.abs(got / exact - 1)
        errs.append(err)
        rows.append([n, *[float(v) for v in got], float(err.max())])
    rows.append(["exact", *[float(v) for v in exact], 0.0])
    print_table(f"NACA 0006 plate ({where} law): mass [kg], S_x, S_y [kg m]",
                ["nx", "mass", "S_x", "S_y", "max rel err"], rows)
    errs = np.array(errs).max(axis=1)
    assert np.all(np.diff(errs) < 0)  # converges with the chordwise mesh
    assert errs[-1] < 2e-4
    assert errs[-2] / errs[-1] > 2.0  # at least first order (sqrt(xi) at the nose: ~2^1.5)


def test_bevelled_plate_mass_closed_form():
    h0, r, fl, ft = 0.004, 0.25, 0.2, 0.1
    law = dict(kind="bevel", leading_fraction=fl, trailing_fraction=ft, edge_ratio=r)
    # 10 chordwise elements put the bevel ends on element edges: the linear ramps are then integrated exactly
    cfg = plate_config_from_dict(_plate(TRAPEZOID, (10, 4), law=law, nominal_m=h0))
    mass, _, _ = _mass_and_moments(cfg)
    area = 0.5 * (0.5 + 0.3) * 0.8
    exact = RHO * area * h0 * (1 - (1 - r) * (fl + ft) / 2)
    assert abs(mass / exact - 1) < 1e-10


def test_tabulated_laws_linear_and_cubic():
    from vscl_rig.model.structure.thickness import law_thickness_m, planform_points

    s = np.linspace(0, 1, 5)
    eta = np.linspace(0, 1, 4)
    S, E = np.meshgrid(s, eta)

    def field(a, b):
        return 1.0 + 0.4 * a**3 - 0.3 * b**2 + 0.1 * a * b

    cfg = plate_config_from_dict(_plate(TRAPEZOID, (4, 4), law=dict(
        kind="table", s=s.tolist(), eta=eta.tolist(), ratio=field(S, E).tolist(), interpolation="cubic")))
    mesh = build_mesh(cfg.quads(), 4, [4])
    rng = np.random.default_rng(1)
    pts = planform_points(mesh, cfg.span_m, rng.random(50), rng.random(50), np.zeros(50, dtype=int))
    h = law_thickness_m(cfg.laminate.thickness_law, pts, 0.004)
    np.testing.assert_allclose(h, 0.004 * field(pts.s, pts.eta), rtol=1e-10)  # cubic splines hold cubics
    assert cfg.laminate.thickness_law is not None
    lin = cfg.laminate.thickness_law.model_copy(update={"interpolation": "linear"})
    h_lin = law_thickness_m(lin, pts, 0.004)
    assert np.abs(h_lin / h - 1).max() > 1e-3  # and bilinear does not (it is only exact at the nodes)


def test_uniform_table_reproduces_uniform_plate_with_patches():
    base = yaml.safe_load((PLATES / "bkwd1.yaml").read_text())
    ref = build_structural_model(plate_config_from_dict(base))
    base["laminate"]["thickness_law"] = dict(kind="table", s=[0, 1], eta=[0, 1], ratio=[[1, 1], [1, 1]])
    got = build_structural_model(plate_config_from_dict(base))
    np.testing.assert_allclose(got.frequencies_hz, ref.frequencies_hz, rtol=1e-9)
    np.testing.assert_allclose(got.modal_actuator_input, ref.modal_actuator_input, rtol=1e-7, atol=1e-12)


def test_angle_reference_line_equals_explicit_angle():
    line = np.degrees(np.arctan2(0.8, (0.45 + 0.5 * 0.3) - 0.25))  # mid-chord line of TRAPEZOID
    d1 = _plate(TRAPEZOID, (6, 6), angle_reference="mid_chord")
    d1["materials"]["m"] = dict(E1_Pa=120e9, E2_Pa=8e9, nu12=0.3, G12_Pa=5e9, G13_Pa=5e9, G23_Pa=3e9,
                                rho_kg_m3=1500.0)
    d2 = yaml.safe_load(yaml.safe_dump(d1))
    d2["laminate"]["plies"][0].update(angle_reference="x", angle_deg=float(line))
    f1 = build_structural_model(plate_config_from_dict(d1)).frequencies_hz
    f2 = build_structural_model(plate_config_from_dict(d2)).frequencies_hz
    np.testing.assert_allclose(f1, f2, rtol=1e-9)
    d3 = yaml.safe_load(yaml.safe_dump(d1))
    d3["laminate"]["plies"][0]["angle_deg"] = float(line)  # 2 x the line angle is another laminate
    f3 = build_structural_model(plate_config_from_dict(d3)).frequencies_hz
    assert np.abs(f3 / f1 - 1).max() > 0.01


# ------------------------------------------------------------------ errors
def _write(tmp_path, data):
    path = tmp_path / "plate.yaml"
    path.write_text(yaml.safe_dump(data))
    return str(path)


BAD_LAWS = {
    "zero table value": (dict(kind="table", s=[0, 1], eta=[0, 1], ratio=[[1, 0.0], [1, 1]]),
                         ["laminate.thickness_law", "ratio[0][1] = 0.0"]),
    "zero bevel edge": (dict(kind="bevel", leading_fraction=0.2, edge_ratio=0.0),
                        ["laminate.thickness_law.edge_ratio", "0.0"]),
    "bevels overlap": (dict(kind="bevel", leading_fraction=0.6, trailing_fraction=0.5, edge_ratio=0.5),
                       ["laminate.thickness_law", "1.1"]),
    "negative t/c": (dict(kind="naca4", thickness_to_chord=-0.04), ["thickness_to_chord", "-0.04"]),
    "unknown kind": (dict(kind="naca6", thickness_to_chord=0.04), ["laminate.thickness_law", "naca6"]),
}


@pytest.mark.parametrize("case", list(BAD_LAWS))
def test_bad_thickness_law_in_config(tmp_path, case):
    law, needles = BAD_LAWS[case]
    path = _write(tmp_path, _plate(TRAPEZOID, (4, 4), law=law))
    with pytest.raises(ConfigError) as info:
        load_plate_config(path)
    message = str(info.value)
    assert "\n" not in message and path in message
    for needle in needles:
        assert needle in message, message


def test_negative_thickness_on_the_mesh_names_field_and_location(tmp_path):
    # positive table values whose cubic interpolant dips below zero mid-chord (-0.11 x nominal at s = 0.5)
    law = dict(kind="table", s=[0, 1 / 3, 2 / 3, 1], eta=[0, 1 / 3, 2 / 3, 1], interpolation="cubic",
               ratio=[[1, 0.01, 0.01, 1]] * 4)
    d = _plate(TRAPEZOID, (4, 4), ply_law=law)
    cfg = plate_config_from_dict(d)
    with pytest.raises(ConfigError) as info:
        build_structural_model(cfg)
    message = str(info.value)
    assert "laminate.plies.0.thickness_law" in message and "element" in message and "X =" in message, message
    path = _write(tmp_path, d)
    proc = subprocess.run([sys.executable, "-m", "vscl_rig.cli", "modes", path], capture_output=True, text=True,
                          cwd=REPO, timeout=120)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip() and "building" not in ln]
    assert len(lines) == 1 and "thickness_law" in lines[0], proc.stderr
    # a floor makes the same law usable
    d["laminate"]["plies"][0]["thickness_law"]["min_thickness_m"] = 1e-4
    assert build_structural_model(plate_config_from_dict(d)).frequencies_hz[0] > 0


def test_variable_stiffness_ply_needs_x_reference(tmp_path):
    d = _plate(TRAPEZOID, (4, 4))
    d["laminate"]["plies"][0].update(angle_deg=None, T0_deg=30.0, T1_deg=45.0, angle_reference="mid_chord")
    del d["laminate"]["plies"][0]["angle_deg"]
    with pytest.raises(ConfigError, match="angle_reference"):
        load_plate_config(_write(tmp_path, d))


# ------------------------------------------------------------------ config round trip, plot
def test_thickness_law_survives_the_model_file_config_round_trip():
    cfg = load_plate_config(PLATES / "agard445_weakened.yaml")
    again = plate_config_from_dict(yaml.safe_load(config_yaml(cfg)))
    assert again == cfg and again.laminate.thickness_law is not None
    assert again.laminate.thickness_law.kind == "naca65a"


def test_modes_plot_writes_the_thickness_field(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "vscl_rig.cli", "modes", str(PLATES / "agard445_weakened.yaml"),
                           "--mesh", "6x6", "--plot", str(tmp_path), "--json"], capture_output=True, text=True,
                          cwd=REPO, timeout=300)
    assert proc.returncode == 0, proc.stderr
    import json

    plots = json.loads(proc.stdout)["plots"]
    assert (tmp_path / "thickness.png").stat().st_size > 5000 and plots["thickness"].endswith("thickness.png")


def test_cranked_planform_with_bevel_and_reference_line():
    """Two stacked segments (a crank at mid-span): the bevel follows each segment's own chord, the
    material axis each segment's own quarter-chord line."""
    seg1 = [[0.0, 0.0], [0.5, 0.0], [0.6, 0.4], [0.2, 0.4]]
    seg2 = [[0.2, 0.4], [0.6, 0.4], [0.75, 0.8], [0.45, 0.8]]
    h0, r, fl, ft = 0.004, 0.5, 0.2, 0.2
    d = _plate(seg1, (10, 4), law=dict(kind="bevel", leading_fraction=fl, trailing_fraction=ft, edge_ratio=r),
               nominal_m=h0, angle_reference="quarter_chord")
    d["planform"] = dict(kind="cranked", segments=[dict(corners_xy_m=seg1), dict(corners_xy_m=seg2)])
    cfg = plate_config_from_dict(d)
    mesh = build_mesh(cfg.quads(), 10, [4, 4])
    M = assemble(cfg, mesh).M
    one = np.ones(mesh.n_nodes)
    mass = float(one @ M[2::5][:, 2::5] @ one)
    area = 0.5 * (0.5 + 0.4) * 0.4 + 0.5 * (0.4 + 0.3) * 0.4
    assert abs(mass / (RHO * area * h0 * (1 - (1 - r) * (fl + ft) / 2)) - 1) < 1e-10
    from vscl_rig.model.structure.thickness import reference_line_angle_rad

    angles = np.degrees(reference_line_angle_rad(cfg, np.array([0, 1]), "quarter_chord"))
    # quarter-chord points: (0.125, 0) -> (0.3, 0.4) and (0.3, 0.4) -> (0.525, 0.8)
    np.testing.assert_allclose(angles, np.degrees(np.arctan2([0.4, 0.4], [0.175, 0.225])))
    assert build_structural_model(cfg).frequencies_hz[0] > 0
