"""p-k solver properties (vscl_rig.model.aeroelastic.flutter): frozen-k agreement, tracking, real roots, crossings,
structural damping, bad input, CLI."""

from __future__ import annotations

import json
import subprocess
import sys
import warnings

import numpy as np
import pytest
from conftest import PLATES, REPO

from vscl_rig.errors import InputError, ModelError
from vscl_rig.model.aero.gaf import ExtrapolationWarning, GafTable, compute_gaf, default_k_list
from vscl_rig.model.aeroelastic.flutter import (
    PkSolver,
    frozen_k_state_matrix,
    mac,
    pk_sweep,
    static_divergence_speed,
)
from vscl_rig.model.config import load_plate_config
from vscl_rig.model.structure.assembly import build_structural_model

RHO = 1.225
SPEEDS = np.arange(50.0, 301.0, 10.0)


@pytest.fixture(scope="module", autouse=True)
def _cache(fresh_gaf_cache):
    """Every test module here computes its AICs itself (a cold cache of its own)."""


def _coarse(name):
    model = build_structural_model(load_plate_config(PLATES / f"swept30_{name}.yaml"), n_modes=4, mesh=(6, 12))
    gaf = compute_gaf(model, default_k_list(5.0), boxes=(8, 8))
    return model, gaf


@pytest.fixture(scope="module")
def bkwd():
    model, gaf = _coarse("bkwd")
    return model, gaf, pk_sweep(model.modal_stiffness, gaf, SPEEDS, RHO)


@pytest.fixture(scope="module")
def frwd():
    model, gaf = _coarse("frwd")
    return model, gaf, pk_sweep(model.modal_stiffness, gaf, SPEEDS, RHO)


def test_pk_root_is_an_eigenvalue_of_the_frozen_k_matrix(bkwd):
    """docs/spec.md eq. (26): the frozen-k model at the p-k (V, k) reproduces the tracked p-k eigenvalue.
    Cross-check with a state matrix assembled here from Qhh(k), independent of the solver."""
    model, gaf, result = bkwd
    n = model.n_modes
    for j in (0, 10, 20):
        V = result.speeds_m_s[j]
        for i in range(n):
            k, p = result.k[i, j], result.p[i, j]
            if k == 0:
                continue
            q = gaf.at(k)
            lower = np.hstack([-(model.modal_stiffness - 0.5 * RHO * V**2 * q.real),
                               (RHO * V * gaf.reference_chord_m / (4 * k)) * q.imag])
            A_here = np.vstack([np.hstack([np.zeros((n, n)), np.eye(n)]), lower])
            A_shared = frozen_k_state_matrix(model.modal_stiffness, q, V, k, RHO, gaf.reference_chord_m)
            assert np.allclose(A_here, A_shared)
            eig = np.linalg.eigvals(A_here)
            assert np.min(np.abs(eig - p)) < 1e-8 * abs(p)
            # and the k of that eigenvalue is the k it was computed at (p-k consistency)
            assert p.imag * gaf.reference_chord_m / (2 * V) == pytest.approx(k, rel=1e-6, abs=1e-9)


def test_converged_and_no_root_picked_twice(bkwd, frwd):
    for _, _, result in (bkwd, frwd):
        assert result.converged.all()
        for j in range(result.speeds_m_s.size):
            p = result.p[:, j]
            # distinct roots (their k differ) and distinct eigenvectors
            assert np.min(np.abs(p[:, None] - p[None, :]) + np.eye(p.size) * 1e9) > 1e-6 * np.abs(p).max()


def test_tracking_is_continuous(bkwd):
    """Neighbouring speeds: each mode's eigenvector stays close (MAC) and its frequency moves smoothly."""
    _, _, result = bkwd
    for i in range(result.n_modes):
        macs = [mac(result.eigenvectors[i, j], result.eigenvectors[i, j + 1])
                for j in range(result.speeds_m_s.size - 1)]
        assert min(macs) > 0.8, f"mode {i + 1}"
        assert np.max(np.abs(np.diff(result.f_hz[i]))) < 0.1 * result.f_hz[i].max()


