"""The plant model: everything the rig needs, independent of the FE and DLM code that produced it.

This object is the contract between the model toolchain (``vscl-rig build``) and the ROS 2 nodes.
It is saved to / loaded from one versioned NPZ file by :mod:`vscl_rig.model.modelfile`.

State layout (docs/spec.md eq. (28), Roger rational-function aeroelastic model with lag states)::

    x = [q (n), dq/dt (n), x_lag_1 (n), ..., x_lag_nl (n)]

with q the mass-normalised modal coordinates. Inputs ``u = [actuator voltages (n_act), tip force (1)]``
(V, N; the tip force is positive along +Z). Outputs: tip mid-point displacement (m, +Z) and the sensor
voltages (V).

Equations (docs/spec.md eqs. (27)-(28); s_bar = s*c_ref/(2V), q_dyn = rho*V^2/2)::

    Qhh(s_bar) ~ A0 + A1*s_bar + A2*s_bar^2 + sum_j A_{j+3} * s_bar/(s_bar + b_j)
    Mbar q'' = -(Lambda - q_dyn*A0) q + (rho*V*c/4)*A1 q' + q_dyn * sum_j x_j + Ba v + bf F
    x_j'     = A_{j+3} q' - (2V/c)*b_j x_j
    Mbar     = I - (rho*c^2/8)*A2

so that A(V) = A_V0 + V*A_V1 + V^2*A_V2 exactly, with constant matrices (computed once).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from functools import cached_property
from typing import Any, Protocol, runtime_checkable

import numpy as np
import scipy.linalg

from vscl_rig.errors import ModelError
from vscl_rig.model.aeroelastic.modal import ModalModel


@dataclass
class ControllerSchedule:
    """Gain-scheduled observer-based controller on the 2n-state design model, per airspeed.

    Control law ``u = -K x_hat`` (r = 0); observer ``x_hat' = A x_hat + B u + L (y - C x_hat)``.
    Arrays are stacked over the scheduled airspeeds (first axis); interpolate linearly in airspeed.

    Attributes
    ----------
    airspeeds_m_s : (m,) increasing
    design_A : (m, 2n, 2n) design-model state matrix at each airspeed
    design_B : (m, 2n, n_act) input matrix (actuator voltages)
    design_C : (n_sens, 2n) sensor output matrix (voltages)
    K : (m, n_act, 2n) state-feedback gains (V per state unit)
    L : (m, 2n, n_sens) observer gains
    """

    airspeeds_m_s: np.ndarray
    design_A: np.ndarray
    design_B: np.ndarray
    design_C: np.ndarray
    K: np.ndarray
    L: np.ndarray
    method: str = "pole_placement"

    def interpolate(self, airspeed_m_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(A, B, K, L) at an airspeed, linear between the scheduled points, clamped at the ends."""
        v = self.airspeeds_m_s
        if v.size == 1 or airspeed_m_s <= v[0]:
            i, w = 0, 0.0
        elif airspeed_m_s >= v[-1]:
            i, w = v.size - 2, 1.0
        else:
            i = int(np.searchsorted(v, airspeed_m_s) - 1)
            w = (airspeed_m_s - v[i]) / (v[i + 1] - v[i])
        if v.size == 1:
            return self.design_A[0], self.design_B[0], self.K[0], self.L[0]

        def lerp(a):
            return (1.0 - w) * a[i] + w * a[i + 1]

        return lerp(self.design_A), lerp(self.design_B), lerp(self.K), lerp(self.L)


