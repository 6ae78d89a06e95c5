"""Natural modes given from outside the plate model: another code's FE modes or a ground vibration test.

The usual practice for a real test article is to fly the doublet lattice on the article's own modes, not on
a model rebuilt from its drawings: a flutter analysis needs only the natural frequencies, the mode shapes
(transverse displacement w at scattered points of the planform) and the generalised masses. A
:class:`ModalData` carries those and stands in for the plate's
:class:`~vscl_rig.model.structure.assembly.StructuralModel` in
:func:`~vscl_rig.model.aeroelastic.flutter.flutter_analysis` and
:func:`~vscl_rig.model.aeroelastic.convergence.mesh_convergence`: the plate config still gives the planform,
the boxes, the Mach number and density and the reference chord; the modes are splined onto the boxes by the
infinite-plate spline (:mod:`vscl_rig.model.aero.spline`, the ``ips`` method; there are no element shape
functions to interpolate with).

File format (JSON, :func:`load_modal_data`)::

    {"source": "...", "nodes_xy_m": [[x, y], ...],
     "modes": [{"frequency_hz": f, "generalized_mass_kg": m, "w_m": [w at every node]}, ...]}

``w_m`` is in metres per unit modal coordinate and ``generalized_mass_kg`` the modal mass of that shape, so
any normalisation of the shapes is accepted; the shapes are mass-normalised here (docs/spec.md section 3:
``q'' + Lambda q = ...`` with unit modal masses). :func:`read_mbdyn_fem` reads MBDyn's modal data file (the
exchange format of its ``modal`` joint, written from Nastran and other FE codes), from which
:func:`modal_data_from_mbdyn` builds the same object.

Hand-written because no library on PyPI reads MBDyn's format or couples external modes to panelaero's boxes;
the spline itself is :func:`~vscl_rig.model.aero.spline.infinite_plate_spline`.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vscl_rig.errors import ConfigError
from vscl_rig.model.config import PlateConfig, planform_quads
from vscl_rig.model.structure.assembly import ModalFrequencies

#: Nodes may lie this fraction of the planform's size outside it (rounded coordinates of another code).
OUTSIDE_TOLERANCE = 0.01


@dataclass(frozen=True)
class ModalData(ModalFrequencies):
    """Natural modes of a plate given from outside, on the plate config's planform.

    Attributes
    ----------
    config : PlateConfig
        The planform, the aerodynamic input and the reference quantities (its material and mesh are not used).
    nodes_xy : (N, 2) points of the planform where the shapes are given [m]
    mode_w : (N, n) transverse displacement of every node per mode, mass-normalised [m / sqrt(kg)]
    frequencies_hz : (n,) natural frequencies [Hz]
    source : where the modes come from (free text, reported)
    """

    config: PlateConfig
    nodes_xy: np.ndarray
    mode_w: np.ndarray
    frequencies_hz: np.ndarray
    source: str = ""

    # ----------------------------------------------------------- what the rig's plant model needs
    # (the same names as StructuralModel's, so that ModalModel.from_structural takes either)

    @property
    def tip_xy(self) -> np.ndarray:
        """The mid-point of the planform's tip edge [m] (where the plate model's tip node is): the rig's tip
        force acts and its tip displacement is measured there."""
        quad = planform_quads(self.config.planform)[-1]  # root-leading, root-trailing, tip-trailing, tip-leading
        return 0.5 * (quad[2] + quad[3])

    @property
    def tip_displacement_row(self) -> np.ndarray:
        """w_tip = row @ q, (n,): the shapes splined to :attr:`tip_xy` (infinite-plate spline, as to the boxes)."""
        from vscl_rig.model.aero.spline import infinite_plate_spline

        return (infinite_plate_spline(self.nodes_xy, self.tip_xy[None, :]) @ self.mode_w)[0]

    @property
    def tip_force_modal(self) -> np.ndarray:
        """Modal force of a unit +Z tip force, (n,): the tip displacement row (mass-normalised shapes)."""
        return self.tip_displacement_row

    @property
    def modal_actuator_input(self) -> np.ndarray:
        """(n, 0): modes given from outside carry no actuator coupling (the model is open loop)."""
        return np.zeros((self.n_modes, 0))

    @property
    def modal_sensor_output(self) -> np.ndarray:
        """(0, n): nor any sensor coupling."""
        return np.zeros((0, self.n_modes))

    def provenance(self) -> dict:
        """Where the modes came from, for a model file's build record: the source text, the modes and points,
        and the SHA-256 of the points, the mass-normalised shapes and the frequencies (float64 bytes)."""
        import hashlib

        digest = hashlib.sha256()
        for array in (self.nodes_xy, self.mode_w, self.frequencies_hz):
            digest.update(np.ascontiguousarray(array, dtype=np.float64).tobytes())
        return {"source": self.source, "modes": self.n_modes, "points": int(self.nodes_xy.shape[0]),
                "frequencies_hz": self.frequencies_hz.tolist(), "sha256": digest.hexdigest()}

    def truncated(self, n_modes: int) -> ModalData:
        """The first ``n_modes`` modes."""
        if not 1 <= n_modes <= self.n_modes:
            raise ConfigError(f"modes: {n_modes} asked, the modal data have {self.n_modes}")
        return ModalData(self.config, self.nodes_xy, self.mode_w[:, :n_modes], self.frequencies_hz[:n_modes],
                         self.source)


def modal_data(config: PlateConfig, nodes_xy, mode_w, frequencies_hz, generalized_mass_kg=None,
               source: str = "", where: str = "modal data") -> ModalData:
    """Checked :class:`ModalData` from plain arrays.

    Parameters
    ----------
    config : PlateConfig
    nodes_xy : (N, 2) [m]
    mode_w : (N, n) transverse displacement per mode [m per unit modal coordinate]
    frequencies_hz : (n,) [Hz]
    generalized_mass_kg : (n,), optional
        Modal mass of each given shape; the shapes are divided by its square root. Default: the shapes are
        already mass-normalised.
    source : free text
    where : names the input in error messages (e.g. the file)

    Raises
    ------
    ConfigError
        Naming the field and the offending value: non-finite or non-positive numbers, mismatched sizes,
        repeated nodes, nodes outside the planform, fewer than three nodes off one line, a zero shape.
    """
    xy = np.asarray(nodes_xy, dtype=float)
    w = np.asarray(mode_w, dtype=float)
    f = np.atleast_1d(np.asarray(frequencies_hz, dtype=float))
    if xy.ndim != 2 or xy.shape[1] != 2:
        raise ConfigError(f"{where}: nodes_xy_m must be a list of [x, y] pairs, got shape {xy.shape}")
    if w.ndim != 2 or w.shape[0] != xy.shape[0]:
        raise ConfigError(f"{where}: every mode needs w_m at all {xy.shape[0]} nodes, got shape {w.shape} "
                          "(nodes x modes)")
    if f.shape != (w.shape[1],) or f.size == 0:
        raise ConfigError(f"{where}: {f.size} frequencies for {w.shape[1]} mode shapes")
    _check_finite(xy, f"{where}: nodes_xy_m")
    _check_finite(w, f"{where}: w_m")
    _check_positive(f, where, "frequency_hz")
    if generalized_mass_kg is not None:
        m = np.atleast_1d(np.asarray(generalized_mass_kg, dtype=float))
        if m.shape != f.shape:
            raise ConfigError(f"{where}: {m.size} generalized masses for {f.size} modes")
        _check_positive(m, where, "generalized_mass_kg")
        w = w / np.sqrt(m)
    for i in range(w.shape[1]):
        if not np.any(w[:, i]):
            raise ConfigError(f"{where}: modes[{i}].w_m is zero at every node")
    _check_nodes(xy, config, where)
    return ModalData(config, xy, w, f, source)


def _check_positive(values: np.ndarray, where: str, field: str) -> None:
    """Every mode's ``field`` a finite number > 0."""
    for i, value in enumerate(values):
        if not np.isfinite(value) or value <= 0.0:
            raise ConfigError(f"{where}: modes[{i}].{field} = {float(value)!r}: must be a positive number")


