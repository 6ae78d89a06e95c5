"""Generalised aerodynamic forces Qhh(k), their interpolation in k, and the Roger rational fit.

Equations: docs/spec.md eqs. (21)-(22) and (27).

Definitions (docs/spec.md eqs. (20)-(22)). For harmonic modal motion ``q exp(i omega t)`` at airspeed V the
aerodynamic modal force is ``(rho V^2 / 2) Qhh(k) q`` with ``k = omega c_ref / (2 V)``. On the DLM boxes::

    w_j(k)  = -(dPhi/dX|_j + i (2 k / c_ref) Phi|_j)          normal-wash per mode   (nb, n)
    cp(k)   = -Ajj(k)^-1 w_j(k)                                 lifting pressure       (nb, n)
    Qhh(k)  = Phi|_l^T diag(area) cp(k)                         (n, n) complex, m^2 x (mode units)^2

Interpolation in k: a cubic spline (scipy ``CubicSpline``, not-a-knot) through the tabulated values,
separately on the real and imaginary parts of every entry. Outside the table it is continued linearly
(value and slope of the spline at the end), with an :class:`ExtrapolationWarning`; more than
``max_extrapolation`` (relative to the table's k range) outside is refused with :class:`ModelError`.

Caches, under ``$VSCL_RIG_CACHE`` (default ``~/.cache/vscl_rig``), two levels:

- ``aic/<key>/k<k>.npy``: the normal-wash matrices Ajj(k) (the DLM cost), keyed by what they depend
  on only: box geometry, c_ref, wall image, Mach, kernel, code version, and the k value. A new laminate,
  patch layout or mesh on the same planform reuses them (:func:`aic_matrices`).
- ``gaf/<key>.npz``: the Qhh(k) table, keyed by the above plus the mode shapes on the boxes and the k
  list, so an identical structure skips even the projection.

"kernel" in both keys is panelaero's DLM method (parabolic or quartic), which changes the matrices. The
evaluator (``kernel`` argument: ``fast`` or ``panelaero``) is deliberately not part of either key: both
give the same matrices to round-off (``test/test_aero_fast.py``: 1e-13 relative), so either serves the
other's entries; a Qhh entry records which one computed it. Entries are written to a uniquely named
temporary file and renamed into place, so concurrent processes never read a partial file.

The k list (:func:`default_k_list`) lies on a fixed lattice, so plates whose frequencies differ share
the AICs of every k they have in common.

Roger fit (docs/spec.md eq. (27), [Roger 1977]; layout of :mod:`vscl_rig.model.aeroelastic.plant`),
with ``s_bar = i k``::

    Qhh(i k) ~ A0 + A1 (i k) + A2 (i k)^2 + sum_j A_{j+3} (i k) / (i k + b_j)
"""

from __future__ import annotations

import hashlib
import os
import threading
import time
import uuid
import warnings
from collections import deque
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scipy.interpolate import CubicSpline
from threadpoolctl import threadpool_info, threadpool_limits

from vscl_rig.errors import InputError, ModelError
from vscl_rig.model.aero.dlm import AeroGrid, AeroInput, build_aero_grid, normalwash_matrices
from vscl_rig.model.aero.spline import ModalSpline, spline_structural_model
from vscl_rig.model.structure.assembly import StructuralModel
from vscl_rig.model.structure.modal_data import ModalData

GAF_CACHE_VERSION = "gaf-1"
AIC_CACHE_VERSION = "aic-1"
# AIC sets larger than this (nk x nb^2 x 16 bytes: 30x30 boxes with 33 k is 0.43 GB) are not written to the
# AIC cache (their Qhh table still is): fine meshes of a convergence study would fill the disk.
AIC_CACHE_MAX_BYTES = int(float(os.environ.get("VSCL_RIG_AIC_CACHE_MAX_MB", "1024")) * 2**20)


class ExtrapolationWarning(UserWarning):
    """Qhh was needed outside its tabulated reduced-frequency range."""


