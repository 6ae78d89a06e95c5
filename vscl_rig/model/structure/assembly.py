"""Structural model of a plate: assembly, boundary conditions, electromechanical condensation, modes.

Data flow: :class:`~vscl_rig.model.config.PlateConfig` -> :func:`~vscl_rig.model.structure.mesh.build_mesh` ->
section properties at Gauss points (:mod:`~vscl_rig.model.structure.laminate`) -> element matrices
(:mod:`~vscl_rig.model.structure.element_q8_fsdt`) -> sparse K, M and piezo couplings -> modes (docs/spec.md §3) ->
:class:`StructuralModel`, which the aerodynamics, flutter and state-space modules consume.

Electromechanics (docs/spec.md eqs. (11)-(13)): one voltage DOF per patch (its electrodes connected in
parallel). With the enthalpy sign convention used here, ``Kda = Kds = integral B^T e^T / het`` (mechanical x
electric) and ``Kaa, Kss = -integral kappa11 / het^2 dV`` (negative), so that

    M u'' + Kdd u + Kda Va + Kds Vs = F,    Ksd u + Kss Vs = 0 (open-circuit sensor)
    Vs = -Kss^-1 Ksd u,    Kme = Kdd - Kds Kss^-1 Ksd  (a stiffening, rank-one per sensor patch)

exactly as docs/spec.md eq. (12) writes them. Kme is applied in the eigensolver as a low-rank update of the sparse
Kdd (Woodbury identity in the shift-invert operator), so K stays sparse.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from vscl_rig.errors import ModelError
from vscl_rig.model.config import CrankedPlanform, Mesh, PlateConfig
from vscl_rig.model.structure.element_q8_fsdt import (
    N_DOF,
    N_DOF_NODE,
    W,
    displacement_matrix,
    gauss_rule,
    physical_derivatives,
    shape_functions,
    strain_matrices,
)
from vscl_rig.model.structure.laminate import piezo_resultants, section_properties
from vscl_rig.model.structure.mesh import PlateMesh, build_mesh, inverse_bilinear_map
from vscl_rig.model.structure.thickness import gauss_planform_points, ply_thicknesses_m

FULL_ORDER = 3  # membrane, bending, coupling, mass
SHEAR_ORDER = 2  # selective reduced integration of the transverse shear (avoids shear locking)


@dataclass
class AssembledSystem:
    """Full-DOF sparse matrices and electric couplings (before boundary conditions)."""

    K: sp.csr_matrix  # (ndof, ndof) Kdd
    M: sp.csr_matrix  # (ndof, ndof)
    coupling: np.ndarray  # (ndof, n_patches) Kda / Kds columns, per volt
    capacitance: np.ndarray  # (n_patches,) -Kaa / -Kss > 0 [F]
    patch_masks: dict[str, np.ndarray]


def patch_element_masks(config: PlateConfig, mesh: PlateMesh) -> dict[str, np.ndarray]:
    """0/1 arrays (E,) of the elements whose centre lies in each patch's unit-square region."""
    masks = {}
    for patch in config.patches:
        s, t = mesh.element_center_st[:, 0], mesh.element_center_st[:, 1]
        inside = (
            (mesh.element_segment == patch.segment)
            & (s >= patch.region.s[0]) & (s <= patch.region.s[1])
            & (t >= patch.region.t[0]) & (t <= patch.region.t[1])
        )
        if not inside.any():
            raise ModelError(f"patch {patch.name!r}: region s={list(patch.region.s)}, t={list(patch.region.t)} "
                             "covers no element centre on this mesh; refine the mesh")
        masks[patch.name] = inside.astype(float)
    return masks


def element_dofs(elements: np.ndarray) -> np.ndarray:
    """(E, 40) global DOF numbers, node-major: 5 * node + component."""
    return (N_DOF_NODE * elements[:, :, None] + np.arange(N_DOF_NODE)).reshape(elements.shape[0], N_DOF)


def _gauss_point_data(config: PlateConfig, mesh: PlateMesh, xy_e: np.ndarray, masks: dict, include_patches: bool,
                      order: int):
    """Shape functions (p, 8), their X/Y derivatives (E, p, 8, 2), weights x det J (E, p), the section
    properties and the planform points of an order x order Gauss rule (variable stiffness and thickness
    laws: the properties depend on the point)."""
    pts, wts = gauss_rule(order)
    N, dN = shape_functions(pts[:, 0], pts[:, 1])
    det_j, dN_xy = physical_derivatives(xy_e, dN)
    points = gauss_planform_points(mesh, config.span_m, pts)
    return N, dN_xy, det_j * wts, section_properties(config, points, masks, include_patches), points


