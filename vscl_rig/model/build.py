"""Build the plant model file: plate config -> modes -> Qhh -> p-k -> RFA -> gain schedule.

:func:`build_plant_model` is the one function the rig's model file comes from; its result, a
:class:`~vscl_rig.model.aeroelastic.plant.PlantModel`, is saved by :mod:`vscl_rig.model.modelfile` and loaded by the
nodes without running the FE or DLM code again.

Controller schedule (docs/spec.md eqs. (26), (29)-(32)): at each scheduled airspeed V the design model is the
frozen-k aeroelastic model at (V, k_crit(V)), k_crit from the p-k solution of the critical mode (the flutter
mode if the plate flutters, else the divergence mode, else the least-damped mode), with the physical input (actuator
voltages, B = [0; Ba]) and the sensor voltages as the only measurement (C = [Cs, 0]). The state feedback
places the poles by the rig's rule (reflect unstable poles, then shift left by sigma), after the PBH
controllability and observability checks (energy-scaled).

Observer (``BuildOptions.observer``), our choice and why:

- ``"kalman_rfa"`` (default): a steady-state Kalman filter (``control.lqe``) on the RFA model itself, lag
  states included, with the rig's disturbance as process noise (white tip force, ``process_noise_n2s``) and
  the sensor noise (``sensor_noise_v2s``). The plant the controller faces has aerodynamic lag states that
  the frozen-k model lacks: a Luenberger observer built on the frozen-k model destabilises the true
  (RFA) loop above about 245 m/s on bkwd1, whereas the frozen-k gain K (padded with zeros on the lag
  states) stabilises the RFA plant under full-state feedback up to the top of the range. Pole placement
  is not a way to build the RFA observer (each lag root is an n-fold cluster of eigenvalues that one sensor
  barely sees: PBH measure ~1e-6, so placing them needs enormous gains), but the lag states are stable, so
  the model is detectable and the Kalman filter exists and is well conditioned. With the observer on
  the plant's own structure the separation principle holds: the closed-loop poles are
  eig(A - B K) and eig(A - L C), both checked at every scheduled airspeed.
- ``"luenberger_frozen_k"``: the paper-like design: a Luenberger observer by pole placement on the
  frozen-k model, poles ``observer_factor`` times further left than the controller's.

Every scheduled point is also checked by the closed-loop poles of the RFA plant under the controller
(``rfa_closed_loop_max_re``); the highest airspeed of the contiguous verified-stable range is stored.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np

from vscl_rig.errors import InputError, ModelError
from vscl_rig.model.aero.gaf import GafTable, RfaFit, fit_rfa
from vscl_rig.model.aeroelastic.convergence import mesh_convergence
from vscl_rig.model.aeroelastic.flutter import (
    FlutterAnalysis,
    PkResult,
    check_speeds,
    config_damping_g,
    flutter_analysis,
    frozen_k_state_matrix,
    structural_damping_matrix,
)
from vscl_rig.model.aeroelastic.modal import ModalModel
from vscl_rig.model.aeroelastic.plant import (
    MODAL_DATA_OPEN_LOOP,
    BuildRecord,
    ControllerSchedule,
    PlantModel,
    ScheduleCheck,
    zoh,
)
from vscl_rig.model.config import PlateConfig, config_sha256, config_yaml, load_plate_config
from vscl_rig.model.control import design as cd
from vscl_rig.model.defaults import MODEL_SPEEDS, RFA_LAGS, RIG_SIGMA_1_S, VOLTAGE_LIMIT_V
from vscl_rig.model.structure.modal_data import ModalData


@dataclass
class BuildOptions:
    """Choices of the model file that are not properties of the plate (defaults = the rig's)."""

    speeds_m_s: np.ndarray = field(default_factory=lambda: np.arange(MODEL_SPEEDS[0], MODEL_SPEEDS[1] + 1e-9,
                                                                      MODEL_SPEEDS[2]))
    n_lags: int = RFA_LAGS
    # Roger fit over k <= 3: the flutter range (k ~ 0.1-0.5) is fitted to < 3 % while every mode stays inside
    # the fitted range above about 70 m/s; fitting the whole table (k up to ~6 for 30 m/s) lets the
    # apparent-mass growth at high k dominate the least squares and moved bkwd1's RFA flutter speed by 5 %
    rfa_k_max: float = 3.0
    sigma: float = RIG_SIGMA_1_S  # 1/s: every closed-loop pole at Re <= -sigma (the rig's stability margin)
    pole_rule: str = "reflect"
    observer: str = "kalman_rfa"
    observer_factor: float = 3.0  # luenberger_frozen_k only
    observer_min_real: float = -30.0  # luenberger_frozen_k only
    # kalman_rfa noise intensities, matched to the rig's defaults: tip-force noise of 1 N rms per 1 ms step
    # (1 N^2 x 1e-3 s) and sensor noise of 5 mV rms per 1 ms sample (2.5e-5 V^2 x 1e-3 s)
    # The sensor noise of the design is detuned to 1e-5 V^2 s (0.1 V rms per 1 ms sample,
    # 20x the rig's 5 mV): with the true 2.5e-8 the filter's fastest estimation poles exceed what the rig's
    # sampled implementation (continuous observer, measurements held over 1 ms) tolerates, and the sampled
    # loop diverges; each schedule point's sampled closed loop is checked (``sampled_radius``)
    process_noise_n2s: float = 1e-3
    sensor_noise_v2s: float = 1e-5
    control_rate_hz: float = 1000.0  # the rig's step rate, for the sampled closed-loop check
    schedule_step_m_s: float = 10.0
    voltage_limit_v: float = VOLTAGE_LIMIT_V
    boxes: tuple[int, int] | None = None
    boxes_auto: bool | None = None  # None: the config's aero.boxes_auto
    kernel: str | None = None  # influence-matrix evaluator; None: the config's aero.kernel
    use_cache: bool = True
    # the flow of the model (a test point of a tunnel with another medium or pressure); None: the config's
    mach: float | None = None
    air_density_kg_m3: float | None = None

    def check(self) -> None:
        try:
            check_speeds(self.speeds_m_s, min_count=3, increasing=True)
        except InputError as exc:
            raise InputError(f"speeds_m_s: {exc}") from exc
        check_flow(self.mach, self.air_density_kg_m3)
        for name in ("sigma", "observer_factor", "schedule_step_m_s", "voltage_limit_v"):
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0:
                raise InputError(f"{name} must be > 0, got {value!r}")
        if self.observer not in ("kalman_rfa", "luenberger_frozen_k"):
            raise InputError(f"observer must be 'kalman_rfa' or 'luenberger_frozen_k', got {self.observer!r}")
        if self.n_lags < 1:
            raise InputError(f"n_lags must be >= 1, got {self.n_lags}")


def check_flow(mach: float | None, density_kg_m3: float | None,
               names: tuple[str, str] = ("mach", "air_density_kg_m3")) -> None:
    """A model flow other than the config's (None: the config's), checked before any work: InputError naming
    ``names`` (the option or field) and the value."""
    if mach is not None and not (np.isfinite(mach) and 0.0 <= mach < 1.0):
        raise InputError(f"{names[0]} {mach!r}: must be in [0, 1) (subsonic doublet lattice)")
    if density_kg_m3 is not None and not (np.isfinite(density_kg_m3) and density_kg_m3 > 0):
        raise InputError(f"{names[1]} {density_kg_m3!r}: must be > 0 kg/m^3")


@dataclass(frozen=True)
class LoopDesign:
    """An observer-based controller: u = -K x_hat, observer gain L, on the design model (A, B, C).

    Attributes
    ----------
    A, B, C : design model (frozen-k, ``[q; dq/dt]``; with ``kalman_rfa`` re-based on the RFA model)
    K : (n_act, nx) state-feedback gain, L : (nx, n_sens) observer gain (None: no observer yet)
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    K: np.ndarray
    L: np.ndarray | None


@dataclass(frozen=True)
class ScheduledDesign(LoopDesign):
    """The controller and observer designed at one scheduled airspeed (the :class:`LoopDesign` and how it
    was made).

    Attributes
    ----------
    k_red : reduced frequency of the critical p-k mode the frozen-k model is built at
    mode : that mode (1-based)
    open_loop, targets : open-loop poles of the frozen-k model and the placed poles
    observer_targets : placed observer poles (``luenberger_frozen_k``), else None
    ctrb, obsv : PBH reports of the frozen-k model
    """

    k_red: float
    mode: int
    open_loop: np.ndarray
    targets: np.ndarray
    observer_targets: np.ndarray | None
    ctrb: cd.RankReport
    obsv: cd.RankReport


@dataclass
class BuildReport:
    """What the build produced besides the model: timings and the checks it made."""

    timings_s: dict
    rfa_max_error: float
    rfa_flutter_speed_m_s: float | None
    schedule_checks: list[ScheduleCheck]
    flutter: FlutterAnalysis
    mesh_convergence: dict | None = None  # the --boxes auto sequence, when used

    @property
    def closed_loop_verified_max_m_s(self) -> float | None:
        """See :func:`verified_max_speed`."""
        return verified_max_speed(self.schedule_checks)


def design_at(modal: ModalModel, gaf: GafTable, pk: PkResult, airspeed_m_s: float, rho: float, c_ref: float,
              options: BuildOptions, structural_damping: np.ndarray | None = None) -> ScheduledDesign:
    """Frozen-k design model, state-feedback gain, checks and (``luenberger_frozen_k``) observer at one
    airspeed (see module docstring)."""
    mode, k = pk.critical_mode(airspeed_m_s)
    qhh = gaf.at(k, warn=False)
    A = frozen_k_state_matrix(modal.modal_stiffness, qhh, airspeed_m_s, k, rho, c_ref,
                              structural_damping=structural_damping, qi_over_k=gaf.qi_over_k(k, warn=False))
    n = modal.n_modes
    B = np.vstack([np.zeros((n, modal.actuator_input.shape[1])), modal.actuator_input])
    C = np.hstack([modal.sensor_output, np.zeros_like(modal.sensor_output)])
    ctrb = cd.require_controllable(A, B, f"{modal.name} at {airspeed_m_s:g} m/s")
    obsv = cd.require_observable(A, C, f"{modal.name} at {airspeed_m_s:g} m/s")
    open_loop = np.linalg.eigvals(A)
    targets = cd.target_poles(open_loop, options.sigma, options.pole_rule)
    K = cd.place_gain(A, B, targets)
    obs_targets = L = None  # kalman_rfa: the observer is built on the RFA model (rfa_observer_design)
    if options.observer == "luenberger_frozen_k":
        obs_targets = cd.observer_poles(targets, options.observer_factor, options.observer_min_real)
        L = cd.observer_gain(A, C, obs_targets)
    return ScheduledDesign(A=A, B=B, C=C, K=K, L=L, k_red=k, mode=mode + 1, open_loop=open_loop, targets=targets,
                           observer_targets=obs_targets, ctrb=ctrb, obsv=obsv)


def rfa_observer_design(plant: PlantModel, design: ScheduledDesign, airspeed_m_s: float,
                        options: BuildOptions) -> ScheduledDesign:
    """Re-base a frozen-k design on the RFA model: K padded with zeros on the lag states, Kalman observer."""
    A = plant.state_matrix(airspeed_m_s)
    B_all = plant.input_matrix()
    na = plant.n_actuators
    B, G = B_all[:, :na], B_all[:, na:]
    C = plant.output_matrix()[1:]
    K = np.zeros((na, plant.n_states))
    K[:, : design.K.shape[1]] = design.K
    L = cd.observer_gain(A, C, method="kalman", process_noise=np.eye(G.shape[1]) * options.process_noise_n2s,
                         sensor_noise=np.eye(C.shape[0]) * options.sensor_noise_v2s, noise_input=G)
    return replace(design, A=A, B=B, C=C, K=K, L=L)


def separation_poles(plant: PlantModel, design: LoopDesign, airspeed_m_s: float) -> np.ndarray:
    """Closed-loop poles of the RFA plant (with lag states) under an observer-based controller design."""
    Ap = plant.state_matrix(airspeed_m_s)
    Bp = plant.input_matrix()[:, : plant.n_actuators]
    Cp = plant.output_matrix()[1:]
    A, B, C, K, L = _design_matrices(design)
    top = np.hstack([Ap, -Bp @ K])
    bottom = np.hstack([L @ Cp, A - B @ K - L @ C])
    return np.linalg.eigvals(np.vstack([top, bottom]))


def _design_matrices(design: LoopDesign) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    if design.L is None:
        raise ModelError("the design has no observer gain L")
    return design.A, design.B, design.C, design.K, design.L


def sampled_closed_loop_radius(plant: PlantModel, design: LoopDesign, airspeed_m_s: float, rate_hz: float,
                               extra_delay_steps: int = 0) -> float:
    """Spectral radius of the rig's sampled loop: ZOH plant, the controller node's held-input observer
    (x_hat+ = Ad_o x_hat + Bd_o [u; y] with y, u of the previous sample), u = -K x_hat, and the command
    reaching the plant ``extra_delay_steps`` steps late (the observer is fed the command it sent).
    Below 1: stable."""
    dt = 1.0 / rate_hz
    Ad, Bd = plant.discrete(airspeed_m_s, dt)
    Bd = Bd[:, : plant.n_actuators]
    Cp = plant.output_matrix()[1:]
    A, B, C, K, L = _design_matrices(design)
    Ado, Bdo = zoh(A - L @ C, np.hstack([B, L]), dt)
    Bu, By = Bdo[:, : B.shape[1]], Bdo[:, B.shape[1] :]
    nx, no, na, d = Ad.shape[0], Ado.shape[0], K.shape[0], extra_delay_steps
    M = np.zeros((nx + no + d * na, nx + no + d * na))  # state: plant, estimate, delay line of commands
    M[:nx, :nx] = Ad
    M[nx : nx + no, :nx] = By @ Cp
    M[nx : nx + no, nx : nx + no] = Ado - Bu @ K
    if d == 0:
        M[:nx, nx : nx + no] = -Bd @ K
    else:
        line = nx + no
        M[line : line + na, nx : nx + no] = -K  # newest command enters the delay line
        for j in range(1, d):
            M[line + j * na : line + (j + 1) * na, line + (j - 1) * na : line + j * na] = np.eye(na)
        M[:nx, line + (d - 1) * na : line + d * na] = Bd  # the oldest reaches the plant
    return float(np.max(np.abs(np.linalg.eigvals(M))))


def delay_margin_steps(plant: PlantModel, design: LoopDesign, airspeed_m_s: float, rate_hz: float,
                       max_steps: int = 10) -> int:
    """Extra loop delay (whole steps) the sampled loop tolerates beyond the rig's one-sample design delay;
    -1 if it is unstable even without."""
    for d in range(max_steps + 1):
        if sampled_closed_loop_radius(plant, design, airspeed_m_s, rate_hz, d) >= 1.0:
            return d - 1
    return max_steps


def build_plant_model(config: PlateConfig | str | Path, options: BuildOptions | None = None,
                      progress=None, modal_data: ModalData | None = None) -> PlantModel:
    """Everything the rig needs for one plate (see module docstring); see :func:`build_with_report`."""
    return build_with_report(config, options, progress, modal_data)[0]


def build_with_report(config: PlateConfig | str | Path, options: BuildOptions | None = None,
                      progress=None, modal_data: ModalData | None = None) -> tuple[PlantModel, BuildReport]:
    """Everything the rig needs for one plate (see module docstring), and the build's report.

    Parameters
    ----------
    config : PlateConfig or path of a plate YAML
    options : BuildOptions
    progress : callable(str), optional, for progress lines
    modal_data : modes given from outside (:mod:`vscl_rig.model.structure.modal_data`) in place of the plate's
        own (on the config's planform, which still gives the boxes, the flow and the reference chord). They
        carry no actuator or sensor coupling, so the model is open loop; the tip force and displacement are
        those of the planform's tip mid-point, splined from the given shapes. The build record keeps where
        they came from (``modal_data``).

    Returns
    -------
    (PlantModel, BuildReport)
    """

    say = progress or (lambda _msg: None)
    if not isinstance(config, PlateConfig):
        config = load_plate_config(config)
    options = options or BuildOptions()
    options.check()
    timings = {}
    if modal_data is not None:
        if modal_data.config is not config and config_sha256(modal_data.config) != config_sha256(config):
            raise InputError(f"modal_data: given on plate {modal_data.config.name!r}'s planform, "
                             f"not on {config.name!r}")
        say(f"modes given from outside: {modal_data.n_modes} at {modal_data.nodes_xy.shape[0]} points "
            f"({modal_data.source or 'no source given'})")
    say(f"modes, Qhh and p-k of {config.name} ({len(options.speeds_m_s)} airspeeds)")
    fa, mesh_report = _flutter_analysis(config, options, say, modal_data)
    timings.update(fa.timings_s)
    sm, gaf, pk = fa.structural_model, fa.gaf, fa.result
    damping = structural_damping_matrix(sm.modal_stiffness, config_damping_g(config, sm.n_modes))
    modal = ModalModel.from_structural(sm)

    t0 = time.perf_counter()
    say(f"rational-function fit ({options.n_lags} lag roots)")
    rfa = fit_rfa(gaf, n_lags=options.n_lags, k_max=options.rfa_k_max)
    timings["rfa_s"] = time.perf_counter() - t0

    speeds = np.asarray(options.speeds_m_s, dtype=float)
    plant = _open_loop_plant(config, modal, fa, rfa, speeds, options, damping)

    t0 = time.perf_counter()
    say("RFA flutter speed (eigenvalues of A(V))")
    rfa_flutter = rfa_flutter_speed(plant)
    timings["rfa_flutter_s"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    schedule: ControllerSchedule | None = None
    checks: list[ScheduleCheck] = []
    why_open = MODAL_DATA_OPEN_LOOP if modal_data is not None else plant.patches_missing
    if why_open:
        say(f"no controller schedule: {why_open} (an open-loop model)")
    else:
        schedule, checks = _controller_schedule(plant, modal, gaf, pk, speeds, options, damping, say)
    timings["schedule_s"] = time.perf_counter() - t0
    record = BuildRecord(
        build_options={k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in asdict(options).items()},
        rfa_max_error=rfa.max_error, rfa_flutter_speed_m_s=rfa_flutter, schedule_checks=tuple(checks),
        closed_loop_verified_max_m_s=verified_max_speed(checks),
        boxes=(int(gaf.boxes[0]), int(gaf.boxes[1])), mesh_convergence=mesh_report,
        modal_data=None if modal_data is None else modal_data.provenance())
    # the open-loop plant served the checks above; the model handed on is a new, complete record
    plant = replace(plant, schedule=schedule, build=record)
    return plant, BuildReport(timings, rfa.max_error, rfa_flutter, checks, fa, mesh_report)


def _flutter_analysis(config: PlateConfig, options: BuildOptions, say: Callable[[str], None],
                      modal_data: ModalData | None = None) -> tuple[FlutterAnalysis, dict | None]:
    """Modes, Qhh and p-k on the options' boxes, or on the converged box mesh (with its sequence)."""
    auto = config.aero.boxes_auto if options.boxes_auto is None else options.boxes_auto
    if auto:
        convergence = mesh_convergence(config, options.speeds_m_s, base_boxes=options.boxes, progress=say,
                                       use_cache=options.use_cache, kernel=options.kernel,
                                       structural_model=modal_data, mach=options.mach,
                                       rho=options.air_density_kg_m3)
        return convergence.analysis, convergence.as_dict()
    return flutter_analysis(config, options.speeds_m_s, boxes=options.boxes, use_cache=options.use_cache,
                            kernel=options.kernel, structural_model=modal_data, mach=options.mach,
                            rho=options.air_density_kg_m3), None


def _open_loop_plant(config: PlateConfig, modal: ModalModel, fa: FlutterAnalysis, rfa: RfaFit, speeds: np.ndarray,
                     options: BuildOptions, damping: np.ndarray | None) -> PlantModel:
    """The RFA plant without its controller schedule and build record (what the schedule is checked on)."""
    sm, gaf, pk = fa.structural_model, fa.gaf, fa.result
    flutter, divergence, crossing = pk.first("flutter"), pk.first("divergence"), pk.critical_crossing()
    return PlantModel(
        modal=modal,
        frequencies_hz=sm.frequencies_hz,
        tip_position_m=sm.tip_xy,
        air_density_kg_m3=pk.air_density_kg_m3,
        reference_chord_m=pk.reference_chord_m,
        mach=gaf.mach,
        k_table=gaf.k,
        qhh_table=gaf.qhh,
        lag_roots=rfa.lag_roots,
        rfa_coeffs=rfa.coeffs,
        airspeed_range_m_s=(float(speeds[0]), float(speeds[-1])),
        flutter_speed_m_s=flutter.speed_m_s if flutter else None,
        flutter_frequency_hz=flutter.frequency_hz if flutter else None,
        divergence_speed_m_s=divergence.speed_m_s if divergence else None,
        critical_mode=crossing.mode if crossing else None,
        voltage_limit_v=options.voltage_limit_v,
        pk_speeds_m_s=pk.speeds_m_s,
        pk_table=pk.pk_table(),
        config_yaml=config_yaml(config),
        config_sha256=config_sha256(config),
        structural_damping=damping,
    )


def _controller_schedule(plant: PlantModel, modal: ModalModel, gaf, pk, speeds: np.ndarray,
                         options: BuildOptions, damping: np.ndarray | None,
                         say: Callable[[str], None]) -> tuple[ControllerSchedule, list[ScheduleCheck]]:
    """Controller and observer designs at the scheduled airspeeds, each checked on the RFA plant."""
    rho, c_ref = plant.air_density_kg_m3, plant.reference_chord_m
    sched_speeds = np.unique(np.append(np.arange(speeds[0], speeds[-1], options.schedule_step_m_s), speeds[-1]))
    say(f"controller and observer schedule at {sched_speeds.size} airspeeds")
    designs, checks = [], []
    for v in sched_speeds:
        try:
            d = design_at(modal, gaf, pk, float(v), rho, c_ref, options, structural_damping=damping)
        except ModelError as exc:
            raise ModelError(f"controller design at {v:g} m/s failed: {exc}") from exc
        if options.observer == "kalman_rfa":
            d = rfa_observer_design(plant, d, float(v), options)
        designs.append(d)
        checks.append(check_design(plant, d, float(v), options.control_rate_hz))
    schedule = ControllerSchedule(
        airspeeds_m_s=sched_speeds,
        design_A=np.stack([d.A for d in designs]),
        design_B=np.stack([d.B for d in designs]),
        design_C=designs[0].C,
        K=np.stack([d.K for d in designs]),
        L=np.stack([_design_matrices(d)[4] for d in designs]),
        method=f"pole_placement:{options.pole_rule}:sigma={options.sigma:g}+{options.observer}",
    )
    return schedule, checks


def check_design(plant: PlantModel, design: ScheduledDesign, airspeed_m_s: float, rate_hz: float) -> ScheduleCheck:
    """The build's checks of one scheduled design on the RFA plant and in the rig's sampled loop."""
    sep = separation_poles(plant, design, airspeed_m_s)
    return ScheduleCheck(
        airspeed_m_s=airspeed_m_s, k=design.k_red, mode=design.mode,
        open_loop_max_re=float(np.max(design.open_loop.real)),
        design_closed_loop_max_re=float(np.max(np.linalg.eigvals(design.A - design.B @ design.K).real)),
        rfa_closed_loop_max_re=float(np.max(sep.real)),
        sampled_radius=sampled_closed_loop_radius(plant, design, airspeed_m_s, rate_hz),
        delay_margin_steps=delay_margin_steps(plant, design, airspeed_m_s, rate_hz),
        pbh_ctrb_min=float(design.ctrb.mu.min()), pbh_obsv_min=float(design.obsv.mu.min()),
        raw_ctrb_cond=design.ctrb.raw_matrix_condition,
        max_gain_v=float(np.max(np.abs(design.K))))


def verified_max_speed(checks: list[ScheduleCheck]) -> float | None:
    """Last scheduled airspeed of the contiguous low-speed run where the RFA closed loop is stable
    (continuous poles in the left half-plane and the sampled loop's spectral radius below 1)."""
    best = None
    for c in checks:
        if c.rfa_closed_loop_max_re >= 0 or c.sampled_radius >= 1.0:
            break
        best = c.airspeed_m_s
    return best


def rfa_growth_rate(plant: PlantModel, airspeed_m_s: float) -> float:
    """max Re(eig A(V)) of the RFA model over its oscillatory/structural roots [1/s]."""
    return float(np.max(np.linalg.eigvals(plant.state_matrix(airspeed_m_s)).real))


def rfa_flutter_speed(plant: PlantModel, step_m_s: float = 2.0, tol_m_s: float = 1e-3) -> float | None:
    """Lowest airspeed where an eigenvalue of the RFA model A(V) crosses into Re > 0 (bisection)."""
    lo, hi = plant.airspeed_range_m_s
    grid = np.arange(lo, hi + 1e-9, step_m_s)
    rates = np.array([rfa_growth_rate(plant, v) for v in grid])
    # at V -> lo the aerodynamic damping makes every root stable; find the first sign change
    idx = np.flatnonzero((rates[:-1] <= 0) & (rates[1:] > 0))
    if idx.size == 0:
        return None
    a, b = float(grid[idx[0]]), float(grid[idx[0] + 1])
    while b - a > tol_m_s:
        mid = 0.5 * (a + b)
        a, b = (mid, b) if rfa_growth_rate(plant, mid) <= 0 else (a, mid)
    return 0.5 * (a + b)