def _check_finite(values: np.ndarray, field: str) -> None:
    bad = np.argwhere(~np.isfinite(values))
    if bad.size:
        index = tuple(int(i) for i in bad[0])
        raise ConfigError(f"{field}{list(index)} = {float(values[index])!r}: not a finite number")


def _check_nodes(xy: np.ndarray, config: PlateConfig, where: str) -> None:
    """At least three nodes off one line, no node twice, every node on the planform (within tolerance)."""
    if xy.shape[0] < 3:
        raise ConfigError(f"{where}: {xy.shape[0]} nodes: the spline needs at least 3 off one line")
    centred = xy - xy.mean(axis=0)
    if np.linalg.matrix_rank(centred, tol=1e-9 * max(1.0, float(np.abs(centred).max()))) < 2:
        raise ConfigError(f"{where}: all {xy.shape[0]} nodes lie on one line: the spline needs an area")
    order = np.lexsort((xy[:, 1], xy[:, 0]))
    same = np.all(np.abs(np.diff(xy[order], axis=0)) <= 1e-9, axis=1)
    if np.any(same):
        k = int(np.argmax(same))
        a, b = sorted((int(order[k]), int(order[k + 1])))
        raise ConfigError(f"{where}: nodes {a} and {b} are both at {xy[a].tolist()} m (a repeated node makes the "
                          "spline singular; give each point once)")
    quads = planform_quads(config.planform)
    size = float(np.ptp(np.vstack(quads), axis=0).max())
    outside = np.min(np.stack([_outside_distance(xy, q) for q in quads]), axis=0)
    worst = int(np.argmax(outside))
    if outside[worst] > OUTSIDE_TOLERANCE * size:
        raise ConfigError(f"{where}: node {worst} at {xy[worst].tolist()} m is {outside[worst]:.4g} m outside the "
                          f"planform of {config.name} (allowed {OUTSIDE_TOLERANCE * size:.3g} m): the modes "
                          "and the plate config do not describe the same wing")