def assemble(config: PlateConfig, mesh: PlateMesh, include_patches: bool = True) -> AssembledSystem:
    """Vectorised assembly of Kdd, M and the piezo couplings over all elements and Gauss points."""
    xy_e = mesh.nodes_xy[mesh.elements]  # (E, 8, 2)
    masks = patch_element_masks(config, mesh) if include_patches else {}

    # full integration: membrane / bending / coupling, mass, piezo
    N, dN_xy, dv, props, points = _gauss_point_data(config, mesh, xy_e, masks, include_patches, FULL_ORDER)
    Bm, Bb, _ = strain_matrices(N, dN_xy)
    # docs/spec.md eq. (6): [N; M] = [A B; B D] [eps0; kappa]
    Ke = np.einsum("ep,epai,epab,epbj->eij", dv, Bm, props.A, Bm, optimize=True)
    KmB = np.einsum("ep,epai,epab,epbj->eij", dv, Bm, props.B, Bb, optimize=True)
    Ke += KmB + KmB.transpose(0, 2, 1)
    Ke += np.einsum("ep,epai,epab,epbj->eij", dv, Bb, props.D, Bb, optimize=True)

    # consistent mass with I0, I1, I2: T = 1/2 int I0 (u0'^2+v0'^2+w0'^2) + 2 I1 (u0' tx' + v0' ty') + I2 (tx'^2+ty'^2)
    Nu = displacement_matrix(N)  # (p, 5, 40)
    inertia = np.zeros(props.I0.shape + (5, 5))
    for c in range(3):
        inertia[..., c, c] = props.I0
    for a, b in ((0, 3), (1, 4)):
        inertia[..., a, b] = inertia[..., b, a] = props.I1
        inertia[..., b, b] = props.I2
    Me = np.einsum("ep,pai,epab,pbj->eij", dv, Nu, inertia, Nu, optimize=True)

    # selective reduced integration of the transverse shear
    Ns, dNs_xy, dv_s, props_s, _ = _gauss_point_data(config, mesh, xy_e, masks, include_patches, SHEAR_ORDER)
    _, _, Bs = strain_matrices(Ns, dNs_xy)
    Ke += np.einsum("ep,epai,epab,epbj->eij", dv_s, Bs, props_s.As, Bs, optimize=True)

    dofs = element_dofs(mesh.elements)
    ndof = N_DOF_NODE * mesh.n_nodes
    rows = np.repeat(dofs, N_DOF, axis=1).ravel()
    cols = np.tile(dofs, (1, N_DOF)).ravel()
    K = sp.csr_matrix((Ke.ravel(), (rows, cols)), shape=(ndof, ndof))
    M = sp.csr_matrix((Me.ravel(), (rows, cols)), shape=(ndof, ndof))
    K = 0.5 * (K + K.T)
    M = 0.5 * (M + M.T)

    coupling = np.zeros((ndof, len(masks)))
    capacitance = np.zeros(len(masks))
    substrate_h = np.sum(ply_thicknesses_m(config, points), axis=0) if config.laminate.has_thickness_law else None
    for j, patch in enumerate(config.patches if include_patches else []):
        n_vec, m_vec, cap_area = piezo_resultants(config, patch, substrate_h)
        m_vec = np.broadcast_to(m_vec, dv.shape + (3,))
        w_mask = dv * masks[patch.name][:, None]
        fe = np.einsum("ep,epai,a->ei", w_mask, Bm, n_vec) + np.einsum("ep,epai,epa->ei", w_mask, Bb, m_vec)
        np.add.at(coupling[:, j], dofs.ravel(), fe.ravel())
        capacitance[j] = cap_area * float(w_mask.sum())
    return AssembledSystem(K=K.tocsr(), M=M.tocsr(), coupling=coupling, capacitance=capacitance,
                           patch_masks=masks)