def cache_dir() -> Path:
    """Root of the on-disk cache: ``$VSCL_RIG_CACHE`` or ``~/.cache/vscl_rig``."""
    root = os.environ.get("VSCL_RIG_CACHE")
    return Path(root) if root else Path.home() / ".cache" / "vscl_rig"


def check_k_list(k_list) -> np.ndarray:
    """Validate a reduced-frequency list: non-empty, finite, >= 0; returned sorted and unique."""
    k = np.asarray(k_list, dtype=float).ravel()
    if k.size == 0:
        raise InputError("the reduced-frequency list is empty (give at least two values k >= 0)")
    bad = k[~np.isfinite(k) | (k < 0)]
    if bad.size:
        raise InputError(f"reduced frequencies must be finite and >= 0, got k = {float(bad[0])!r}")
    return np.unique(k)


def default_k_list(k_max: float = 4.0, n_geometric: int = 12, high_step: float = 0.3) -> np.ndarray:
    """k = 0; ``n_geometric`` values geometrically spaced in [0.01, 0.5); uniform steps <= ``high_step``
    from 0.5 to ``k_max`` (Qhh grows like k^2 there, so geometric spacing would be too coarse).
    Values rounded to 12 decimals, so equal lists from different calls are equal to the bit."""
    if not np.isfinite(k_max) or k_max <= 0.5:
        raise InputError(f"k_max must be > 0.5, got {k_max!r}")
    low = np.geomspace(0.01, 0.5, n_geometric + 1)[:-1]
    high = np.linspace(0.5, k_max, int(np.ceil((k_max - 0.5) / high_step - 1e-9)) + 1)
    return np.round(np.concatenate([[0.0], low, high]), 12)


def k_list_for(frequencies_hz, speeds_m_s, reference_chord_m: float, margin: float = 1.5,
               high_step: float = 0.3) -> np.ndarray:
    """A k list covering every mode at every speed: k_max = margin * omega_max c_ref / (2 V_min), rounded
    up to the lattice 0.5 + j ``high_step``. The list's values then do not depend on the plate beyond
    where it stops, so plates with other natural frequencies share the AIC matrices of every k they have
    in common (:func:`aic_matrices`)."""
    speeds = np.asarray(speeds_m_s, dtype=float)
    if speeds.size == 0 or np.any(~np.isfinite(speeds)) or np.any(speeds <= 0):
        raise InputError(f"airspeeds must be finite and > 0, got {speeds.tolist()!r}")
    omega_max = 2 * np.pi * float(np.max(frequencies_hz))
    k_max = max(margin * omega_max * reference_chord_m / (2.0 * speeds.min()), 1.0)
    k_max = 0.5 + high_step * np.ceil((k_max - 0.5) / high_step - 1e-9)
    return default_k_list(k_max, high_step=high_step)