def _outside_distance(points: np.ndarray, quad: np.ndarray) -> np.ndarray:
    """Distance of each point outside a convex counter-clockwise quadrilateral (0 inside)."""
    a = quad
    b = np.roll(quad, -1, axis=0)
    edge = b - a
    normal = np.stack([edge[:, 1], -edge[:, 0]], axis=1) / np.linalg.norm(edge, axis=1)[:, None]  # outward
    signed = np.einsum("pek,ek->pe", points[:, None, :] - a[None, :, :], normal)
    return np.maximum(signed.max(axis=1), 0.0)


def load_modal_data(path, config: PlateConfig) -> ModalData:
    """:class:`ModalData` from a JSON file (format in the module docstring)."""
    path = Path(path)
    try:
        raw = json.loads(path.read_text())
    except OSError as exc:
        raise ConfigError(f"modal data {path}: cannot be read ({exc.strerror or exc})") from exc
    except json.JSONDecodeError as exc:
        raise ConfigError(f"modal data {path}: not JSON (line {exc.lineno}: {exc.msg})") from exc
    where = f"modal data {path}"
    if not isinstance(raw, dict):
        raise ConfigError(f"{where}: the file must hold an object with nodes_xy_m and modes")
    for key in ("nodes_xy_m", "modes"):
        if key not in raw:
            raise ConfigError(f"{where}: missing field {key!r}")
    modes = raw["modes"]
    if not isinstance(modes, list) or not modes:
        raise ConfigError(f"{where}: modes must be a non-empty list")
    for i, mode in enumerate(modes):
        if not isinstance(mode, dict):
            raise ConfigError(f"{where}: modes[{i}] must be an object with frequency_hz and w_m")
        for key in ("frequency_hz", "w_m"):
            if key not in mode:
                raise ConfigError(f"{where}: modes[{i}] has no {key!r}")
        n_nodes = len(raw["nodes_xy_m"]) if isinstance(raw["nodes_xy_m"], list) else None
        if not isinstance(mode["w_m"], list) or (n_nodes is not None and len(mode["w_m"]) != n_nodes):
            got = len(mode["w_m"]) if isinstance(mode["w_m"], list) else type(mode["w_m"]).__name__
            raise ConfigError(f"{where}: modes[{i}].w_m must list w at every one of the {n_nodes} nodes, got {got}")
    masses = [m.get("generalized_mass_kg") for m in modes]
    if any(m is None for m in masses) and not all(m is None for m in masses):
        raise ConfigError(f"{where}: give generalized_mass_kg for every mode or for none (then the shapes are "
                          "taken as mass-normalised)")
    try:
        w = np.array([m["w_m"] for m in modes], dtype=float).T
        f = np.array([m["frequency_hz"] for m in modes], dtype=float)
        xy = np.array(raw["nodes_xy_m"], dtype=float)
        mass = None if masses[0] is None else np.array(masses, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{where}: nodes_xy_m, w_m, frequency_hz and generalized_mass_kg must be numbers "
                          f"of consistent lengths ({exc})") from exc
    return modal_data(config, xy, w, f, mass, source=str(raw.get("source", path)), where=where)