class ModalFrequencies:
    """What follows from mass-normalised modes' natural frequencies ``frequencies_hz`` (docs/spec.md eq.
    (15)); shared by the plate's :class:`StructuralModel` and modes given from outside
    (:class:`~vscl_rig.model.structure.modal_data.ModalData`)."""

    frequencies_hz: np.ndarray

    @property
    def n_modes(self) -> int:
        return int(self.frequencies_hz.size)

    @property
    def omega_rad_s(self) -> np.ndarray:
        return 2.0 * np.pi * self.frequencies_hz

    @property
    def modal_stiffness(self) -> np.ndarray:
        """Lambda = Phi^T Kme Phi = diag(omega^2) (docs/spec.md eq. (15)), (n, n) 1/s^2."""
        return np.diag(self.omega_rad_s**2)


@dataclass
class StructuralModel(ModalFrequencies):
    """The plate's structural model, its modes and modal matrices (docs/spec.md §3).

    DOF numbering of the full vectors: ``5 * node + [u0, v0, w0, theta_x, theta_y]``.
    Matrices named as in the paper (Kdd, Kda, Kss ...) are on the free DOFs.
    """

    config: PlateConfig
    mesh: PlateMesh
    free_dofs: np.ndarray  # (nf,) indices into the full DOF vector
    Kdd: sp.csr_matrix  # (nf, nf) mechanical stiffness
    M: sp.csr_matrix  # (nf, nf)
    Kda: np.ndarray  # (nf, n_act) actuator coupling per volt
    Kds: np.ndarray  # (nf, n_sens) sensor coupling per volt
    Kaa: np.ndarray  # (n_act, n_act) diagonal, negative
    Kss: np.ndarray  # (n_sens, n_sens) diagonal, negative
    actuator_names: list[str]
    sensor_names: list[str]
    frequencies_hz: np.ndarray  # (n,)
    phi_free: np.ndarray  # (nf, n) mass-normalised, sign-normalised
    tip_node: int
    stiffening: list[tuple[np.ndarray, float]] = field(default_factory=list)  # (vector, 1/cap) terms of Kme

    # ---------------------------------------------------------------- derived, cheap
    @property
    def nodes_xy(self) -> np.ndarray:
        return self.mesh.nodes_xy

    @property
    def elements(self) -> np.ndarray:
        return self.mesh.elements

    @property
    def n_dof(self) -> int:
        return int(N_DOF_NODE * self.mesh.n_nodes)

    @property
    def mode_shapes(self) -> np.ndarray:
        """(N*5, n) full DOF vectors (zeros on constrained DOFs)."""
        full = np.zeros((self.n_dof, self.n_modes))
        full[self.free_dofs] = self.phi_free
        return full

    @property
    def mode_w(self) -> np.ndarray:
        """(N, n) transverse displacement of every node for each mode."""
        return self.mode_shapes[W::N_DOF_NODE]

    @property
    def tip_xy(self) -> np.ndarray:
        return self.mesh.nodes_xy[self.tip_node]

    def free_index(self, node: int, component: int = W) -> int:
        dof = N_DOF_NODE * node + component
        pos = np.searchsorted(self.free_dofs, dof)
        if pos >= self.free_dofs.size or self.free_dofs[pos] != dof:
            raise ModelError(f"DOF {component} of node {node} is constrained")
        return int(pos)

    @property
    def tip_force_modal(self) -> np.ndarray:
        """Modal force of a unit +Z force at the tip mid-point, (n,) (docs/spec.md eq. (18))."""
        return self.phi_free[self.free_index(self.tip_node)].copy()

    @property
    def tip_displacement_row(self) -> np.ndarray:
        """w_tip = row @ q, (n,) (docs/spec.md eq. (18))."""
        return self.tip_force_modal

    @property
    def modal_actuator_input(self) -> np.ndarray:
        """Ba = Phi^T (-Kda), (n, n_act): modal force per actuator volt (docs/spec.md eq. (16))."""
        return -(self.phi_free.T @ self.Kda)

    @property
    def modal_sensor_output(self) -> np.ndarray:
        """Cs = -Kss^-1 Ksd Phi, (n_sens, n): sensor volts per modal coordinate (docs/spec.md eq. (17))."""
        if not self.sensor_names:
            return np.zeros((0, self.n_modes))
        return -np.linalg.solve(self.Kss, self.Kds.T @ self.phi_free)

    def Kme_matvec(self, x: np.ndarray) -> np.ndarray:
        """Kme @ x with Kme = Kdd + sum (c c^T / cap) over the condensed (open-circuit) electrodes."""
        y = self.Kdd @ x
        for vec, inv_cap in self.stiffening:
            y = y + np.outer(vec, inv_cap * (vec @ x)) if x.ndim == 2 else y + vec * (inv_cap * (vec @ x))
        return y

    def patch_coverage(self) -> dict[str, dict]:
        """Region each patch actually covers on this mesh (whole elements), against the requested one."""
        out = {}
        masks = patch_element_masks(self.config, self.mesh) if self.config.patches else {}
        for patch in self.config.patches:
            seg = patch.segment
            half = np.array([0.5 / self.mesh.nx, 0.5 / self.mesh.ny_per_segment[seg]])
            centers = self.mesh.element_center_st[masks[patch.name] > 0]
            lo, hi = (centers - half).min(axis=0), (centers + half).max(axis=0)
            out[patch.name] = {"requested_s": list(patch.region.s), "requested_t": list(patch.region.t),
                               "covered_s": [float(lo[0]), float(hi[0])], "covered_t": [float(lo[1]), float(hi[1])],
                               "exact": bool(np.allclose([lo[0], hi[0]], patch.region.s, atol=1e-9)
                                             and np.allclose([lo[1], hi[1]], patch.region.t, atol=1e-9))}
        return out

    def mode_character(self) -> list[str]:
        """Dominant character per mode, numbered by kind in frequency order: 'bending 1', 'torsion 1', ...

        In-plane when the transverse displacement is small against the in-plane one; otherwise torsion when
        the twist of the tip edge about its mid-chord exceeds its mean deflection, else bending.
        """
        shapes = self.mode_shapes
        tip = self.mesh.edge_nodes("tip")
        s_tip = self.mesh.node_st[tip, 0] - 0.5
        counts: dict[str, int] = {}
        out = []
        for i in range(self.n_modes):
            w = shapes[W::N_DOF_NODE, i]
            in_plane = np.abs(np.concatenate([shapes[0::N_DOF_NODE, i], shapes[1::N_DOF_NODE, i]])).max()
            if np.abs(w).max() < 0.1 * in_plane:
                kind = "in-plane"
            else:
                twist, mean = np.polyfit(s_tip, w[tip], 1)
                kind = "torsion" if abs(0.5 * twist) > abs(mean) else "bending"
            counts[kind] = counts.get(kind, 0) + 1
            out.append(f"{kind} {counts[kind]}")
        return out

    def shape_function_eval(self, points_xy: np.ndarray, dx: bool = False) -> sp.csr_matrix:
        """Exact FE interpolation of a nodal field (any one DOF component) at arbitrary points.

        Returns H, (P, N) sparse, so that ``field(points) = H @ nodal_values`` (e.g. ``H @ mode_w``);
        with ``dx=True`` it returns d/dX of the interpolated field. Points must lie on the plate.
        """
        points_xy = np.atleast_2d(np.asarray(points_xy, dtype=float))
        P = points_xy.shape[0]
        elem = -np.ones(P, dtype=np.int64)
        nat = np.zeros((P, 2))
        e_offset = 0
        for quad, ny in zip(self.mesh.quads, self.mesh.ny_per_segment, strict=True):
            st = inverse_bilinear_map(quad, points_xy)
            tol = 1e-9
            inside = np.all((st > -tol) & (st < 1 + tol), axis=1) & (elem < 0)
            st = np.clip(st, 0.0, 1.0)
            ex = np.minimum((st[:, 0] * self.mesh.nx).astype(np.int64), self.mesh.nx - 1)
            ey = np.minimum((st[:, 1] * ny).astype(np.int64), ny - 1)
            local = e_offset + ex * ny + ey  # element order of _segment_grid: ex-major
            xi = 2.0 * (st[:, 0] * self.mesh.nx - ex) - 1.0
            eta = 2.0 * (st[:, 1] * ny - ey) - 1.0
            elem[inside] = local[inside]
            nat[inside] = np.column_stack([xi, eta])[inside]
            e_offset += self.mesh.nx * ny
        if np.any(elem < 0):
            bad = int(np.flatnonzero(elem < 0)[0])
            raise ModelError(f"point {points_xy[bad].tolist()} is not on the plate")
        N, dN = shape_functions(nat[:, 0], nat[:, 1])
        if dx:
            xy_e = self.mesh.nodes_xy[self.mesh.elements[elem]]
            jac = np.einsum("pna,pnb->pab", dN, xy_e)
            inv = np.linalg.inv(jac)
            vals = np.einsum("pb,pnb->pn", inv[:, 0, :], dN)
        else:
            vals = N
        rows = np.repeat(np.arange(P), 8)
        cols = self.mesh.elements[elem].ravel()
        return sp.csr_matrix((vals.ravel(), (rows, cols)), shape=(P, self.mesh.n_nodes))