def test_all_modes_damped_at_low_speed(bkwd, frwd):
    for _, _, result in (bkwd, frwd):
        assert np.all(result.g[:, 0] < 0) and np.all(result.p[:, 0].real < 0)


def test_backward_flutter_crossing_refined_and_grid_independent(bkwd):
    model, gaf, result = bkwd
    flutter = result.first("flutter")
    assert flutter is not None and flutter.mode == 2 and flutter.refined
    lo, hi = flutter.bracket_m_s
    assert lo < flutter.speed_m_s < hi and hi - lo == 10.0
    # at the refined speed the tracked root is neutral
    coarse = pk_sweep(model.modal_stiffness, gaf, np.arange(50.0, 301.0, 25.0), RHO)
    fine = pk_sweep(model.modal_stiffness, gaf, np.arange(50.0, 301.0, 2.0), RHO)
    for other in (coarse, fine):
        c = other.first("flutter")
        assert c is not None, "no flutter crossing on the other grid"
        assert c.mode == 2
        assert c.speed_m_s == pytest.approx(flutter.speed_m_s, abs=0.05)
        assert c.frequency_hz == pytest.approx(flutter.frequency_hz, abs=0.01)
    # the grid-interpolated estimate of the coarse sweep is worse than the bisection
    coarse_flutter = coarse.first("flutter")
    assert coarse_flutter is not None
    assert abs(coarse_flutter.speed_interpolated_m_s - flutter.speed_m_s) > 0.05


def test_forward_divergence_is_a_real_root_and_matches_static_divergence(frwd):
    model, gaf, result = frwd
    div = result.first("divergence")
    assert div is not None and div.mode == 1 and div.frequency_hz == 0.0 and div.k == 0.0
    after = result.speeds_m_s > div.bracket_m_s[1]
    assert np.all(result.p[0, after].imag == 0.0) and np.all(result.p[0, after].real > 0)
    assert np.all(result.k[0, after] == 0.0)
    # independent of the tracking: det(Lambda - q QR(0)) = 0
    v_static = static_divergence_speed(model.modal_stiffness, gaf, RHO)
    assert div.speed_m_s == pytest.approx(v_static, rel=1e-5)
    assert result.first("flutter") is None


def test_structural_damping_stabilises(bkwd):
    model, gaf, result = bkwd
    damped = pk_sweep(model.modal_stiffness, gaf, SPEEDS, RHO, damping_g=0.03)
    undamped_flutter, damped_flutter = result.first("flutter"), damped.first("flutter")
    assert undamped_flutter is not None and damped_flutter is not None, "no flutter crossing"
    v0, v1 = undamped_flutter.speed_m_s, damped_flutter.speed_m_s
    assert v1 > v0
    # in (almost) no air the damping of each mode is g (equivalent viscous 2 zeta = g at omega_i)
    tiny = pk_sweep(model.modal_stiffness, gaf, [300.0], 1e-9, damping_g=[0.01, 0.02, 0.03, 0.04])
    assert np.allclose(-tiny.g[:, 0], [0.01, 0.02, 0.03, 0.04], rtol=1e-3)


def test_bad_inputs(bkwd):
    model, gaf, _ = bkwd
    lam = model.modal_stiffness
    with pytest.raises(InputError, match="V = 0.0"):
        pk_sweep(lam, gaf, [0.0, 100.0], RHO)
    with pytest.raises(InputError, match="V = -50.0"):
        pk_sweep(lam, gaf, [-50.0], RHO)
    with pytest.raises(InputError, match="airspeed list is empty"):
        pk_sweep(lam, gaf, [], RHO)
    with pytest.raises(InputError, match="air density"):
        pk_sweep(lam, gaf, SPEEDS, 0.0)
    with pytest.raises(InputError, match="damping"):
        pk_sweep(lam, gaf, SPEEDS, RHO, damping_g=-0.1)


