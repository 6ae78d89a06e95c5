"""The compiled influence-matrix kernel (vscl_rig.model.aero.dlm_fast) against panelaero itself.

Reference: panelaero's own ``VLM.calc_Ajj`` and ``DLM.calc_Ajj`` on the same (scaled) grids. The fast
kernel evaluates the same formulas in another order, so the matrices must agree to round-off. The
measure is ``max |A_fast - A_panelaero| / max |A_panelaero|`` per matrix, for the steady VLM matrix
and separately for the unsteady DLM increment (which is small at low k, so comparing only the sum
would hide errors in it). Bound 1e-10: observed values are 1e-16 (VLM) to 1e-13 (DLM); the DLM sums
an alternating exponential series with coefficients up to 645 and takes second differences across
the box span, which costs three to four digits, so 1e-10 leaves a margin and still catches any wrong
term (a wrong term is of relative size 1e-3 or more).
"""

from __future__ import annotations

import copy
import json
import os
import subprocess
import sys

import numpy as np
import pytest
from conftest import PLATES, REPO, print_table
from panelaero import DLM, VLM

from vscl_rig.errors import ConfigError
from vscl_rig.model.aero import dlm_fast
from vscl_rig.model.aero.dlm import (
    _combined_grid,
    _reduce_image,
    build_aero_grid,
    normalwash_matrices,
    steady_normalwash_matrix,
)
from vscl_rig.model.aero.gaf import compute_gaf, default_k_list, write_atomic_npz
from vscl_rig.model.config import load_plate_config, plate_config_from_dict

pytestmark = pytest.mark.skipif(not dlm_fast.available(), reason="numba is not installed")

TOL = 1e-10
K_MAX = float(default_k_list()[-1])  # the largest k of the default list
HA145E = REPO / "scripts" / "bench_plates" / "ha145e_type.yaml"


def _cranked():
    data = load_plate_config(PLATES / "swept30_bkwd.yaml").model_dump(mode="json")
    data["planform"] = {"kind": "cranked", "segments": [
        {"corners_xy_m": [[0.0, 0.0], [0.4, 0.0], [0.45, 0.3], [0.1, 0.3]]},
        {"corners_xy_m": [[0.1, 0.3], [0.45, 0.3], [0.55, 0.5], [0.3, 0.5]]},
    ]}
    data["aero"]["reference_chord_m"] = 0.4
    return plate_config_from_dict(data)


def _grids(quick: bool):
    """(label, config, boxes): the planforms the test suite uses, at small box counts."""
    grids = [("swept30_bkwd", load_plate_config(PLATES / "swept30_bkwd.yaml"), (6, 8)),
             ("bkwd1 (tapered)", load_plate_config(PLATES / "bkwd1.yaml"), (5, 9))]
    if not quick:
        grids += [("swept30_frwd", load_plate_config(PLATES / "swept30_frwd.yaml"), (6, 8)),
                  ("frwd2", load_plate_config(PLATES / "frwd2.yaml"), (4, 10)),
                  ("cranked", _cranked(), (5, 10)),
                  ("ha145e_type", load_plate_config(HA145E), (4, 8))]
    return grids


def _rel(a, b) -> float:
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


def _panelaero_full(grid, mach, k_red, method):
    """panelaero's steady Ajj and unsteady increment on the (real + image) grid, unreduced."""
    combined = _combined_grid(grid)
    steady = VLM.calc_Ajj(aerogrid=copy.deepcopy(combined), Ma=mach)[0]
    inc = DLM.calc_Ajj(aerogrid=copy.deepcopy(combined), Ma=mach, k=2.0 * k_red, method=method) if k_red > 0 \
        else np.zeros_like(steady)
    return steady, inc


def _check(grids, machs, ks, methods):
    rows, worst = [], 0.0
    for label, config, boxes in grids:
        for image in (False, True):
            grid = build_aero_grid(config, boxes=boxes, wall_image=image)
            for mach in machs:
                steady_fast = steady_normalwash_matrix(grid, mach, full=True, kernel="fast")
                for method in methods:
                    fast = [a.copy() for a in normalwash_matrices(grid, mach, ks, method=method, kernel="fast")]
                    fast_full = [a.copy() for a in normalwash_matrices(grid, mach, ks, method=method, kernel="fast",
                                                                       full=True)]
                    for k_red, a_fast, a_full in zip(ks, fast, fast_full, strict=True):
                        steady, inc = _panelaero_full(grid, mach, k_red, method)
                        ref = _reduce_image(grid, steady + inc)
                        e_full = _rel(a_full, steady + inc)
                        e_red = _rel(a_fast, ref)
                        e_steady = _rel(steady_fast, steady)
                        e_inc = _rel(a_full - steady_fast, inc) if k_red > 0 else 0.0
                        worst = max(worst, e_full, e_red, e_steady, e_inc)
                        rows.append([label, f"{grid.n_boxes}{'+img' if image else ''}", mach, method, k_red,
                                     f"{e_steady:.1e}", f"{e_inc:.1e}", f"{e_red:.1e}"])
                        assert max(e_full, e_red, e_steady, e_inc) <= TOL, rows[-1]
    print_table("fast kernel vs panelaero: max |difference| / max |panelaero|",
                ["grid", "boxes", "Mach", "method", "k", "VLM rel", "DLM inc rel", "reduced Ajj rel"], rows)
    return worst