def plate_mass_kg(config: PlateConfig, mesh: PlateMesh, include_patches: bool = True) -> float:
    """Total mass of the plate (substrate and patches): the integral of I0 over the mesh, with the
    quadrature of the mass matrix (so it equals the rigid-translation mass of M)."""
    xy_e = mesh.nodes_xy[mesh.elements]
    masks = patch_element_masks(config, mesh) if include_patches else {}
    _, _, dv, props, _ = _gauss_point_data(config, mesh, xy_e, masks, include_patches, FULL_ORDER)
    return float(np.sum(dv * props.I0))


def constrained_dofs(mesh: PlateMesh, edges: list[str]) -> np.ndarray:
    nodes = np.unique(np.concatenate([mesh.edge_nodes(e) for e in edges]))
    return (N_DOF_NODE * nodes[:, None] + np.arange(N_DOF_NODE)).ravel()


def _woodbury_inverse(K: sp.csr_matrix, terms: list[tuple[np.ndarray, float]]) -> spla.LinearOperator:
    """Operator x -> (K + U C U^T)^-1 x, from a sparse LU of K and the Woodbury identity."""
    lu = spla.splu(K.tocsc())
    if not terms:
        return spla.LinearOperator(K.shape, matvec=lu.solve, dtype=float)
    U = np.column_stack([t[0] for t in terms])
    C_inv = np.diag([1.0 / t[1] for t in terms])
    KiU = lu.solve(U)
    small = np.linalg.inv(C_inv + U.T @ KiU)

    def solve(x):
        y = lu.solve(np.asarray(x).ravel())
        return y - KiU @ (small @ (U.T @ y))

    return spla.LinearOperator(K.shape, matvec=solve, dtype=float)