@runtime_checkable
class AeroelasticPlant(Protocol):
    """The role of a plant model in the rig: a linear model per airspeed with the inputs, outputs and state
    layout of the module docstring (lag states after ``[q, dq/dt]``; none in the frozen-k model).

    Played by :class:`PlantModel` (the RFA model) and
    :class:`~vscl_rig.model.aeroelastic.frozen_k.FrozenKPlant`; what the plant stepper
    (:class:`~vscl_rig.rig.core.plant_sim.PlantSimulator`), :func:`initial_state` and the plant node use.
    """

    @property
    def plate_name(self) -> str: ...
    @property
    def airspeed_range_m_s(self) -> tuple[float, float]: ...
    @property
    def flutter_speed_m_s(self) -> float | None: ...
    @property
    def tip_displacement_row(self) -> np.ndarray: ...
    @property
    def tip_position_m(self) -> np.ndarray: ...
    @property
    def n_modes(self) -> int: ...
    @property
    def n_lags(self) -> int: ...
    @property
    def n_states(self) -> int: ...
    @property
    def n_actuators(self) -> int: ...
    @property
    def n_sensors(self) -> int: ...
    def check_airspeed(self, airspeed_m_s: float) -> None: ...
    def state_matrix(self, airspeed_m_s: float) -> np.ndarray: ...
    def input_matrix(self) -> np.ndarray: ...
    def output_matrix(self) -> np.ndarray: ...
    def discrete(self, airspeed_m_s: float, dt_s: float) -> tuple[np.ndarray, np.ndarray]: ...


@dataclass(frozen=True)
class ScheduleCheck:
    """What the build checked of the controller design at one scheduled airspeed (poles in 1/s)."""

    airspeed_m_s: float
    k: float
    mode: int
    open_loop_max_re: float
    design_closed_loop_max_re: float
    rfa_closed_loop_max_re: float
    sampled_radius: float  # spectral radius of the rig's sampled loop (< 1: stable)
    delay_margin_steps: int
    pbh_ctrb_min: float
    pbh_obsv_min: float
    raw_ctrb_cond: float
    max_gain_v: float


#: Why a model on modes given from outside is open loop.
MODAL_DATA_OPEN_LOOP = "its modes were given from outside, without actuator or sensor couplings"


@dataclass(frozen=True)
class BuildRecord:
    """How the model file was built and what the build verified (stored as JSON in the model file).

    Attributes
    ----------
    build_options : the :class:`~vscl_rig.model.build.BuildOptions` used (JSON values)
    rfa_max_error : largest relative error of the rational-function fit over the fitted k range
    rfa_flutter_speed_m_s : flutter speed of the RFA model itself (None: stable over the range)
    schedule_checks : one per scheduled airspeed, increasing
    closed_loop_verified_max_m_s : highest scheduled airspeed up to which the observer-based loop on the RFA
        plant is verified stable (None: not even at the lowest)
    boxes : DLM boxes (chordwise, spanwise) of the generalized forces
    mesh_convergence : the ``--boxes auto`` sequence (JSON), when used
    modal_data : where the modes came from when they were given from outside (``source``, ``sha256`` of
        the shapes and frequencies, ``modes``, ``points``; :meth:`ModalData.provenance`), else None
    """

    build_options: dict[str, Any]
    rfa_max_error: float
    rfa_flutter_speed_m_s: float | None
    schedule_checks: tuple[ScheduleCheck, ...]
    closed_loop_verified_max_m_s: float | None
    boxes: tuple[int, int] | None = None
    mesh_convergence: dict[str, Any] | None = None
    modal_data: dict[str, Any] | None = None

    def to_json(self, natural_frequencies_hz: np.ndarray) -> dict[str, Any]:
        """The model file's JSON (keys as written since format version 1, the frequencies included)."""
        return {"build_options": self.build_options, "rfa_max_error": self.rfa_max_error,
                "rfa_flutter_speed_m_s": self.rfa_flutter_speed_m_s,
                "schedule_checks": [asdict(c) for c in self.schedule_checks],
                "closed_loop_verified_max_m_s": self.closed_loop_verified_max_m_s,
                "natural_frequencies_hz": np.asarray(natural_frequencies_hz, dtype=float).tolist(),
                "boxes": None if self.boxes is None else list(self.boxes),
                "mesh_convergence": self.mesh_convergence, "modal_data": self.modal_data}

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> BuildRecord | None:
        """Inverse of :meth:`to_json`; None for the empty record of a model made without the build."""
        if not data:
            return None
        names = [f.name for f in fields(ScheduleCheck)]
        checks = tuple(ScheduleCheck(**{n: c.get(n, math.nan) for n in names})
                       for c in data.get("schedule_checks", []))
        boxes = data.get("boxes")
        return cls(build_options=dict(data.get("build_options") or {}),
                   rfa_max_error=data.get("rfa_max_error", math.nan),
                   rfa_flutter_speed_m_s=data.get("rfa_flutter_speed_m_s"), schedule_checks=checks,
                   closed_loop_verified_max_m_s=data.get("closed_loop_verified_max_m_s"),
                   boxes=None if boxes is None else (int(boxes[0]), int(boxes[1])),
                   mesh_convergence=data.get("mesh_convergence"), modal_data=data.get("modal_data"))