# --------------------------------------------------------------------------- the table
@dataclass
class GafTable:
    """Tabulated generalised aerodynamic forces Qhh(k) of one plate at one Mach number.

    Attributes
    ----------
    k : (nk,) reduced frequencies k = omega c_ref / (2 V), increasing
    qhh : (nk, n, n) complex Qhh(k) (modal force per unit modal coordinate and unit dynamic pressure)
    mach : Mach number
    reference_chord_m : c_ref [m]
    boxes : (chordwise, spanwise) DLM boxes
    wall_image : reflection plane at the root modelled
    method : panelaero's DLM kernel approximation ("parabolic" or "quartic")
    kernel : evaluator of the influence matrices that computed the table ("fast" or "panelaero")
    spline_method : how the modes were interpolated to the boxes ("fe" or "ips")
    cache_key : SHA-256 of the inputs ("" if not cached)
    max_extrapolation : allowed extrapolation outside [k_min, k_max] as a fraction of k_max
    """

    k: np.ndarray
    qhh: np.ndarray
    mach: float
    reference_chord_m: float
    boxes: tuple[int, int] = (0, 0)
    wall_image: bool = False
    method: str = "parabolic"
    kernel: str = "fast"
    spline_method: str = ""
    cache_key: str = ""
    compute_time_s: float = 0.0
    from_cache: bool = False
    aic_from_cache: int = 0  # reduced frequencies whose AICs came from the AIC cache (0 when Qhh was cached)
    aic_computed: int = 0  # reduced frequencies whose AICs were computed
    max_extrapolation: float = 0.25
    _splines: tuple | None = field(default=None, repr=False, compare=False)

    @property
    def n_modes(self) -> int:
        return int(self.qhh.shape[1])

    @property
    def k_min(self) -> float:
        return float(self.k[0])

    @property
    def k_max(self) -> float:
        return float(self.k[-1])

    def _spl(self):
        if self._splines is None:
            if self.k.size < 2:
                raise ModelError(f"Qhh interpolation needs at least two reduced frequencies, got {self.k}")
            self._splines = (CubicSpline(self.k, self.qhh.real, axis=0),
                             CubicSpline(self.k, self.qhh.imag, axis=0))
        return self._splines

    def check_k(self, k_red: float, where: str = "") -> bool:
        """True when ``k_red`` lies outside the table (extrapolated); ModelError when too far outside."""
        span = self.max_extrapolation * self.k_max
        if k_red < self.k_min - span or k_red > self.k_max + span:
            raise ModelError(
                f"Qhh needed at k = {k_red:.4g}{where}, outside the tabulated range "
                f"[{self.k_min:.4g}, {self.k_max:.4g}] by more than {self.max_extrapolation:.0%} of k_max: "
                "extend the k list"
            )
        return bool(k_red < self.k_min or k_red > self.k_max)

    def at(self, k_red: float, warn: bool = True, deriv: int = 0) -> np.ndarray:
        """Qhh at one reduced frequency (cubic spline inside the table, linear continuation outside).

        Parameters
        ----------
        k_red : float
            Reduced frequency k = omega c_ref / (2 V).
        warn : bool
            Emit :class:`ExtrapolationWarning` when ``k_red`` is outside the table.
        deriv : {0, 1}
            0: Qhh(k); 1: dQhh/dk.

        Returns
        -------
        (n, n) complex
        """
        k_red = float(k_red)
        outside = self.check_k(k_red)
        if outside and warn:
            warnings.warn(f"Qhh extrapolated to k = {k_red:.4g} (table covers [{self.k_min:.4g}, "
                          f"{self.k_max:.4g}])", ExtrapolationWarning, stacklevel=2)
        sr, si = self._spl()
        if not outside:
            return sr(k_red, deriv) + 1j * si(k_red, deriv)
        k_end = self.k_min if k_red < self.k_min else self.k_max
        slope = sr(k_end, 1) + 1j * si(k_end, 1)
        if deriv == 1:
            return slope
        return sr(k_end) + 1j * si(k_end) + slope * (k_red - k_end)

    def qi_over_k(self, k_red: float, warn: bool = True) -> np.ndarray:
        """QI(k)/k, with its limit dQI/dk at k = 0 (used by the p-k damping term for real roots)."""
        if k_red <= 1e-9:
            return self.at(0.0, warn=warn, deriv=1).imag
        return self.at(k_red, warn=warn).imag / k_red