def build_structural_model(
    config: PlateConfig,
    n_modes: int | None = None,
    mesh: tuple[int, int] | None = None,
    include_patches: bool = True,
    sensor_circuit: str | None = None,
    actuator_drive: str | None = None,
) -> StructuralModel:
    """Mesh, assemble and solve the plate's first modes (docs/spec.md §1-§3).

    Parameters
    ----------
    config : validated plate configuration
    n_modes : number of modes (default ``config.modes``)
    mesh : (nx, ny) override of ``config.mesh``: ny spanwise elements over the whole span (a cranked
        planform splits them between its segments, see :meth:`PlateConfig.ny_per_segment`)
    include_patches : False removes the AFC patches (their plies and couplings)
    sensor_circuit, actuator_drive : override ``config.electrical`` ("open"/"short", "voltage"/"charge")
    """
    n_modes = int(n_modes or config.modes)
    config, fe_mesh = plate_mesh(config, mesh)
    sensor_circuit = sensor_circuit or config.electrical.sensor_circuit
    actuator_drive = actuator_drive or config.electrical.actuator_drive
    system = assemble(config, fe_mesh, include_patches)

    fixed = constrained_dofs(fe_mesh, list(config.boundary.clamped))
    free = np.setdiff1d(np.arange(system.K.shape[0]), fixed)
    Kf = system.K[free][:, free].tocsr()
    Mf = system.M[free][:, free].tocsr()
    patches = config.patches if include_patches else []
    act = [j for j, p in enumerate(patches) if p.role == "actuator"]
    sen = [j for j, p in enumerate(patches) if p.role == "sensor"]
    coupling = system.coupling[free]
    Kda, Kds = coupling[:, act], coupling[:, sen]
    Kaa = -np.diag(system.capacitance[act]) if act else np.zeros((0, 0))
    Kss = -np.diag(system.capacitance[sen]) if sen else np.zeros((0, 0))

    # docs/spec.md eq. (13): Kme = Kdd - Kds Kss^-1 Ksd (open-circuit sensors; charge-driven actuators likewise)
    stiffening = []
    if sensor_circuit == "open":
        stiffening += [(Kds[:, i], -1.0 / Kss[i, i]) for i in range(len(sen))]
    if actuator_drive == "charge":
        stiffening += [(Kda[:, i], -1.0 / Kaa[i, i]) for i in range(len(act))]
    eigval, eigvec = _lowest_modes(Kf, Mf, stiffening, n_modes, free)
    return StructuralModel(
        config=config, mesh=fe_mesh, free_dofs=free, Kdd=Kf, M=Mf, Kda=Kda, Kds=Kds, Kaa=Kaa, Kss=Kss,
        actuator_names=[patches[j].name for j in act], sensor_names=[patches[j].name for j in sen],
        frequencies_hz=np.sqrt(eigval) / (2.0 * np.pi), phi_free=eigvec, tip_node=fe_mesh.tip_mid_node(),
        stiffening=stiffening,
    )