def test_fast_kernel_reproduces_panelaero_aics():
    """Two planforms, Mach 0 / 0.5 / 0.8, k = 0 .. the default list's largest, with and without wall image."""
    worst = _check(_grids(quick=True), (0.0, 0.5, 0.8), [0.0, 0.01, 0.3, 1.5, K_MAX], ("parabolic",))
    print(f"largest relative difference: {worst:.2e}")


@pytest.mark.slow
def test_fast_kernel_reproduces_panelaero_aics_every_grid():
    """Every planform of the suite (incl. cranked and the wall-image benchmark plate), both DLM methods."""
    ks = [0.0, 0.01, 0.05, 0.3, 1.0, 2.5, K_MAX]
    worst = _check(_grids(quick=False), (0.0, 0.3, 0.5, 0.8), ks, ("parabolic", "quartic"))
    print(f"largest relative difference: {worst:.2e}")


def test_inline_sincos_matches_numpy():
    """The kernel's own sine and cosine (no library call, so loops over k vectorise) against numpy's, on
    the arguments the kernel meets (k r with k <= 2 k_max in grid units, r up to a few hundred chords) and
    beyond; 4e-16 absolute is two ulp of 1."""
    rng = np.random.default_rng(1)
    x = np.concatenate([np.linspace(-400.0, 400.0, 40001), rng.uniform(-dlm_fast.SINCOS_MAX_ARGUMENT,
                                                                        dlm_fast.SINCOS_MAX_ARGUMENT, 20000),
                        np.arange(-64, 65) * np.pi / 2])  # the quadrant boundaries
    got = np.array([dlm_fast._sincos(v) for v in x])
    assert np.max(np.abs(got[:, 0] - np.sin(x))) <= 4e-16
    assert np.max(np.abs(got[:, 1] - np.cos(x))) <= 4e-16


def test_chunking_over_k_does_not_change_the_matrices():
    grid = build_aero_grid(load_plate_config(PLATES / "bkwd1.yaml"), boxes=(4, 6), wall_image=True)
    ks = default_k_list(4.0)
    one = np.array([a.copy() for a in normalwash_matrices(grid, 0.5, ks, kernel="fast")])
    per_k_bytes = grid.n_boxes**2 * 16
    chunked = np.array([a.copy() for a in normalwash_matrices(grid, 0.5, ks, kernel="fast",
                                                              chunk_bytes=3 * per_k_bytes)])
    assert np.array_equal(one, chunked)


def test_steady_matrix_and_lift_slope_agree():
    grid = build_aero_grid(load_plate_config(PLATES / "swept30_bkwd.yaml"), boxes=(8, 8), wall_image=True)
    a = steady_normalwash_matrix(grid, 0.5, kernel="fast")
    b = steady_normalwash_matrix(grid, 0.5, kernel="panelaero")
    assert _rel(a, b) <= 1e-14


@pytest.fixture(scope="module")
def swept30_model():
    from vscl_rig.model.structure.assembly import build_structural_model

    return build_structural_model(load_plate_config(PLATES / "swept30_bkwd.yaml"), n_modes=4)


def test_qhh_and_flutter_speed_agree_on_the_source_configuration(swept30_model, tmp_path, monkeypatch):
    """The source's configuration (10x10 boxes, Mach 0.5): Qhh tables and the crossing speeds of both."""
    from vscl_rig.model.aeroelastic.flutter import flutter_analysis

    monkeypatch.setenv("VSCL_RIG_CACHE", str(tmp_path))
    config = swept30_model.config
    speeds = np.arange(150.0, 231.0, 5.0)
    res = {kernel: flutter_analysis(config, speeds, structural_model=swept30_model, kernel=kernel, use_cache=False)
           for kernel in ("panelaero", "fast")}
    q_fast, q_pa = res["fast"].gaf.qhh, res["panelaero"].gaf.qhh
    err = _rel(q_fast, q_pa)
    v: dict[str, float] = {}  # kernel -> flutter speed
    for kernel, r in res.items():
        crossing = r.result.first("flutter")
        assert crossing is not None, f"{kernel} kernel: no flutter crossing"
        v[kernel] = crossing.speed_m_s
    print_table("source configuration, both kernels", ["quantity", "panelaero", "fast"],
                [["flutter speed [m/s]", v["panelaero"], v["fast"]], ["Qhh rel. difference", "", f"{err:.1e}"]])
    # Qhh = Phi^T A Ajj^-1 w: the AICs' round-off times the condition number of Ajj (~1e2)
    assert err <= 1e-10
    assert v["fast"] == pytest.approx(v["panelaero"], abs=1e-6)


