"""Observer-based gain-scheduled controller law, as the rig's controller node runs it (no ROS).

docs/spec.md eqs. (29), (32): ``u = -K(V) x_hat`` saturated at +/- ``voltage_limit_v``; the observer
``x_hat' = (A - L C) x_hat + B u + L y`` runs on the design model of the schedule (the RFA model
with its lag states by default, see :mod:`vscl_rig.model.build`),
with u (the applied, saturated command) and y held over each sample interval, discretised exactly
(ZOH) over the actual interval between sensor stamps. The schedule (A, B, K, L) is interpolated in
airspeed (``ControllerSchedule.interpolate``) at the airspeed quantised to ``airspeed_quantum_m_s``.
When disabled the command is 0 V and the observer keeps running with u = 0 (bumpless enabling).

Two ways to drive it, the same law:

- :meth:`ObserverController.update` (offline simulations): the command for the interval that starts
  at the sample time t_k. It uses the data up to t_(k-1) only (the observer is in predictor form).
- :meth:`ObserverController.command_after` (the rig): the command computed from the sample at t_k for
  the next interval, which starts at t_(k+1) (one-sample computational delay, like a DAC written
  at the next tick). The rig's plant applies a command stamped t_k from its first step after t_k,
  so the controller node can answer each sample as soon as it arrives and the loop has a whole step
  of slack. With uniform sampling the two give the same commands: ``command_after`` at t_k equals
  ``update`` at t_(k+1) when the airspeed passed at t_k is the one passed to ``update`` at t_(k+1)
  (test_observer).
"""

from __future__ import annotations

import functools

import numpy as np
from numpy.typing import ArrayLike

from vscl_rig.errors import ModelError
from vscl_rig.model.aeroelastic.plant import ControllerSchedule, zoh


def quantise(airspeed_m_s: float, quantum_m_s: float) -> float:
    """The airspeed rounded to a multiple of ``quantum_m_s`` (0: unchanged): the key of the cached
    discretisations of the plant and of the observer, which must agree."""
    return airspeed_m_s if quantum_m_s <= 0 else round(airspeed_m_s / quantum_m_s) * quantum_m_s