# --------------------------------------------------------------------------- computing it
def generalized_aero_forces(grid: AeroGrid, modal: ModalSpline, k_list, mach: float,
                            method: str = "parabolic", kernel: str | None = None, aics=None) -> np.ndarray:
    """Qhh(k) for each k (plain arrays).

    Parameters
    ----------
    grid : AeroGrid
    modal : ModalSpline
        Mode shapes on the boxes.
    k_list : (nk,) reduced frequencies
    mach : float
    method : {"parabolic", "quartic"}
    kernel : {"fast", "panelaero"}, optional
        Evaluator of the influence matrices (default fast).
    aics : sequence of (nb, nb) Ajj(k), one per k, optional
        Normal-wash matrices already at hand (e.g. from :func:`aic_matrices`); computed here otherwise
        (streamed: the fast kernel's chunks bound the memory).

    Returns
    -------
    (nk, n, n) complex Qhh
    """
    k_arr = np.asarray(k_list, dtype=float)
    area = grid.area_m2
    out = np.empty((k_arr.size, modal.n_modes, modal.n_modes), dtype=complex)
    if aics is None:
        aics = normalwash_matrices(grid, mach, k_arr, method=method, kernel=kernel)

    def project(i: int, ajj: np.ndarray) -> None:
        omega_over_v = 2.0 * k_arr[i] / grid.reference_chord_m  # omega/V [1/m] from k = omega c/(2V)
        # docs/spec.md eq. (21), [Rodden & Johnson, eq. 2-37]: w_j = -(dh/dX + i (omega/V) h) at the collocation points
        downwash = -(modal.dwdx_collocation + 1j * omega_over_v * modal.w_collocation)
        cp = -np.linalg.solve(ajj, downwash)  # panelaero: Qjj = -Ajj^-1
        out[i] = modal.w_force.T @ (area[:, None] * cp)  # Q_ih = sum_boxes Phi_i(l) cp_h A

    threads = solver_threads(k_arr.size)
    if threads == 1:
        for i, ajj in enumerate(aics):
            project(i, ajj)
        return out
    # one dense LU per k: as many k at once as BLAS would have threads, each LU on one BLAS thread (a
    # threaded LU of a few hundred to a few thousand unknowns synchronises its threads per panel, and
    # they spin on shared cores). At most 2 x threads matrices in flight; streamed matrices are views
    # into the fast kernel's chunks, so the solves of a chunk are finished before the next chunk's are
    # started: no more chunks are alive at once than in a sequential loop (the one consumed, the next).
    with threadpool_limits(limits=1, user_api="blas"), ThreadPoolExecutor(threads) as pool:
        pending: deque = deque()
        chunk_id = None
        for i, ajj in enumerate(aics):
            base = getattr(ajj, "base", None)
            if base is not None and id(base) != chunk_id:
                while pending:
                    pending.popleft().result()
                chunk_id = id(base)
            pending.append(pool.submit(project, i, ajj))
            if len(pending) >= 2 * threads:
                pending.popleft().result()
            del ajj, base  # the loop holds no view of a chunk while the generator computes the next
        while pending:
            pending.popleft().result()
    return out


def solver_threads(n_jobs: int) -> int:
    """Threads for the per-k solves of a Qhh table: the BLAS pool's size (1 in a process limited to one
    BLAS thread, e.g. a sweep worker; the environment variable ``VSCL_RIG_SOLVER_THREADS`` overrides it),
    at most ``n_jobs``."""
    text = os.environ.get("VSCL_RIG_SOLVER_THREADS", "").strip()
    if text:
        try:
            threads = int(text)
        except ValueError as exc:
            raise InputError(f"VSCL_RIG_SOLVER_THREADS must be an integer >= 1, got {text!r}") from exc
        if threads < 1:
            raise InputError(f"VSCL_RIG_SOLVER_THREADS must be an integer >= 1, got {text!r}")
    else:
        threads = max([pool["num_threads"] for pool in threadpool_info() if pool["user_api"] == "blas"] or [1])
    return max(1, min(int(threads), int(n_jobs)))


def aic_key(grid: AeroGrid, mach: float, method: str) -> str:
    """SHA-256 of what the normal-wash matrices Ajj(k) depend on: the box geometry (corners), c_ref, the
    wall image, Mach, the DLM method and a code version. Not the laminate, the mode shapes or the air
    density, nor the evaluator (fast / panelaero: the same matrices to round-off)."""
    h = hashlib.sha256(AIC_CACHE_VERSION.encode())
    for arr in (grid.corners_xy_m, np.array([grid.reference_chord_m, float(grid.wall_image), mach])):
        a = np.ascontiguousarray(arr, dtype=float)
        h.update(str(a.shape).encode())
        h.update(a.tobytes())
    h.update(method.encode())
    return h.hexdigest()