def test_cache_entry_is_shared_between_kernels(swept30_model, tmp_path, monkeypatch):
    """The evaluator is not in the cache key (same matrices to round-off); the entry says who made it."""
    monkeypatch.setenv("VSCL_RIG_CACHE", str(tmp_path))
    ks = [0.0, 0.1, 0.4]
    first = compute_gaf(swept30_model, ks, boxes=(4, 4), kernel="panelaero")
    second = compute_gaf(swept30_model, ks, boxes=(4, 4), kernel="fast")
    assert not first.from_cache and second.from_cache
    assert second.kernel == "panelaero" and second.cache_key == first.cache_key
    fresh = compute_gaf(swept30_model, ks, boxes=(4, 4), kernel="fast", use_cache=False)
    assert _rel(fresh.qhh, first.qhh) <= 1e-10
    # the DLM method changes the matrices: its own entry
    quartic = compute_gaf(swept30_model, ks, boxes=(4, 4), method="quartic")
    assert not quartic.from_cache and quartic.cache_key != first.cache_key
    assert not list((tmp_path / "gaf").glob("*.tmp*"))  # no temporary file left behind


_WRITER = """
import sys, numpy as np
from pathlib import Path
from vscl_rig.model.aero.gaf import write_atomic_npz
path = Path(sys.argv[1]); value = float(sys.argv[2])
for _ in range(40):
    write_atomic_npz(path, qhh=np.full((200, 200), value))
"""


def test_concurrent_writers_never_expose_a_partial_entry(tmp_path):
    """Two processes rewrite one entry while this one reads it: every read is a complete array."""
    path = tmp_path / "gaf" / "entry.npz"
    write_atomic_npz(path, qhh=np.full((200, 200), 1.0))
    env = dict(os.environ, PYTHONPATH=str(REPO))
    procs = [subprocess.Popen([sys.executable, "-c", _WRITER, str(path), str(v)], env=env) for v in (2.0, 3.0)]
    reads = 0
    try:
        while any(p.poll() is None for p in procs):
            with np.load(path) as data:
                q = data["qhh"]
            assert q.shape == (200, 200) and np.unique(q).size == 1 and q[0, 0] in (1.0, 2.0, 3.0)
            reads += 1
    finally:
        for p in procs:
            p.wait(timeout=60)
    assert all(p.returncode == 0 for p in procs) and reads > 0
    assert not list(path.parent.glob("*.tmp*"))


def test_config_kernel_field_and_bad_values(tmp_path):
    data = load_plate_config(PLATES / "swept30_bkwd.yaml").model_dump(mode="json")
    assert plate_config_from_dict(data).aero.kernel == "fast"
    data["aero"]["kernel"] = "panelaero"
    assert plate_config_from_dict(data).aero.kernel == "panelaero"
    data["aero"]["kernel"] = "numpy"
    with pytest.raises(ConfigError, match="kernel"):
        plate_config_from_dict(data)
    data["aero"]["kernel"] = "fast"
    data["aero"]["boxes_auto_tolerance"] = 0.0
    with pytest.raises(ConfigError, match="boxes_auto_tolerance"):
        plate_config_from_dict(data)


@pytest.mark.parametrize("args, needle", [
    (["--kernel", "numpy"], "--kernel"),
    (["--boxes", "autox"], "--boxes"),
    (["--boxes", "auto", "--tolerance", "0"], "--tolerance"),
])
def test_cli_bad_kernel_and_boxes_arguments(args, needle, tmp_path):
    env = dict(os.environ, VSCL_RIG_CACHE=str(tmp_path))
    proc = subprocess.run([sys.executable, "-m", "vscl_rig.cli", "flutter", str(PLATES / "bkwd1.yaml"), *args],
                          capture_output=True, text=True, env=env, cwd=REPO, timeout=300)
    assert proc.returncode == 2
    assert needle in proc.stderr and "Traceback" not in proc.stderr


def test_cli_flutter_reports_kernel(tmp_path):
    env = dict(os.environ, VSCL_RIG_CACHE=str(tmp_path))
    proc = subprocess.run([sys.executable, "-m", "vscl_rig.cli", "flutter", str(PLATES / "swept30_bkwd.yaml"),
                           "--boxes", "4x4", "--speeds", "150:250:10", "--kernel", "panelaero", "--json"],
                          capture_output=True, text=True, env=env, cwd=REPO, timeout=300)
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert out["kernel"] == "panelaero" and out["dlm_method"] == "parabolic" and out["boxes"] == [4, 4]