def test_k_range_not_covered(bkwd):
    model, gaf, _ = bkwd
    # a table that stops at k = 0.8: mode 2 at 50 m/s needs k ~ 1.2 (> 25 % beyond): refused
    short = GafTable(k=gaf.k[gaf.k <= 0.8], qhh=gaf.qhh[gaf.k <= 0.8], mach=gaf.mach,
                     reference_chord_m=gaf.reference_chord_m)
    with pytest.raises(ModelError, match=r"k = .* outside the tabulated range .* extend the k list"):
        pk_sweep(model.modal_stiffness[:2, :2], short, [50.0], RHO)
    # slightly beyond (mode 2 at 65 m/s, k ~ 0.92 > 0.8): extrapolated with one warning
    with pytest.warns(ExtrapolationWarning, match="extrapolated"):
        pk_sweep(model.modal_stiffness[:2, :2], short, [65.0, 100.0], RHO)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        pk_sweep(model.modal_stiffness, gaf, [100.0], RHO)  # covered: silent


def test_frozen_k_needs_the_limit_at_k0(bkwd):
    model, gaf, _ = bkwd
    with pytest.raises(ModelError, match="k = 0"):
        frozen_k_state_matrix(model.modal_stiffness, gaf.at(0.0), 100.0, 0.0, RHO, 0.3)
    solver = PkSolver(model.modal_stiffness, gaf, RHO)
    A0 = solver.state_matrix(100.0, 0.0)
    A_small = solver.state_matrix(100.0, 1e-6)
    assert np.allclose(A0, A_small, rtol=1e-4, atol=1e-6 * np.abs(A0).max())


def test_cli_json(tmp_path):
    env = {"VSCL_RIG_CACHE": str(tmp_path / "cache"), "MPLBACKEND": "Agg", "PATH": ""}
    cmd = [sys.executable, "-m", "vscl_rig.cli", "flutter", str(PLATES / "swept30_bkwd.yaml"),
           "--speeds", "150:220:10", "--boxes", "6x6", "--json", "--plot", str(tmp_path / "plots"),
           "--out", str(tmp_path / "out")]
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=REPO, timeout=300)
    assert proc.returncode == 0, proc.stderr
    data = json.loads(proc.stdout)
    assert data["crossings"] and {"type", "mode", "speed_m_s", "frequency_hz", "k", "bracket_m_s"} <= set(
        data["crossings"][0])
    c = data["crossings"][0]
    assert c["type"] == "flutter" and c["mode"] == 2 and c["bracket_m_s"][0] < c["speed_m_s"] < c["bracket_m_s"][1]
    assert set(data["table"]) == {"mode1", "mode2", "mode3", "mode4"}
    assert set(data["table"]["mode1"][0]) == {"V_m_s", "k", "g", "f_hz", "re_p", "im_p"}
    assert len(data["table"]["mode2"]) == 8
    for name in ("vg.png", "vf.png", "flutter_mode2_1.png"):
        assert (tmp_path / "plots" / name).stat().st_size > 1000
    assert (tmp_path / "out" / "vgf_mode2.csv").read_text().startswith("V_m_s,k,g,f_hz,re_p,im_p")
    # bad input: one line on stderr, exit code 2
    bad = subprocess.run(cmd[:5] + ["--speeds", "0:100:10", "--json"], capture_output=True, text=True, env=env,
                         cwd=REPO, timeout=120)
    assert bad.returncode == 2 and "V = 0.0" in bad.stderr and len(bad.stderr.strip().splitlines()) == 1
    bad = subprocess.run(cmd[:5] + ["--mach", "1.2"], capture_output=True, text=True, env=env, cwd=REPO,
                         timeout=120)
    assert bad.returncode == 2 and "Mach" in bad.stderr
