"""p-k flutter analysis (docs/spec.md eq. (23)) and the frozen-k aeroelastic state matrix (eq. (26)).

For each airspeed V and each mode find p and k with k = Im(p) c_ref / (2 V) such that
(docs/spec.md eq. (23); [Hassig 1971])::

    [ p^2 I - p (rho V c_ref / (4 k)) QI(k) + (Lambda - (rho V^2 / 2) QR(k)) ] q = 0

The eigenvalue step is the frozen-k state matrix of docs/spec.md eq. (26) (:func:`frozen_k_state_matrix`)::

    A_a(V, k) = [[0, I], [-(Lambda - q_dyn QR(k)), (rho V c_ref / (4 k)) QI(k) - D_s]]

so the p-k eigenvalue of a tracked mode *is* an eigenvalue of the frozen-k model at the converged
(V, k), by construction. ``D_s = diag(g_i omega_i)`` is the optional structural damping, applied as
equivalent viscous damping (damping ratio g_i / 2 at the natural frequency omega_i); for k -> 0 the
aerodynamic damping term uses the limit ``QI(k)/k -> dQI/dk(0)``.

Iteration on k per mode (MSC Nastran PK scheme): start from the mode's root at the previous airspeed
(extrapolated linearly in V), form A_a(V, k), take its eigenvalues, assign them to the modes, update
``k = Im(p) c_ref / (2 V)`` until ``|dk| <= k_tol (1 + k)``; after ``relax_after`` iterations the
update is under-relaxed (average of the last two), to damp limit cycles near coalescence.

Mode tracking: in every eigen-solution the candidate roots (Im(p) >= 0) are assigned to *all* modes at
once by a linear assignment (Hungarian, ``scipy.optimize.linear_sum_assignment``) on a cost that mixes
eigenvalue continuity (distance to each mode's predicted root, relative to its natural frequency) and
eigenvector continuity (1 - MAC with each mode's previous eigenvector). A root is therefore never given
to two modes. A tracked root that is real (Im(p) = 0: k = 0) is replaced by the rightmost real root no
other mode holds, the one that decides static stability (divergence).

Damping g (docs/spec.md eq. (24)): ``g = 2 Re(p) / Im(p)`` for oscillatory roots. For real roots it is undefined; we
report MSC Nastran's convention ``g = Re(p) c_ref / (V ln 2)`` (the source's tables use it; the sign is
that of Re(p)).

Crossings: flutter when g of an oscillatory root goes from < 0 to >= 0 between two airspeeds of the
sweep; divergence when a real root's Re(p) becomes > 0. Each is refined by bisection on V (the p-k
solution re-computed, tracked from the lower bracket) until the bracket is below ``speed_tol_m_s``, so
the reported speed does not depend on the user's grid; the grid-interpolated estimate is kept too.
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg
from scipy.optimize import linear_sum_assignment

from vscl_rig.errors import InputError, ModelError
from vscl_rig.model.aero.dlm import AeroInput
from vscl_rig.model.aero.gaf import ExtrapolationWarning, GafTable, compute_gaf, k_list_for
from vscl_rig.model.config import PlateConfig
from vscl_rig.model.structure.assembly import StructuralModel, build_structural_model
from vscl_rig.model.structure.modal_data import ModalData

REAL_ROOT_TOL = 1e-6  # |Im(p)| / omega_ref below this is a real root
G_NOISE = 1e-6  # |g| below this on both sides of a sign change is round-off, not a crossing


# --------------------------------------------------------------------------- the shared eigen step
def frozen_k_state_matrix(Lambda: np.ndarray, Qhh_at_k: np.ndarray, V: float, k: float, rho: float,
                          c_ref: float, structural_damping: np.ndarray | None = None,
                          qi_over_k: np.ndarray | None = None) -> np.ndarray:
    """Frozen-k aeroelastic state matrix of docs/spec.md eq. (26) (the paper's "pseudo-transient" model).

    Parameters
    ----------
    Lambda : (n, n) modal stiffness diag(omega^2) [1/s^2]
    Qhh_at_k : (n, n) complex Qhh(k) [modal force per unit q per Pa]
    V : airspeed [m/s]
    k : reduced frequency k = omega c_ref / (2 V)
    rho : air density [kg/m^3]
    c_ref : reference chord [m]
    structural_damping : (n, n), optional
        Modal damping matrix D_s [1/s] (e.g. ``diag(g_i omega_i)``), subtracted from the lower-right block.
    qi_over_k : (n, n), optional
        QI(k)/k; required at k = 0 (the limit dQI/dk(0)), otherwise computed from ``Qhh_at_k``.

    Returns
    -------
    (2n, 2n) real state matrix for x = [q; dq/dt].
    """
    Lambda = np.asarray(Lambda, dtype=float)
    n = Lambda.shape[0]
    if qi_over_k is None:
        if k <= 0:
            raise ModelError("frozen_k_state_matrix at k = 0 needs qi_over_k = dQI/dk(0)")
        qi_over_k = np.asarray(Qhh_at_k).imag / k
    q_dyn = 0.5 * rho * V**2
    A = np.zeros((2 * n, 2 * n))
    A[:n, n:] = np.eye(n)
    A[n:, :n] = -(Lambda - q_dyn * np.asarray(Qhh_at_k).real)  # docs/spec.md eq. (26): -(Lambda - q_dyn QR(k))
    A[n:, n:] = (rho * V * c_ref / 4.0) * qi_over_k  # docs/spec.md eq. (26): (rho V c / (4k)) QI(k)
    if structural_damping is not None:
        A[n:, n:] -= structural_damping
    return A


def structural_damping_matrix(Lambda: np.ndarray, damping_g) -> np.ndarray | None:
    """D_s = diag(g_i omega_i): equivalent viscous form of structural damping g per mode (None if zero)."""
    if damping_g is None:
        return None
    n = Lambda.shape[0]
    g = np.broadcast_to(np.asarray(damping_g, dtype=float), (n,))
    if np.any(~np.isfinite(g)) or np.any(g < 0):
        raise InputError(f"structural damping g must be finite and >= 0, got {np.asarray(damping_g).tolist()}")
    if not np.any(g):
        return None
    return np.diag(g * np.sqrt(np.clip(np.diag(Lambda), 0.0, None)))


def damping_from_root(p: complex, V: float, c_ref: float) -> float:
    """docs/spec.md eq. (24): g = 2 Re(p)/Im(p); real roots: Nastran's g = Re(p) c_ref / (V ln 2)."""
    if abs(p.imag) <= REAL_ROOT_TOL * max(abs(p), 1.0):
        return p.real * c_ref / (V * math.log(2.0))
    return 2.0 * p.real / p.imag


def mac(a: np.ndarray, b: np.ndarray) -> float:
    """Modal assurance criterion |a^H b|^2 / ((a^H a)(b^H b)) of two complex vectors."""
    num = abs(np.vdot(a, b)) ** 2
    den = np.vdot(a, a).real * np.vdot(b, b).real
    return float(num / den) if den > 0 else 0.0


# --------------------------------------------------------------------------- results
@dataclass
class Crossing:
    """A flutter or divergence crossing of one mode.

    Attributes
    ----------
    type : "flutter" or "divergence"
    mode : 1-based mode number (tracked from the structural mode of that index)
    speed_m_s : crossing speed refined by bisection [m/s]
    frequency_hz : Im(p)/(2 pi) at the crossing (0 for divergence) [Hz]
    k : reduced frequency at the crossing
    bracket_m_s : (lo, hi) airspeeds of the user's sweep between which g changes sign
    speed_interpolated_m_s, frequency_interpolated_hz : linear interpolation on the sweep's grid
    eigenvector : (n,) complex modal eigenvector at the crossing (normalised to max |q| = 1)
    refined : whether the bisection ran (False: grid interpolation only)
    """

    type: str
    mode: int
    speed_m_s: float
    frequency_hz: float
    k: float
    bracket_m_s: tuple[float, float]
    speed_interpolated_m_s: float
    frequency_interpolated_hz: float
    eigenvector: np.ndarray = field(repr=False)
    refined: bool = True

    def as_dict(self) -> dict:
        return {"type": self.type, "mode": self.mode, "speed_m_s": self.speed_m_s,
                "frequency_hz": self.frequency_hz, "k": self.k, "bracket_m_s": list(self.bracket_m_s),
                "speed_interpolated_m_s": self.speed_interpolated_m_s,
                "frequency_interpolated_hz": self.frequency_interpolated_hz, "refined": self.refined}


TABLE_COLUMNS = ("V_m_s", "k", "g", "f_hz", "re_p", "im_p")


@dataclass
class PkResult:
    """p-k sweep: per mode (rows) and airspeed (columns).

    Attributes
    ----------
    speeds_m_s : (nv,)
    p : (n, nv) complex roots [1/s]
    k : (n, nv) reduced frequencies
    g : (n, nv) damping (docs/spec.md eq. (24); Nastran's convention for real roots)
    eigenvectors : (n, nv, n) complex modal eigenvectors q (max |q| = 1)
    converged : (n, nv) bool, k iteration converged
    iterations : (n, nv) int
    crossings : list of :class:`Crossing`
    air_density_kg_m3, reference_chord_m, mach : the flight condition
    """

    speeds_m_s: np.ndarray
    p: np.ndarray
    k: np.ndarray
    g: np.ndarray
    eigenvectors: np.ndarray
    converged: np.ndarray
    iterations: np.ndarray
    air_density_kg_m3: float
    reference_chord_m: float
    mach: float
    crossings: list[Crossing] = field(default_factory=list)

    @property
    def n_modes(self) -> int:
        return int(self.p.shape[0])

    @property
    def f_hz(self) -> np.ndarray:
        return self.p.imag / (2.0 * np.pi)

    @property
    def re_p(self) -> np.ndarray:
        return self.p.real

    @property
    def im_p(self) -> np.ndarray:
        return self.p.imag

    def table(self, mode: int) -> np.ndarray:
        """(nv, 6) V-g-f table of a 1-based mode: columns V_m_s, k, g, f_hz, re_p, im_p (paper's format)."""
        i = mode - 1
        return np.column_stack([self.speeds_m_s, self.k[i], self.g[i], self.f_hz[i], self.p[i].real,
                                self.p[i].imag])

    def pk_table(self) -> np.ndarray:
        """(n, nv, 6) all modes' tables (the layout of PlantModel.pk_table)."""
        return np.stack([self.table(m + 1) for m in range(self.n_modes)])

    def rows(self, mode: int) -> list[dict]:
        return [dict(zip(TABLE_COLUMNS, map(float, row), strict=True)) for row in self.table(mode)]

    def first(self, kind: str) -> Crossing | None:
        """Lowest-speed crossing of a type ("flutter" or "divergence"), or None."""
        found = [c for c in self.crossings if c.type == kind]
        return min(found, key=lambda c: c.speed_m_s) if found else None

    def critical_crossing(self) -> Crossing | None:
        """The crossing that defines the critical mode: the first flutter crossing, else the first divergence."""
        return self.first("flutter") or self.first("divergence")

    def lowest_crossing(self) -> Crossing | None:
        """The crossing at the lowest airspeed, flutter or divergence: the plate's critical speed.

        Not always the crossing of :meth:`critical_crossing`: a divergence below the flutter speed is the
        lowest crossing, while the critical mode stays the flutter mode.
        """
        return min(self.crossings, key=lambda c: c.speed_m_s, default=None)

    def critical_mode(self, airspeed_m_s: float) -> tuple[int, float]:
        """(0-based mode index, k >= 0) of the critical mode at V (see :func:`critical_mode`)."""
        crossing = self.critical_crossing()
        return critical_mode(self.speeds_m_s, self.k, self.g, airspeed_m_s,
                             None if crossing is None else crossing.mode)

    def as_dict(self) -> dict:
        return {"crossings": [c.as_dict() for c in self.crossings],
                "table": {f"mode{m + 1}": self.rows(m + 1) for m in range(self.n_modes)},
                "converged": bool(self.converged.all()), "air_density_kg_m3": self.air_density_kg_m3,
                "reference_chord_m": self.reference_chord_m, "mach": self.mach}


def critical_mode(speeds_m_s: np.ndarray, k: np.ndarray, g: np.ndarray, airspeed_m_s: float,
                  crossing_mode: int | None) -> tuple[int, float]:
    """The critical mode at V and its reduced frequency: the one definition the controller design and
    the frozen-k plant share (docs/spec.md eq. (26)).

    Parameters
    ----------
    speeds_m_s : (nv,) p-k airspeeds
    k, g : (n, nv) p-k reduced frequencies and damping per mode
    airspeed_m_s : V
    crossing_mode : 1-based mode of the plate's first flutter crossing (else its first divergence), or
        None if it has neither: then the critical mode is the least damped one at V (largest g)

    Returns
    -------
    (0-based mode index, k of that mode at V, linear in V between the p-k airspeeds, clipped at 0)
    """
    if crossing_mode is not None:
        i = crossing_mode - 1
    else:
        g_at = [np.interp(airspeed_m_s, speeds_m_s, g[m]) for m in range(g.shape[0])]
        i = int(np.argmax(g_at))
    return i, max(float(np.interp(airspeed_m_s, speeds_m_s, k[i])), 0.0)


# --------------------------------------------------------------------------- the solver
@dataclass
class _State:
    """Roots and eigenvectors of all modes at one airspeed."""

    V: float
    p: np.ndarray  # (n,) complex
    vec: np.ndarray  # (n, n) modal eigenvectors, one row per mode
    k: np.ndarray
    converged: np.ndarray
    iterations: np.ndarray


class PkSolver:
    """p-k solution at single airspeeds, with the tracking state carried between calls.

    Parameters
    ----------
    modal_stiffness : (n, n) Lambda = diag(omega^2) [1/s^2]
    gaf : GafTable with at least n modes (the first n are used)
    rho : air density [kg/m^3]
    c_ref : reference chord [m] (default ``gaf.reference_chord_m``; must match the table's k definition)
    damping_g : scalar or (n,), structural damping g per mode (default none)
    k_tol : convergence tolerance on k (relative to 1 + k)
    max_iter : iterations per mode and airspeed
    """

    def __init__(self, modal_stiffness, gaf: GafTable, rho: float, c_ref: float | None = None,
                 damping_g=None, k_tol: float = 1e-7, max_iter: int = 60, relax_after: int = 15):
        Lambda = np.asarray(modal_stiffness, dtype=float)
        if Lambda.ndim != 2 or Lambda.shape[0] != Lambda.shape[1]:
            raise InputError(f"modal_stiffness must be square, got shape {Lambda.shape}")
        n = Lambda.shape[0]
        if gaf.n_modes < n:
            raise InputError(f"the Qhh table has {gaf.n_modes} modes, the structure {n}")
        if not (np.isfinite(rho) and rho > 0):
            raise InputError(f"air density must be > 0, got {rho!r}")
        self.Lambda = Lambda
        self.n = n
        self.gaf = gaf
        self.rho = float(rho)
        self.c_ref = float(gaf.reference_chord_m if c_ref is None else c_ref)
        if abs(self.c_ref - gaf.reference_chord_m) > 1e-12 * gaf.reference_chord_m:
            raise InputError(f"c_ref = {self.c_ref} m differs from the Qhh table's {gaf.reference_chord_m} m")
        self.damping = structural_damping_matrix(Lambda, damping_g)
        self.omega = np.sqrt(np.clip(np.diag(Lambda), 0.0, None))
        self.k_tol = float(k_tol)
        self.max_iter = int(max_iter)
        self.relax_after = int(relax_after)
        self.max_extrapolated_k: float | None = None

    # ---------------------------------------------------------------- pieces
    def qhh(self, k: float) -> np.ndarray:
        return self.gaf.at(k, warn=False)[: self.n, : self.n]

    def state_matrix(self, V: float, k: float) -> np.ndarray:
        """The frozen-k state matrix at (V, k) exactly as the p-k iteration uses it."""
        where = f" (V = {V:g} m/s)"
        if self.gaf.check_k(k, where):  # raises when far outside the table
            worst = self.max_extrapolated_k
            if worst is None or _outside(self.gaf, k) > _outside(self.gaf, worst):
                self.max_extrapolated_k = k
        q = self.qhh(k)  # one spline evaluation: QI(k)/k from the same Qhh (its limit dQI/dk at k = 0)
        qi_over_k = q.imag / k if k > 1e-9 else self.gaf.qi_over_k(k, warn=False)[: self.n, : self.n]
        return frozen_k_state_matrix(self.Lambda, q, V, k, self.rho, self.c_ref,
                                     structural_damping=self.damping, qi_over_k=qi_over_k)

    def _candidates(self, A: np.ndarray):
        lam, vecs = np.linalg.eig(A)
        scale = max(self.omega.max(), 1.0)
        keep = lam.imag >= -REAL_ROOT_TOL * scale
        lam = lam[keep]
        lam = np.where(np.abs(lam.imag) <= REAL_ROOT_TOL * scale, lam.real + 0j, lam)
        q = vecs[: self.n, keep].T  # modal part of each candidate (rows)
        return lam, q

    def _assign(self, lam: np.ndarray, q: np.ndarray, p_pred: np.ndarray, vec_prev: np.ndarray) -> np.ndarray:
        """Candidate index assigned to each mode (linear assignment, each root at most once)."""
        scale = np.maximum(np.abs(p_pred), 0.05 * self.omega.max())[:, None]
        dist = np.abs(lam[None, :] - p_pred[:, None]) / scale
        macs = np.array([[mac(vec_prev[i], q[c]) for c in range(lam.size)] for i in range(self.n)])
        cost = dist + (1.0 - macs)
        rows, cols = linear_sum_assignment(cost)
        out = np.empty(self.n, dtype=int)
        out[rows] = cols
        # a real root stands for the rightmost real root nobody else holds (static stability)
        taken = set(out.tolist())
        for i in range(self.n):
            c = out[i]
            if lam[c].imag == 0.0:
                free = [j for j in range(lam.size) if lam[j].imag == 0.0 and (j == c or j not in taken)]
                best = max(free, key=lambda j: lam[j].real)
                taken.discard(c)
                taken.add(best)
                out[i] = best
        return out

    def solve(self, V: float, prev: _State | None = None, prev2: _State | None = None,
              predicted_p: np.ndarray | None = None) -> _State:
        """All modes' roots at airspeed V, tracked from the previous state(s)."""
        n, c = self.n, self.c_ref
        if prev is None:
            p_pred = 1j * self.omega.astype(complex)
            vec_prev = np.eye(n, dtype=complex)
        else:
            vec_prev = prev.vec
            if predicted_p is not None:
                p_pred = np.asarray(predicted_p, dtype=complex)
            elif prev2 is not None and prev.V != prev2.V:
                p_pred = prev.p + (prev.p - prev2.p) * (V - prev.V) / (prev.V - prev2.V)
            else:
                p_pred = prev.p.copy()
        p_out = np.empty(n, dtype=complex)
        vec_out = np.empty((n, n), dtype=complex)
        k_out = np.empty(n)
        conv = np.zeros(n, dtype=bool)
        iters = np.zeros(n, dtype=int)
        for i in range(n):
            k = max(p_pred[i].imag, 0.0) * c / (2.0 * V)  # docs/spec.md eq. (20): k = Im(p) c / (2V)
            k_old = None
            for it in range(1, self.max_iter + 1):
                lam, q = self._candidates(self.state_matrix(V, k))
                pick = self._assign(lam, q, p_pred, vec_prev)[i]
                p_i = lam[pick]
                k_new = max(p_i.imag, 0.0) * c / (2.0 * V)
                iters[i] = it
                if abs(k_new - k) <= self.k_tol * (1.0 + k):
                    conv[i] = True
                    k = k_new
                    break
                if it >= self.relax_after and k_old is not None:
                    k_new = 0.5 * (k_new + k)  # under-relaxation against limit cycles
                k_old, k = k, k_new
            if not conv[i]:
                lam, q = self._candidates(self.state_matrix(V, k))
                pick = self._assign(lam, q, p_pred, vec_prev)[i]
                p_i = lam[pick]
            vec = q[pick]
            vec = vec / vec[np.argmax(np.abs(vec))]
            p_out[i], vec_out[i], k_out[i] = p_i, vec, k
        return _State(V=float(V), p=p_out, vec=vec_out, k=k_out, converged=conv, iterations=iters)

    # ---------------------------------------------------------------- crossings
    def refine(self, mode_index: int, kind: str, lo: _State, hi: _State, speed_tol_m_s: float = 1e-3,
               max_bisections: int = 40) -> tuple[float, complex, float, np.ndarray]:
        """Bisection on V of the sign of Re(p) of one mode between two tracked states."""
        i = mode_index
        for _ in range(max_bisections):
            if hi.V - lo.V <= speed_tol_m_s:
                break
            V = 0.5 * (lo.V + hi.V)
            w = (V - lo.V) / (hi.V - lo.V)
            mid = self.solve(V, prev=lo, predicted_p=(1 - w) * lo.p + w * hi.p)
            if _indicator(mid.p[i], kind) < 0:
                lo = mid
            else:
                hi = mid
        f_lo, f_hi = _indicator(lo.p[i], kind), _indicator(hi.p[i], kind)
        w = 0.5 if f_hi == f_lo else float(np.clip(-f_lo / (f_hi - f_lo), 0.0, 1.0))
        V = lo.V + w * (hi.V - lo.V)
        p = (1 - w) * lo.p[i] + w * hi.p[i]
        k = (1 - w) * lo.k[i] + w * hi.k[i]
        vec = hi.vec[i] if w > 0.5 else lo.vec[i]
        return V, p, k, vec


def _outside(gaf: GafTable, k: float) -> float:
    return max(gaf.k_min - k, k - gaf.k_max, 0.0)


def _indicator(p: complex, kind: str) -> float:
    """Quantity whose sign change marks the crossing: Re(p) (sign of g for Im(p) > 0)."""
    return float(p.real)


def check_speeds(speeds_m_s, min_count: int = 1, increasing: bool = False) -> np.ndarray:
    """Validate a list of airspeeds (the one check of the p-k sweep, the model build and the sweeps).

    Parameters
    ----------
    speeds_m_s : array_like, m/s; every value finite and > 0
    min_count : fewest values accepted
    increasing : the values must already be strictly increasing (else they are sorted and made unique)

    Returns
    -------
    (nv,) float array, increasing
    """
    v = np.asarray(speeds_m_s, dtype=float).ravel()
    if v.size == 0:
        raise InputError("the airspeed list is empty")
    bad = v[~np.isfinite(v) | (v <= 0)]
    if bad.size:
        raise InputError(f"airspeeds must be finite and > 0, got V = {float(bad[0])!r} m/s")
    if increasing and np.any(np.diff(v) <= 0):
        i = int(np.flatnonzero(np.diff(v) <= 0)[0])
        raise InputError(f"airspeeds must be increasing, got {v[i]:g} then {v[i + 1]:g} m/s")
    v = np.unique(v)
    if v.size < min_count:
        raise InputError(f"need >= {min_count} airspeeds, got {v.size}")
    return v


def find_crossings(result: PkResult, solver: PkSolver | None = None, states: list[_State] | None = None,
                   speed_tol_m_s: float = 1e-3) -> list[Crossing]:
    """Flutter and divergence crossings of a p-k sweep, refined by bisection when a solver is given.

    Parameters
    ----------
    result : PkResult
    solver : PkSolver, optional
        The solver that produced ``result``; with ``states`` enables the bisection refinement.
    states : list of the sweep's internal states, optional
    speed_tol_m_s : bisection stops when the bracket is narrower [m/s]

    Returns
    -------
    list of Crossing, sorted by speed.
    """
    out: list[Crossing] = []
    V = result.speeds_m_s
    for i in range(result.n_modes):
        p = result.p[i]
        for a in range(V.size - 1):
            b = a + 1
            pa, pb = p[a], p[b]
            if max(abs(result.g[i, a]), abs(result.g[i, b])) < G_NOISE:
                continue  # an aerodynamically inert mode (in-plane, w = 0): g is round-off
            if pa.real < 0 <= pb.real:
                kind = "divergence" if pb.imag == 0.0 else "flutter"
                if kind == "flutter" and pa.imag == 0.0:
                    continue  # a real root turning oscillatory: not a flutter onset
            else:
                continue
            # grid interpolation of the indicator (g for flutter, Re(p) for divergence)
            fa, fb = (result.g[i, a], result.g[i, b]) if kind == "flutter" else (pa.real, pb.real)
            w = float(np.clip(-fa / (fb - fa), 0.0, 1.0)) if fb != fa else 0.5
            v_interp = V[a] + w * (V[b] - V[a])
            f_interp = ((1 - w) * pa.imag + w * pb.imag) / (2 * np.pi) if kind == "flutter" else 0.0
            if solver is not None and states is not None:
                v_c, p_c, k_c, vec = solver.refine(i, kind, states[a], states[b], speed_tol_m_s)
                refined = True
            else:
                v_c, p_c = v_interp, (1 - w) * pa + w * pb
                k_c = (1 - w) * result.k[i, a] + w * result.k[i, b]
                vec, refined = result.eigenvectors[i, b], False
            freq = p_c.imag / (2 * np.pi) if kind == "flutter" else 0.0
            out.append(Crossing(type=kind, mode=i + 1, speed_m_s=float(v_c), frequency_hz=float(freq),
                                k=float(k_c) if kind == "flutter" else 0.0,
                                bracket_m_s=(float(V[a]), float(V[b])), speed_interpolated_m_s=float(v_interp),
                                frequency_interpolated_hz=float(f_interp), eigenvector=vec, refined=refined))
    return sorted(out, key=lambda c: c.speed_m_s)


def pk_sweep(modal_stiffness, gaf: GafTable, speeds, rho: float, c_ref: float | None = None,
             damping_g=None, refine: bool = True, speed_tol_m_s: float = 1e-3, k_tol: float = 1e-7,
             max_iter: int = 60) -> PkResult:
    """p-k flutter sweep over airspeeds (docs/spec.md eq. (23)).

    Parameters
    ----------
    modal_stiffness : (n, n) Lambda = diag(omega^2) [1/s^2] of mass-normalised modes
    gaf : GafTable
        Qhh(k) of (at least) the same n modes; interpolated in k (see :mod:`vscl_rig.model.aero.gaf`).
    speeds : (nv,) airspeeds [m/s], > 0 (sorted here)
    rho : air density [kg/m^3]
    c_ref : reference chord [m] (default: the table's)
    damping_g : scalar or (n,), optional structural damping g per mode
    refine : bisection refinement of every crossing
    speed_tol_m_s, k_tol, max_iter : convergence controls

    Returns
    -------
    PkResult
        With its ``crossings``. An :class:`~vscl_rig.model.aero.gaf.ExtrapolationWarning` is issued once if
        Qhh had to be extrapolated in k; a :class:`ModelError` if the table is far too short.
    """
    speeds = check_speeds(speeds)
    solver = PkSolver(modal_stiffness, gaf, rho, c_ref=c_ref, damping_g=damping_g, k_tol=k_tol,
                      max_iter=max_iter)
    states: list[_State] = []
    for V in speeds:
        states.append(solver.solve(V, prev=states[-1] if states else None,
                                   prev2=states[-2] if len(states) > 1 else None))
    n = solver.n
    p = np.array([s.p for s in states]).T
    g = np.array([[damping_from_root(complex(p[i, j]), speeds[j], solver.c_ref) for j in range(speeds.size)]
                  for i in range(n)])
    result = PkResult(speeds_m_s=speeds, p=p, k=np.array([s.k for s in states]).T, g=g,
                      eigenvectors=np.array([s.vec for s in states]).transpose(1, 0, 2),
                      converged=np.array([s.converged for s in states]).T,
                      iterations=np.array([s.iterations for s in states]).T,
                      air_density_kg_m3=solver.rho, reference_chord_m=solver.c_ref, mach=gaf.mach)
    result.crossings = find_crossings(result, solver if refine else None, states, speed_tol_m_s)
    if solver.max_extrapolated_k is not None:
        warnings.warn(f"Qhh was extrapolated in k (up to k = {solver.max_extrapolated_k:.4g}; the table "
                      f"covers [{gaf.k_min:.4g}, {gaf.k_max:.4g}]): extend the k list", ExtrapolationWarning,
                      stacklevel=2)
    return result


def static_divergence_speed(modal_stiffness, gaf: GafTable, rho: float) -> float | None:
    """Lowest divergence speed from the static problem (Lambda - q QR(0)) x = 0 [m/s], or None.

    Independent of the p-k tracking: q_D is the smallest positive real eigenvalue of QR(0)^-1 Lambda
    (generalised eigenproblem Lambda x = q QR(0) x), V_D = sqrt(2 q_D / rho).
    """
    Lambda = np.asarray(modal_stiffness, dtype=float)
    n = Lambda.shape[0]
    qr0 = gaf.at(0.0, warn=False).real[:n, :n]
    q = scipy.linalg.eigvals(Lambda, qr0)
    q = q[np.isfinite(q) & (np.abs(q.imag) <= 1e-9 * np.abs(q)) & (q.real > 0)].real
    return float(np.sqrt(2.0 * q.min() / rho)) if q.size else None


# --------------------------------------------------------------------------- one call, config to result
@dataclass
class FlutterAnalysis:
    """Everything a flutter run produced: the structural model, the Qhh table, the p-k result, timings."""

    structural_model: StructuralModel | ModalData
    gaf: GafTable
    result: PkResult
    timings_s: dict = field(default_factory=dict)


def config_damping_g(config, n_modes: int):
    """The plate config's structural damping g for ``n_modes`` modes (None when it is zero)."""
    g = config.structural_damping_g
    values = np.atleast_1d(np.asarray(g, dtype=float))
    if not np.any(values):
        return None
    if values.size == 1:
        return float(values[0])
    if values.size < n_modes:
        raise InputError(f"structural_damping_g gives {values.size} values for {n_modes} modes")
    return values[:n_modes]


def flutter_analysis(config: PlateConfig, speeds_m_s, n_modes: int | None = None, mach: float | None = None,
                     rho: float | None = None, damping_g=None, boxes: tuple[int, int] | None = None,
                     k_list=None, method: str = "parabolic", spline: str | None = None,
                     use_cache: bool = True, structural_model: StructuralModel | ModalData | None = None,
                     refine: bool = True, kernel: str | None = None) -> FlutterAnalysis:
    """Plate config -> modes -> Qhh(k) -> p-k sweep and crossings.

    Parameters
    ----------
    config : PlateConfig
    speeds_m_s : (nv,) airspeeds [m/s]
    n_modes : structural modes (default ``config.modes``)
    mach, rho : Mach number and air density [kg/m^3] (default ``config.aero``)
    damping_g : structural damping g, scalar or per mode (default the config's ``structural_damping_g``)
    boxes : (nc, ns) DLM boxes override
    k_list : reduced frequencies of the Qhh table (default :func:`~vscl_rig.model.aero.gaf.k_list_for` the
        modes and speeds: :func:`~vscl_rig.model.aero.gaf.default_k_list` up to 1.5 omega_max c_ref / (2 V_min))
    method, spline, use_cache, kernel : see :func:`~vscl_rig.model.aero.gaf.compute_gaf` (kernel: the
        influence-matrix evaluator, default ``config.aero.kernel``)
    structural_model : reuse an already built model (its modes are used as they are)

    Returns
    -------
    FlutterAnalysis
    """
    speeds = check_speeds(speeds_m_s)
    timings = {}
    t0 = time.perf_counter()
    if structural_model is None:
        structural_model = build_structural_model(config, n_modes=n_modes)
    timings["structure_s"] = time.perf_counter() - t0
    rho = config.aero.air_density_kg_m3 if rho is None else float(rho)
    if k_list is None:
        k_list = k_list_for(structural_model.frequencies_hz, speeds, config.reference_chord_m)
    t0 = time.perf_counter()
    aero = AeroInput.from_config(config, boxes=boxes, mach=mach, kernel=kernel, method=method)
    gaf = compute_gaf(structural_model, k_list, aero, spline=spline, use_cache=use_cache)
    timings["qhh_s"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    if damping_g is None:
        damping_g = config_damping_g(config, structural_model.n_modes)
    result = pk_sweep(structural_model.modal_stiffness, gaf, speeds, rho, damping_g=damping_g, refine=refine)
    timings["pk_s"] = time.perf_counter() - t0
    return FlutterAnalysis(structural_model=structural_model, gaf=gaf, result=result, timings_s=timings)