def _k_name(k_red: float) -> str:
    return f"k{float(k_red).hex()}.npy"  # exact (hexadecimal float): no two k values share a file


@contextmanager
def _locked(path: Path):
    """Exclusive lock on ``path`` (fcntl; workers of one machine compute a grid's AICs once, the others
    wait and read them). Without fcntl (or on a file system that refuses locks) no lock is taken."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX
        yield
        return
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "a+") as fh:
        try:
            fcntl.flock(fh, fcntl.LOCK_EX)
        except OSError:
            yield
            return
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


@dataclass
class AicStats:
    """What :func:`aic_matrices` did: reduced frequencies read from the cache and computed."""

    key: str = ""
    from_cache: int = 0
    computed: int = 0
    compute_time_s: float = 0.0


def aic_matrices(grid: AeroGrid, mach: float, k_list, method: str = "parabolic", use_cache: bool = True,
                 stats: AicStats | None = None, kernel: str | None = None) -> list[np.ndarray]:
    """Normal-wash matrices Ajj(k) of a box grid, one per k, through the on-disk AIC cache.

    The cache (``<cache_dir>/aic/<aic_key>/k<hex k>.npy``) is keyed by :func:`aic_key` and the exact
    k value, so plates that share the planform, boxes, c_ref, wall image, Mach and kernel share their
    AICs whatever their laminate, patches or modes; only the k values not yet cached are computed, under a
    file lock so that concurrent processes of one machine compute them once.
    """
    k_arr = np.asarray(k_list, dtype=float)
    stats = stats if stats is not None else AicStats()
    stats.key = aic_key(grid, mach, method)
    if not use_cache:
        t0 = time.perf_counter()
        computed = list(normalwash_matrices(grid, mach, k_arr, method=method, kernel=kernel))
        stats.computed += k_arr.size
        stats.compute_time_s += time.perf_counter() - t0
        return computed
    folder = cache_dir() / "aic" / stats.key
    out: list[np.ndarray | None] = [None] * k_arr.size

    def read_cached() -> list[int]:
        missing = []
        for i, k_red in enumerate(k_arr):
            if out[i] is not None:
                continue
            path = folder / _k_name(k_red)
            try:
                a = np.load(path) if path.is_file() else None
            except (OSError, ValueError):
                a = None  # a damaged entry is recomputed and overwritten
            if a is None or a.shape != (grid.n_boxes, grid.n_boxes):
                missing.append(i)
            else:
                out[i] = a
                stats.from_cache += 1
        return missing

    missing = read_cached()
    if missing:
        with _locked(cache_dir() / "aic" / f"{stats.key}.lock"):
            missing = read_cached()  # another process may have computed them while we waited
            if missing:
                t0 = time.perf_counter()
                for i, a in zip(missing, normalwash_matrices(grid, mach, k_arr[missing], method=method,
                                                                     kernel=kernel), strict=True):
                    out[i] = a
                stats.computed += len(missing)
                stats.compute_time_s += time.perf_counter() - t0
                try:
                    folder.mkdir(parents=True, exist_ok=True)
                    for i in missing:
                        path = folder / _k_name(k_arr[i])
                        tmp = path.with_name(f".{path.stem}.{os.getpid()}.{uuid.uuid4().hex[:8]}.tmp.npy")
                        np.save(tmp, np.asarray(out[i]))
                        os.replace(tmp, path)
                except OSError as exc:
                    warnings.warn(f"could not write the AIC cache {folder}: {exc}", stacklevel=2)
    return [a for a in out if a is not None]  # every entry is filled by now


def _inputs_hash(grid: AeroGrid, modal: ModalSpline, k: np.ndarray, mach: float, method: str) -> str:
    h = hashlib.sha256(GAF_CACHE_VERSION.encode())
    for arr in (grid.corners_xy_m, np.array([grid.reference_chord_m, float(grid.wall_image), mach]),
                modal.w_force, modal.w_collocation, modal.dwdx_collocation, k):
        a = np.ascontiguousarray(arr, dtype=float)
        h.update(str(a.shape).encode())
        h.update(a.tobytes())
    h.update(method.encode())  # the evaluator (fast / panelaero) is deliberately not in the key
    return h.hexdigest()


def compute_gaf(structural_model: StructuralModel | ModalData, k_list, aero: AeroInput | None = None, *,
                mach: float | None = None, grid: AeroGrid | None = None, boxes: tuple[int, int] | None = None,
                method: str | None = None, spline: str | None = None, use_cache: bool = True,
                kernel: str | None = None) -> GafTable:
    """Generalised aerodynamic forces of a structural model on its planform's DLM boxes.

    Parameters
    ----------
    structural_model
        From :func:`vscl_rig.model.structure.assembly.build_structural_model` (uses its mode shapes:
        ``nodes_xy``, ``mode_w`` and, when present, ``shape_function_eval``).
    k_list : (nk,) array_like
        Reduced frequencies k = omega c_ref / (2 V) (sorted and deduplicated here).
    aero : AeroInput, optional
        Planform, boxes, Mach number, wall image, kernel and DLM method; default
        :meth:`AeroInput.from_config` of the structural model's plate config.
    mach, boxes, method, kernel : optional
        Overrides of the fields of ``aero`` (``method``: panelaero's DLM kernel approximation, "parabolic"
        or "quartic"; ``kernel``: the evaluator of the influence matrices, "fast" or "panelaero").
    grid : AeroGrid, optional
        The boxes; default :func:`build_aero_grid` of ``aero``.
    spline : {"fe", "ips"}, optional
        Mode-shape interpolation (default "fe" when available).
    use_cache : bool

    Returns
    -------
    GafTable
    """
    if aero is None:
        aero = AeroInput.from_config(structural_model.config)
    aero = aero.with_overrides(mach=mach, boxes=boxes, method=method, kernel=kernel)
    k = check_k_list(k_list)
    if grid is None:
        grid = build_aero_grid(aero)
    modal = spline_structural_model(structural_model, grid, method=spline)
    key = _inputs_hash(grid, modal, k, aero.mach, aero.method)
    meta: dict[str, Any] = dict(mach=aero.mach, reference_chord_m=grid.reference_chord_m,
                boxes=(grid.boxes_chordwise, int(sum(grid.boxes_spanwise))), wall_image=grid.wall_image,
                method=aero.method, spline_method=modal.method, cache_key=key)
    path = cache_dir() / "gaf" / f"{key}.npz"
    cached = _read_gaf_entry(path, meta) if use_cache else None
    if cached is not None:
        return cached
    table = _tabulate_gaf(grid, modal, k, aero, use_cache, meta)
    if use_cache:
        write_atomic_npz(path, k=k, qhh=table.qhh, kernel=np.array(aero.kernel))
    return table


def _read_gaf_entry(path: Path, meta: dict[str, Any]) -> GafTable | None:
    """The cached Qhh table at ``path``, None when there is none or it is damaged (then recomputed)."""
    if not path.is_file():
        return None
    try:
        with np.load(path) as data:
            stored = str(data["kernel"]) if "kernel" in data.files else "panelaero"
            return GafTable(k=data["k"], qhh=data["qhh"], from_cache=True, kernel=stored, **meta)
    except (OSError, KeyError, ValueError):
        return None  # a damaged cache entry is recomputed and overwritten


def _tabulate_gaf(grid: AeroGrid, modal: ModalSpline, k: np.ndarray, aero: AeroInput, use_cache: bool,
                  meta: dict[str, Any]) -> GafTable:
    """Qhh at every k, the AICs through their cache when it is on and the set is small enough."""
    t0 = time.perf_counter()
    aic_stats = AicStats()
    cache_aics = use_cache and k.size * grid.n_boxes**2 * 16 <= AIC_CACHE_MAX_BYTES
    aics = aic_matrices(grid, aero.mach, k, aero.method, use_cache=True, stats=aic_stats, kernel=aero.kernel) \
        if cache_aics else None  # otherwise the matrices are streamed (bounded memory)
    qhh = generalized_aero_forces(grid, modal, k, aero.mach, aero.method, kernel=aero.kernel, aics=aics)
    return GafTable(k=k, qhh=qhh, compute_time_s=time.perf_counter() - t0, kernel=aero.kernel,
                    aic_from_cache=aic_stats.from_cache, aic_computed=aic_stats.computed if cache_aics else k.size,
                    **meta)


def write_atomic_npz(path: Path, **arrays) -> bool:
    """Write ``arrays`` to ``path`` through a uniquely named temporary file and an atomic rename.

    Safe for several processes (or threads) writing the same entry at once: each writes its own file,
    the last rename wins, a reader sees either no file or a complete one. Returns False (with a warning)
    when the cache directory cannot be written.
    """
    tmp = path.with_name(f".{path.stem}.{os.getpid()}.{threading.get_ident()}.{uuid.uuid4().hex[:8]}.tmp.npz")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        np.savez(tmp, **arrays)
        os.replace(tmp, path)
    except OSError as exc:
        warnings.warn(f"could not write the cache entry {path}: {exc}", stacklevel=3)
        tmp.unlink(missing_ok=True)
        return False
    return True


# --------------------------------------------------------------------------- Roger fit
@dataclass
class RfaFit:
    """Roger rational-function approximation of Qhh(k) (layout of :class:`PlantModel`).

    Attributes
    ----------
    coeffs : (3 + nl, n, n) real: A0, A1, A2, A3 ... (``Qhh(s) ~ A0 + A1 s + A2 s^2 + sum A_{j+3} s/(s+b_j)``,
        s = i k)
    lag_roots : (nl,) b_j > 0 (in units of the reduced frequency)
    k : (nk,) reduced frequencies fitted
    error_per_k : (nk,) ||Q_fit(k) - Q(k)||_F / max_k ||Q(k)||_F
    max_error : max of ``error_per_k``
    """

    coeffs: np.ndarray
    lag_roots: np.ndarray
    k: np.ndarray
    error_per_k: np.ndarray

    @property
    def max_error(self) -> float:
        return float(np.max(self.error_per_k))

    def evaluate(self, k_red) -> np.ndarray:
        """Fitted Qhh at reduced frequencies: (nk, n, n) complex (or (n, n) for a scalar)."""
        return rfa_evaluate(self.coeffs, self.lag_roots, k_red)


def default_lag_roots(k_max: float, n_lags: int = 4) -> np.ndarray:
    """Lag roots spread geometrically over the fitted range: b_j in [0.1, 1] * min(k_max, 2)."""
    top = min(float(k_max), 2.0)
    return np.geomspace(0.1 * top, top, n_lags) if n_lags > 1 else np.array([0.5 * top])


def rfa_evaluate(coeffs: np.ndarray, lag_roots: np.ndarray, k_red) -> np.ndarray:
    """Roger form at s = i k: A0 + A1 s + A2 s^2 + sum_j A_{j+3} s/(s + b_j)."""
    k_arr = np.atleast_1d(np.asarray(k_red, dtype=float))
    s = 1j * k_arr
    basis = [np.ones_like(s), s, s**2] + [s / (s + b) for b in lag_roots]
    out = np.einsum("mk,mij->kij", np.array(basis), coeffs)
    return out[0] if np.ndim(k_red) == 0 else out


def fit_rfa(gaf: GafTable, lag_roots=None, n_lags: int = 4, k_max: float | None = None,
            exact_steady: bool = True) -> RfaFit:
    """Least-squares Roger fit of the tabulated Qhh (docs/spec.md eq. (27)).

    Parameters
    ----------
    gaf : GafTable
    lag_roots : (nl,) array_like, optional
        b_j > 0; default :func:`default_lag_roots` of the fitted k range.
    n_lags : int
        Number of lag roots when ``lag_roots`` is not given.
    k_max : float, optional
        Fit only the tabulated k <= k_max (default: all).
    exact_steady : bool
        Constrain A0 = Qhh(0) (real) so the static aeroelastic behaviour (divergence) is exact; needs
        k = 0 in the table.

    Returns
    -------
    RfaFit
        ``error_per_k`` over the fitted k values.

    Notes
    -----
    With s = i k, real coefficients and one design matrix shared by every (i, j) entry::

        Re: A0 - k^2 A2 + sum_j k^2 / (k^2 + b_j^2) A_{j+3}
        Im: k A1 + sum_j k b_j / (k^2 + b_j^2) A_{j+3}
    """
    mask = np.ones(gaf.k.size, bool) if k_max is None else gaf.k <= k_max
    k = gaf.k[mask]
    q = gaf.qhh[mask]
    if k.size < 2:
        raise ModelError(f"the Roger fit needs at least two tabulated k, got {k.tolist()}")
    b = np.asarray(default_lag_roots(k.max(), n_lags) if lag_roots is None else lag_roots, dtype=float)
    if b.ndim != 1 or np.any(~np.isfinite(b)) or np.any(b <= 0):
        raise InputError(f"lag roots must be finite and > 0, got {b.tolist()!r}")
    if exact_steady and k[0] != 0.0:
        raise ModelError("exact_steady needs k = 0 in the Qhh table (add 0 to the k list)")
    coeffs = _roger_least_squares(k, q, b, exact_steady)
    fitted = rfa_evaluate(coeffs, b, k)
    norm = np.max(np.linalg.norm(q, axis=(1, 2)))
    err = np.linalg.norm(fitted - q, axis=(1, 2)) / norm
    return RfaFit(coeffs=coeffs, lag_roots=b, k=k, error_per_k=err)


def _roger_design(k: np.ndarray, lag_roots: np.ndarray) -> np.ndarray:
    """(2 nk, 3 + nl) design matrix of the Roger form at s = i k (:func:`fit_rfa`'s Notes): columns A0, A1,
    A2, A3..; rows the real parts, then the imaginary parts."""
    k2 = k[:, None] ** 2
    lag_re = k2 / (k2 + lag_roots**2)
    lag_im = k[:, None] * lag_roots / (k2 + lag_roots**2)
    zeros = np.zeros_like(k)[:, None]
    design_re = np.hstack([np.ones_like(k)[:, None], zeros, -k2, lag_re])
    design_im = np.hstack([zeros, k[:, None], zeros, lag_im])
    return np.vstack([design_re, design_im])


def _roger_least_squares(k: np.ndarray, q: np.ndarray, lag_roots: np.ndarray, exact_steady: bool) -> np.ndarray:
    """(3 + nl, n, n) real Roger coefficients fitting q (nk, n, n) at k; ``exact_steady``: A0 = Re Qhh(0)
    (k[0] must be 0), the rest fitted to what remains."""
    n = q.shape[1]
    nl = lag_roots.size
    design = _roger_design(k, lag_roots)
    rhs = np.vstack([q.real.reshape(k.size, -1), q.imag.reshape(k.size, -1)])
    coeffs = np.zeros((3 + nl, n * n))
    if exact_steady:
        coeffs[0] = q[0].real.ravel()
        rhs = rhs - design[:, :1] @ coeffs[:1]
        sol, *_ = np.linalg.lstsq(design[:, 1:], rhs, rcond=None)
        coeffs[1:] = sol
    else:
        coeffs, *_ = np.linalg.lstsq(design, rhs, rcond=None)
    return np.reshape(coeffs, (3 + nl, n, n))