@dataclass(frozen=True)
class MbdynModalFile:
    """The records of an MBDyn modal data file that a flutter analysis uses.

    Attributes
    ----------
    node_labels : (N,) int
    xyz_m : (N, 3) node coordinates (the file's length unit)
    shapes : (N, 6, n) per node and mode: the three displacements and three rotations
    modal_mass, modal_stiffness : (n, n)
    """

    node_labels: np.ndarray
    xyz_m: np.ndarray
    shapes: np.ndarray
    modal_mass: np.ndarray
    modal_stiffness: np.ndarray

    @property
    def frequencies_hz(self) -> np.ndarray:
        """From the diagonals of the modal mass and stiffness (the file's modes are uncoupled)."""
        return np.sqrt(np.diag(self.modal_stiffness) / np.diag(self.modal_mass)) / (2.0 * np.pi)


def read_mbdyn_fem(path) -> MbdynModalFile:
    """Read an MBDyn modal data file (``.fem``: record groups 1, 2, 5-10; MBDyn input manual, modal joint).

    Group 1 gives the node and mode counts; group 2 the node labels; 5-7 the X, Y, Z coordinates; 8 the
    mode shapes (per mode, six components per node); 9 and 10 the modal mass and stiffness matrices. Lines
    starting with ``**`` are comments; values are free format across lines.
    """
    path = Path(path)
    try:
        lines = path.read_text().splitlines()
    except OSError as exc:
        raise ConfigError(f"MBDyn modal file {path}: cannot be read ({exc.strerror or exc})") from exc
    groups: dict[int, list[str]] = {}
    current = None
    for line in lines:
        if line.lstrip().startswith("**"):
            match = re.search(r"RECORD GROUP\s+(\d+)", line)
            if match:
                current = int(match.group(1))
                groups[current] = []
            continue
        if current is not None:
            groups[current].extend(line.split())
    where = f"MBDyn modal file {path}"
    for g in (1, 2, 5, 6, 7, 8, 9, 10):
        if g not in groups:
            raise ConfigError(f"{where}: record group {g} is missing")
    try:
        header = groups[1]
        n_nodes, n_modes = int(header[1]), int(header[2])
        labels = np.array([int(v) for v in groups[2]])
        xyz = np.stack([np.array(groups[g], dtype=float) for g in (5, 6, 7)], axis=1)
        shapes = np.array(groups[8], dtype=float)
        mass = np.array(groups[9], dtype=float)
        stiffness = np.array(groups[10], dtype=float)
    except (IndexError, ValueError) as exc:
        raise ConfigError(f"{where}: a record is not numeric or too short ({exc})") from exc
    expected = {"node labels (group 2)": (labels.size, n_nodes),
                "coordinates (groups 5-7)": (xyz.shape[0], n_nodes),
                "mode shapes (group 8)": (shapes.size, 6 * n_nodes * n_modes),
                "modal mass (group 9)": (mass.size, n_modes**2),
                "modal stiffness (group 10)": (stiffness.size, n_modes**2)}
    for name, (got, want) in expected.items():
        if got != want:
            raise ConfigError(f"{where}: {name} has {got} values, the header ({n_nodes} nodes, {n_modes} modes) "
                              f"needs {want}")
    return MbdynModalFile(node_labels=labels, xyz_m=xyz,
                          shapes=shapes.reshape(n_modes, n_nodes, 6).transpose(1, 2, 0),
                          modal_mass=mass.reshape(n_modes, n_modes),
                          modal_stiffness=stiffness.reshape(n_modes, n_modes))


def modal_data_from_mbdyn(fem: MbdynModalFile, config: PlateConfig, source: str = "") -> ModalData:
    """:class:`ModalData` from an MBDyn modal file whose Z axis is the plate's normal (w = the Z component).

    The file's modal masses must be diagonal (uncoupled modes): the shapes are divided by the square roots of
    their diagonal.
    """
    m = fem.modal_mass
    off = m - np.diag(np.diag(m))
    if np.abs(off).max() > 1e-9 * np.abs(np.diag(m)).max():
        raise ConfigError("MBDyn modal file: its modal mass matrix is not diagonal; only uncoupled modes are read")
    return modal_data(config, fem.xyz_m[:, :2], fem.shapes[:, 2, :], fem.frequencies_hz, np.diag(m),
                      source=source, where="MBDyn modal file")