@dataclass(frozen=True)
class PlantModel:
    """Aeroelastic plant of one plate (see module docstring for the equations and state layout).

    A frozen record: complete when built (``vscl-rig build`` or :func:`~vscl_rig.model.modelfile.load_plant_model`);
    a changed plant is a new record (:func:`dataclasses.replace`).
    """

    modal: ModalModel  # Lambda, Ba, Cs, tip force and tip displacement rows, the plate's name
    frequencies_hz: np.ndarray  # (n,)
    tip_position_m: np.ndarray  # (2,) X, Y of the tip mid-point
    air_density_kg_m3: float
    reference_chord_m: float
    mach: float
    k_table: np.ndarray  # (nk,) reduced frequencies (k = omega*c_ref/(2V))
    qhh_table: np.ndarray  # (nk, n, n) complex
    lag_roots: np.ndarray  # (nl,) b_j > 0
    rfa_coeffs: np.ndarray  # (3 + nl, n, n) real: A0, A1, A2, A3...
    airspeed_range_m_s: tuple[float, float]  # validity of the model (RFA fitted over the k range)
    flutter_speed_m_s: float | None = None
    flutter_frequency_hz: float | None = None
    divergence_speed_m_s: float | None = None
    # 1-based p-k mode of the first flutter crossing, else of the first divergence (None: neither in range;
    # older model files lack it): the critical mode of :func:`~vscl_rig.model.aeroelastic.flutter.critical_mode`
    critical_mode: int | None = None
    voltage_limit_v: float = 1000.0
    schedule: ControllerSchedule | None = None
    pk_speeds_m_s: np.ndarray | None = None  # (nv,)
    pk_table: np.ndarray | None = None  # (n, nv, 6): V, k, g, f_hz, re_p, im_p per mode
    config_yaml: str = ""
    config_sha256: str = ""
    build: BuildRecord | None = None  # None: not made by the build (a hand-made model)
    structural_damping: np.ndarray | None = None  # (n, n) D_s = diag(g_i omega_i) [1/s] (None: undamped)

    # ------------------------------------------------------------------ the modal model's data
    @property
    def plate_name(self) -> str:
        return self.modal.name

    @property
    def modal_stiffness(self) -> np.ndarray:
        return self.modal.modal_stiffness

    @property
    def actuator_input(self) -> np.ndarray:
        return self.modal.actuator_input

    @property
    def sensor_output(self) -> np.ndarray:
        return self.modal.sensor_output

    @property
    def tip_force_input(self) -> np.ndarray:
        return self.modal.tip_force_input

    @property
    def tip_displacement_row(self) -> np.ndarray:
        return self.modal.tip_displacement_row

    @property
    def closed_loop_verified_max_m_s(self) -> float | None:
        """See :attr:`BuildRecord.closed_loop_verified_max_m_s` (None without a build record)."""
        return None if self.build is None else self.build.closed_loop_verified_max_m_s

    # ------------------------------------------------------------------ sizes and names
    @property
    def n_modes(self) -> int:
        return int(self.frequencies_hz.size)

    @property
    def n_lags(self) -> int:
        return int(self.lag_roots.size)

    @property
    def n_actuators(self) -> int:
        return self.modal.n_actuators

    @property
    def n_sensors(self) -> int:
        return self.modal.n_sensors

    @property
    def n_states(self) -> int:
        return self.n_modes * (2 + self.n_lags)

    @property
    def patches_missing(self) -> str | None:
        """Why this plate cannot have the observer-based controller (None when it can): the controller
        needs at least one actuator patch (its input) and one sensor patch (its measurement)."""
        missing = [what for what, n in (("actuator", self.n_actuators), ("sensor", self.n_sensors)) if n == 0]
        if missing and self.build is not None and self.build.modal_data is not None:
            return MODAL_DATA_OPEN_LOOP
        return f"the plate has no {' and no '.join(missing)} patch" if missing else None

    @property
    def open_loop_only(self) -> str | None:
        """Why the rig can run this model only open loop (None when it has a controller schedule)."""
        if self.schedule is not None:
            return None
        return self.patches_missing or "the model file has no controller schedule"

    @property
    def state_names(self) -> list[str]:
        n = self.n_modes
        names = [f"q{i + 1}" for i in range(n)] + [f"dq{i + 1}" for i in range(n)]
        for j in range(self.n_lags):
            names += [f"lag{j + 1}_{i + 1}" for i in range(n)]
        return names

    @property
    def input_names(self) -> list[str]:
        return [f"afc_actuator{j + 1}" for j in range(self.n_actuators)] + ["tip_force"]

    @property
    def output_names(self) -> list[str]:
        return ["tip_displacement"] + [f"afc_sensor{j + 1}" for j in range(self.n_sensors)]

    # ------------------------------------------------------------------ matrices
    @cached_property
    def _airspeed_polynomial(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(A_V0, A_V1, A_V2, B), computed once per record."""
        n, nl = self.n_modes, self.n_lags
        rho, c = self.air_density_kg_m3, self.reference_chord_m
        A0, A1, A2 = self.rfa_coeffs[0], self.rfa_coeffs[1], self.rfa_coeffs[2]
        mbar_inv = np.linalg.inv(np.eye(n) - (rho * c**2 / 8.0) * A2)  # docs/spec.md eq. (28): Mbar = I - rho c^2/8 A2
        ns = self.n_states
        AV0, AV1, AV2 = np.zeros((ns, ns)), np.zeros((ns, ns)), np.zeros((ns, ns))
        AV0[:n, n : 2 * n] = np.eye(n)
        AV0[n : 2 * n, :n] = -mbar_inv @ self.modal_stiffness
        if self.structural_damping is not None:
            AV0[n : 2 * n, n : 2 * n] = -mbar_inv @ np.asarray(self.structural_damping, dtype=float)
        AV2[n : 2 * n, :n] = mbar_inv @ (0.5 * rho * A0)
        AV1[n : 2 * n, n : 2 * n] = mbar_inv @ (0.25 * rho * c * A1)
        for j in range(nl):
            rows = slice((2 + j) * n, (3 + j) * n)
            AV2[n : 2 * n, rows] = 0.5 * rho * mbar_inv
            AV0[rows, n : 2 * n] = self.rfa_coeffs[3 + j]
            AV1[rows, rows] = -(2.0 / c) * self.lag_roots[j] * np.eye(n)
        Bq = np.zeros((ns, self.n_actuators + 1))
        Bq[n : 2 * n, : self.n_actuators] = mbar_inv @ self.actuator_input
        Bq[n : 2 * n, self.n_actuators] = mbar_inv @ self.tip_force_input
        return AV0, AV1, AV2, Bq

    def check_airspeed(self, airspeed_m_s: float) -> None:
        lo, hi = self.airspeed_range_m_s
        if not np.isfinite(airspeed_m_s) or airspeed_m_s < lo or airspeed_m_s > hi:
            raise ModelError(
                f"airspeed {airspeed_m_s!r} m/s is outside the model's range [{lo:g}, {hi:g}] m/s"
            )

    def state_matrix(self, airspeed_m_s: float) -> np.ndarray:
        """Continuous-time A(V) of the RFA model, (n_states, n_states). Refuses V outside the range."""
        self.check_airspeed(airspeed_m_s)
        AV0, AV1, AV2, _ = self._airspeed_polynomial
        return AV0 + airspeed_m_s * AV1 + airspeed_m_s**2 * AV2

    def input_matrix(self) -> np.ndarray:
        """Continuous-time B, (n_states, n_act + 1): columns actuator voltages then tip force."""
        return self._airspeed_polynomial[3]

    def output_matrix(self) -> np.ndarray:
        """C, (1 + n_sens, n_states): rows tip displacement then sensor voltages (depend on q only)."""
        n = self.n_modes
        C = np.zeros((1 + self.n_sensors, self.n_states))
        C[0, :n] = self.tip_displacement_row
        C[1:, :n] = self.sensor_output
        return C

    def discrete(self, airspeed_m_s: float, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
        """Exact zero-order-hold discretisation (Ad, Bd) at airspeed V and step dt."""
        return zoh(self.state_matrix(airspeed_m_s), self.input_matrix(), dt_s)


def zoh(A: np.ndarray, B: np.ndarray, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation: expm([[A, B], [0, 0]] dt) = [[Ad, Bd], [0, I]]."""
    nx, nu = B.shape
    aug = np.zeros((nx + nu, nx + nu))
    aug[:nx, :nx] = A
    aug[:nx, nx:] = B
    phi = scipy.linalg.expm(aug * dt_s)
    return phi[:nx, :nx], phi[:nx, nx:]


def critical_eigenvector_state(A: np.ndarray, tip_row: np.ndarray, what: str = "the state matrix") -> np.ndarray:
    """Real state along the least-stable eigenvector of ``A``, scaled to unit tip displacement.

    Parameters
    ----------
    A : (ns, ns) state matrix
    tip_row : (m,) tip displacement per state, m <= ns (the first m states; the rest contribute nothing)
    what : names ``A`` in the error

    Returns
    -------
    (ns,) real state x with ``tip_row @ x[:m] == 1``: the real part of the least-stable oscillatory
    eigenvector (of any eigenvector if none oscillates), phased so that its tip component is real and
    positive.
    """
    eigvals, eigvecs = np.linalg.eig(A)
    row = np.zeros(A.shape[0])
    row[: np.size(tip_row)] = tip_row
    oscillatory = np.abs(eigvals.imag) > 1e-9
    candidates = np.where(oscillatory)[0] if oscillatory.any() else np.arange(eigvals.size)
    i = candidates[np.argmax(eigvals[candidates].real)]
    v = eigvecs[:, i]
    tip = row @ v
    if abs(tip) < 1e-300:
        raise ModelError(f"the critical mode of {what} has no tip displacement")
    v = v * (abs(tip) / tip)  # phase so that the tip component is real and positive
    x = v.real
    return x / (row @ x)


def critical_mode_state(model: AeroelasticPlant, airspeed_m_s: float) -> np.ndarray:
    """Real state vector of the least-stable eigenvector of A(V), scaled to unit tip displacement."""
    return critical_eigenvector_state(model.state_matrix(airspeed_m_s), model.output_matrix()[0],
                                      f"the model at {airspeed_m_s:g} m/s")


def initial_state(model: AeroelasticPlant, shape: str, tip_displacement_m: float) -> np.ndarray:
    """Initial disturbance: ``shape`` 'flutter', 'modeN' or 'none', scaled to a tip displacement.

    'flutter' uses the least-stable eigenvector of A at the model's flutter speed (or at the top of
    the airspeed range if the model has none); 'modeN' displaces modal coordinate N only.
    """
    x = np.zeros(model.n_states)
    if shape == "none" or tip_displacement_m == 0:
        return x
    if shape == "flutter":
        lo, hi = model.airspeed_range_m_s
        v_ref = model.flutter_speed_m_s
        if v_ref is None or not lo <= v_ref <= hi:
            v_ref = hi
        return tip_displacement_m * critical_mode_state(model, v_ref)
    if shape.startswith("mode"):
        i = int(shape[4:]) - 1
        if not 0 <= i < model.n_modes:
            raise ModelError(f"initial_disturbance_shape={shape!r}: the model has {model.n_modes} modes")
        phi = model.tip_displacement_row[i]
        if phi == 0:
            raise ModelError(f"initial_disturbance_shape={shape!r}: mode {i + 1} has no tip displacement")
        x[i] = tip_displacement_m / phi
        return x
    raise ModelError(f"initial_disturbance_shape={shape!r}: must be 'flutter', 'modeN' or 'none'")