class ObserverController:
    """Discrete-time emulation of the continuous observer + state feedback.

    Parameters
    ----------
    schedule : ControllerSchedule
    voltage_limit_v : float
        Saturation of each actuator voltage, +/- V.
    airspeed_quantum_m_s : float
        Resolution of the cached discretisations (0: exact).
    reset_gap_s : float
        A gap between samples longer than this resets the estimate to zero (after a sensor outage
        the held-input propagation is meaningless).
    """

    def __init__(self, schedule: ControllerSchedule, voltage_limit_v: float = 1000.0,
                 airspeed_quantum_m_s: float = 0.01, reset_gap_s: float = 0.1, cache_size: int = 4096):
        if schedule is None:
            raise ModelError("the model file has no controller schedule (rebuild it with `vscl-rig build`)")
        self.schedule = schedule
        self.voltage_limit_v = float(voltage_limit_v)
        self.airspeed_quantum_m_s = float(airspeed_quantum_m_s)
        self.reset_gap_ns = int(reset_gap_s * 1e9)
        self.n_design = schedule.design_A.shape[-1]
        self.n_actuators = schedule.design_B.shape[-1]
        self.n_sensors = schedule.design_C.shape[0]
        # least-recently-used caches keyed by the quantised airspeed (functools: no hand-written LRU)
        self._observer_step_at = functools.lru_cache(maxsize=cache_size)(self._observer_discretisation)
        self._gain_at = functools.lru_cache(maxsize=cache_size)(self._interpolated_gain)
        self.saturated_samples = 0
        self.max_abs_unsaturated_v = 0.0
        self.resets = 0
        self.reset()

    def reset(self) -> None:
        self.x_hat = np.zeros(self.n_design)
        self._t_prev_ns: int | None = None
        self._u_prev = np.zeros(self.n_actuators)
        self._y_prev = np.zeros(self.n_sensors)
        self._v_prev = 0.0
        # command_after: the command published at the last sample (applied from the next one on),
        # its airspeed, and the prediction made with it (reused when the next interval is nominal)
        self._u_next = np.zeros(self.n_actuators)
        self._v_next: float | None = None
        self._predicted: tuple[int, np.ndarray] | None = None

    def _quantised(self, airspeed_m_s: float) -> float:
        return quantise(airspeed_m_s, self.airspeed_quantum_m_s)

    def _observer_step(self, airspeed_m_s: float, dt_ns: int) -> tuple[np.ndarray, np.ndarray]:
        return self._observer_step_at(self._quantised(airspeed_m_s), dt_ns)

    def _observer_discretisation(self, airspeed_m_s: float, dt_ns: int) -> tuple[np.ndarray, np.ndarray]:
        A, B, _, L = self.schedule.interpolate(airspeed_m_s)
        C = self.schedule.design_C
        return zoh(A - L @ C, np.hstack([B, L]), dt_ns * 1e-9)  # x_hat' = (A-LC) x_hat + B u + L y

    def _interpolated_gain(self, airspeed_m_s: float) -> np.ndarray:
        return self.schedule.interpolate(airspeed_m_s)[2]

    def _propagate(self, x_hat: np.ndarray, airspeed_m_s: float, dt_ns: int, u: np.ndarray,
                   y: np.ndarray) -> np.ndarray:
        Ad, Bd = self._observer_step(airspeed_m_s, dt_ns)
        return Ad @ x_hat + Bd @ np.concatenate([u, y])

    def resets_at(self, t_ns: int) -> bool:
        """Whether a sample at ``t_ns`` comes after a gap that resets the estimate (see ``reset_gap_s``)."""
        return self._t_prev_ns is not None and t_ns - self._t_prev_ns > self.reset_gap_ns

    def _advance_to(self, t_ns: int) -> bool:
        """Propagate the estimate exactly from the last sample to ``t_ns`` with the inputs held
        since (reusing the last prediction when it was made for this interval); a gap longer than
        ``reset_gap_ns`` resets instead. True if the estimate advanced."""
        if self._t_prev_ns is None:
            return False
        dt_ns = t_ns - self._t_prev_ns
        if dt_ns > self.reset_gap_ns:
            self.resets += 1
            self.reset()
            return False
        if dt_ns <= 0:
            return False
        if self._predicted is not None and self._predicted[0] == dt_ns:
            self.x_hat = self._predicted[1]  # the prediction of the last sample, same inputs
        else:
            self.x_hat = self._propagate(self.x_hat, self._v_prev, dt_ns, self._u_prev, self._y_prev)
        return True

    def _saturate(self, u_raw: np.ndarray, enabled: bool, authority: float = 1.0) -> np.ndarray:
        self.max_abs_unsaturated_v = max(self.max_abs_unsaturated_v, float(np.abs(u_raw).max()))
        u = u_raw.clip(-self.voltage_limit_v, self.voltage_limit_v)
        if (u != u_raw).any():
            self.saturated_samples += 1
        if not enabled:
            u = np.zeros_like(u)
        elif authority != 1.0:
            u = u * min(max(float(authority), 0.0), 1.0)
        if not np.isfinite(u).all():  # a diverged estimate never reaches the actuator
            self.resets += 1
            self.reset()
            u = np.zeros(self.n_actuators)
        return u

    def gain(self, airspeed_m_s: float) -> np.ndarray:
        """K at the quantised airspeed (cached like the discretisations)."""
        return self._gain_at(self._quantised(airspeed_m_s))

    def update(self, t_ns: int, y_v: ArrayLike, airspeed_m_s: float, enabled: bool = True) -> np.ndarray:
        """Process the sensor sample at ``t_ns``; return the saturated command (n_act,) in V for the
        interval starting at ``t_ns`` (``airspeed_m_s`` is the airspeed over that interval)."""
        y = self._checked(y_v)
        self._advance_to(t_ns)
        u = self._saturate(-self.gain(airspeed_m_s) @ self.x_hat, enabled)  # docs/spec.md eq. (29), r = 0
        self._t_prev_ns, self._u_prev, self._y_prev, self._v_prev = t_ns, u, y, airspeed_m_s
        return u

    def command_after(self, t_ns: int, y_v: ArrayLike, airspeed_m_s: float, period_ns: int,
                      enabled: bool = True, authority: float = 1.0) -> np.ndarray:
        """Process the sample at ``t_ns``; return the command for the next interval.

        The command is applied from ``t_ns + period_ns`` on, at the airspeed ``airspeed_m_s``; over
        ``[t_ns, t_ns + period_ns)`` the plant applies the command returned for the previous sample
        (zero before the first). The estimate is propagated exactly over the actual interval between
        samples (a late or skipped sample is handled) and predicted over ``period_ns``.
        ``authority`` (0-1) scales the saturated command (a bumpless engagement ramps it in); the
        observer propagates with the command actually returned.
        """
        y = self._checked(y_v)
        period_ns = int(period_ns)
        if period_ns <= 0:
            raise ModelError(f"period_ns={period_ns}: must be > 0")
        if self._advance_to(t_ns):
            # what the plant applies from t on
            self._u_prev = self._u_next
            self._v_prev = self._v_prev if self._v_next is None else self._v_next
        if self._t_prev_ns is None:  # first sample: 0 V, at the airspeed of now, until our first command
            self._u_prev, self._v_prev = np.zeros(self.n_actuators), airspeed_m_s
        x_next = self._propagate(self.x_hat, self._v_prev, period_ns, self._u_prev, y)
        self._predicted = (period_ns, x_next)  # dropped by a reset inside _saturate
        u = self._saturate(-self.gain(airspeed_m_s) @ x_next, enabled, authority)
        self._t_prev_ns, self._y_prev = t_ns, y
        self._u_next, self._v_next = u, airspeed_m_s
        return u

    def _checked(self, y_v: ArrayLike) -> np.ndarray:
        y = np.asarray(y_v, float).reshape(-1)
        if y.size != self.n_sensors:
            raise ModelError(f"sensor sample has {y.size} voltages, the schedule expects {self.n_sensors}")
        return y


class ZeroCommandLaw:
    """The law of a model without a controller schedule (a plate without an actuator or a sensor
    patch): 0 V on every actuator (none, when the plate has no actuator patch) for every sample, so
    the rig runs open loop with the same node graph and the same lockstep answers. It has the
    interface of :class:`ObserverController` that the controller node uses."""

    def __init__(self, n_actuators: int, n_sensors: int, voltage_limit_v: float = 1000.0):
        self.n_actuators, self.n_sensors = int(n_actuators), int(n_sensors)
        self.voltage_limit_v = float(voltage_limit_v)
        self.saturated_samples = 0
        self.max_abs_unsaturated_v = 0.0
        self.resets = 0

    def resets_at(self, t_ns: int) -> bool:
        """No estimate, nothing to reset."""
        return False

    def command_after(self, t_ns: int, y_v: ArrayLike, airspeed_m_s: float, period_ns: int,
                      enabled: bool = True, authority: float = 1.0) -> np.ndarray:
        """0 V for the next interval (``enabled`` cannot close a loop without a schedule)."""
        if np.asarray(y_v).size != self.n_sensors:
            raise ModelError(f"sensor sample has {np.asarray(y_v).size} voltages, the plate has {self.n_sensors}")
        return np.zeros(self.n_actuators)