def plate_mesh(config: PlateConfig, mesh: tuple[int, int] | None = None) -> tuple[PlateConfig, PlateMesh]:
    """The config with the (nx, ny) mesh override applied, and its mesh: what :func:`plate_mass_kg` needs,
    without the assembly and the eigensolution of :func:`build_structural_model`."""
    config = _with_mesh(config, mesh)
    return config, build_mesh(config.quads(), config.mesh.nx, config.ny_per_segment())


def _with_mesh(config: PlateConfig, mesh: tuple[int, int] | None) -> PlateConfig:
    """The config with the (nx, ny) mesh override applied (ny over the whole span: a cranked planform
    splits it between its segments, replacing their own counts)."""
    if mesh is None:
        return config
    ny_list = config.ny_per_segment(int(mesh[1]))
    changes: dict[str, Any] = {"mesh": Mesh(nx=mesh[0], ny=ny_list[0] if len(ny_list) == 1 else None)}
    if len(ny_list) > 1 and isinstance(config.planform, CrankedPlanform):
        segments = [dict(seg.model_dump(), ny=n) for seg, n in zip(config.planform.segments, ny_list, strict=True)]
        changes["planform"] = dict(config.planform.model_dump(), segments=segments)
    return config.with_overrides(**changes)


def _lowest_modes(Kf: sp.csr_matrix, Mf: sp.csr_matrix, stiffening: list[tuple[np.ndarray, float]], n_modes: int,
                  free: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The n_modes lowest eigenpairs of (Kdd + stiffening, M): eigenvalues ascending, vectors
    mass-normalised (docs/spec.md eq. (14)) with the largest transverse displacement positive."""
    n_free = free.size
    if n_modes >= n_free - 1:
        raise ModelError(f"modes = {n_modes} is too many for a mesh with {n_free} free DOFs")
    op_inv = _woodbury_inverse(Kf, stiffening)
    K_op = spla.LinearOperator(Kf.shape, matvec=lambda x: _kme(Kf, stiffening, x), dtype=float)
    rng = np.random.default_rng(0)  # deterministic ARPACK start vector
    try:
        eigval, eigvec = spla.eigsh(K_op, k=n_modes, M=Mf, sigma=0.0, which="LM", OPinv=op_inv,
                                    v0=rng.standard_normal(n_free), tol=1e-12)
    except (spla.ArpackError, RuntimeError) as exc:
        raise ModelError(f"eigensolver failed ({exc}); is the plate clamped?") from exc
    order = np.argsort(eigval)
    eigval, eigvec = eigval[order], eigvec[:, order]
    if np.any(eigval <= 0):
        raise ModelError(f"non-positive eigenvalue {eigval.min():.3g}: the plate is not restrained")
    eigvec /= np.sqrt(np.einsum("ij,ij->j", eigvec, Mf @ eigvec))
    w_rows = np.flatnonzero(free % N_DOF_NODE == W)
    idx = w_rows[np.argmax(np.abs(eigvec[w_rows]), axis=0)]
    eigvec *= np.sign(eigvec[idx, np.arange(n_modes)])
    return eigval, eigvec


def _kme(K: sp.csr_matrix, terms: list[tuple[np.ndarray, float]], x: np.ndarray) -> np.ndarray:
    y = K @ x
    for vec, inv_cap in terms:
        y = y + vec * (inv_cap * (vec @ x))
    return y
