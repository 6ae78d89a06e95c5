"""The plant stepper: exact zero-order-hold integration of the aeroelastic model (no ROS).

One step of length ``dt`` at airspeed V with the inputs held (docs/spec.md eq. (28), §7)::

    x[k+1] = Ad(V) x[k] + Bd(V) [v[k]; F[k]],   (Ad, Bd) = zoh(A(V), B, dt)

with v the actuator voltages (held from the last command) and F the tip force (held external force
plus seeded white noise, ``F[k] = F_ext + rms * z[k]``, ``z = default_rng(seed).standard_normal()``
drawn once per step). The discretisations are cached per airspeed quantised to
``airspeed_quantum_m_s`` (0 = exact). Airspeeds outside the model's range are clamped and counted
(never extrapolated); a non-finite or diverging state (|tip| over ``divergence_limit_m``) is never
stored: the state freezes at the last good value and ``diverged`` latches.
"""

from __future__ import annotations

import functools
import math
from collections import deque
from dataclasses import dataclass
from typing import Generic, TypeVar

import numpy as np
from numpy.typing import ArrayLike

from vscl_rig.errors import ModelError
from vscl_rig.model.aeroelastic.plant import AeroelasticPlant
from vscl_rig.model.control.observer import quantise
from vscl_rig.rig.core.excitation import Excitation


@dataclass
class AirspeedReport:
    """What the plant did with a requested airspeed."""

    requested_m_s: float
    applied_m_s: float
    clamped: bool


class PlantSimulator:
    """Fixed-step exact-ZOH integrator of an :class:`AeroelasticPlant` (the RFA or the frozen-k model).

    Parameters
    ----------
    model : AeroelasticPlant
    rate_hz : float
        Step rate; the step is ``dt_ns = round(1e9 / rate_hz)`` ns exactly (simulation time is
        ``step_index * dt_ns``: no accumulated rounding).
    airspeed_quantum_m_s : float
        Resolution of the discretisation cache (0: exact, rediscretise for every new V).
    divergence_limit_m : float
        |tip displacement| above which the state is considered diverged.
    tip_force_noise_rms_n : float
        rms of the white tip-force disturbance, N (per step, held over the step).
    noise_seed : int
        Seed of the disturbance generator.
    cache_size : int
        Number of cached (Ad, Bd) pairs (least recently used are dropped).
    """

    def __init__(self, model: AeroelasticPlant, rate_hz: float, airspeed_quantum_m_s: float = 0.01,
                 divergence_limit_m: float = 1.0, tip_force_noise_rms_n: float = 0.0,
                 noise_seed: int = 1, cache_size: int = 4096):
        if not rate_hz > 0:
            raise ModelError(f"rate_hz={rate_hz!r}: must be > 0")
        self.model = model
        self.dt_ns = int(round(1e9 / rate_hz))
        self.dt_s = self.dt_ns * 1e-9
        self.airspeed_quantum_m_s = float(airspeed_quantum_m_s)
        self.divergence_limit_m = float(divergence_limit_m)
        self.tip_force_noise_rms_n = float(tip_force_noise_rms_n)
        self._rng = np.random.default_rng(noise_seed)
        self._discretisation_at = functools.lru_cache(maxsize=cache_size)(self._discretise)
        self._C = model.output_matrix()
        self._B = model.input_matrix()
        self.x = np.zeros(model.n_states)
        self.step_index = 0
        self.actuator_v = np.zeros(model.n_actuators)
        self.tip_force_n = 0.0
        self._pending_impulse_n_s = 0.0
        #: the rig's own tip exciter (a shaker or "bonker" at the tip mid-point, for plates without an
        #: actuator to excite them with): an Excitation of one force signal, N, added to the tip force
        self.tip_excitation: Excitation | None = None
        lo, hi = model.airspeed_range_m_s
        self.airspeed_m_s = float(lo)
        self.diverged = False
        self.divergence_reason = ""
        self.clamp_count = 0
        self.last_airspeed_report = AirspeedReport(float(lo), float(lo), False)
        self.max_abs_tip_m = 0.0
        self.discretisations = 0

    # ------------------------------------------------------------------ time and outputs
    @property
    def time_ns(self) -> int:
        return self.step_index * self.dt_ns

    @property
    def q(self) -> np.ndarray:
        return self.x[: self.model.n_modes]

    @property
    def dq(self) -> np.ndarray:
        n = self.model.n_modes
        return self.x[n : 2 * n]

    @property
    def tip_displacement_m(self) -> float:
        return float(self._C[0] @ self.x)

    # ------------------------------------------------------------------ inputs
    def set_airspeed(self, airspeed_m_s: float) -> AirspeedReport:
        """Set the airspeed for the following steps: clamped into the model's range, reported.

        A non-finite request is refused (the previous airspeed is kept) and reported as clamped.
        """
        lo, hi = self.model.airspeed_range_m_s
        requested = float(airspeed_m_s)
        if not math.isfinite(requested):
            applied = self.airspeed_m_s
        else:
            applied = min(max(requested, lo), hi)
        clamped = applied != requested
        if clamped:
            self.clamp_count += 1
        self.airspeed_m_s = applied
        self.last_airspeed_report = AirspeedReport(requested, applied, clamped)
        return self.last_airspeed_report

    def set_actuator_voltages(self, voltages_v: ArrayLike) -> None:
        v = np.asarray(voltages_v, float).reshape(-1)
        if v.size != self.model.n_actuators:
            raise ModelError(f"actuator command has {v.size} voltages, the model has "
                             f"{self.model.n_actuators} actuators")
        if not np.isfinite(v).all():
            raise ModelError(f"actuator command {v.tolist()!r} is not finite")
        self.actuator_v = v

    def apply_impulse(self, impulse_n_s: float) -> None:
        """Queue a tip impulse (N s): a velocity jump B_tip * J before the next step."""
        if math.isfinite(impulse_n_s):
            self._pending_impulse_n_s += float(impulse_n_s)

    def set_initial_state(self, x0: np.ndarray) -> None:
        x0 = np.asarray(x0, float)
        if x0.shape != self.x.shape or not np.all(np.isfinite(x0)):
            raise ModelError(f"initial state must be {self.x.shape} and finite")
        self.x = x0.copy()
        self.max_abs_tip_m = abs(self.tip_displacement_m)

    # ------------------------------------------------------------------ stepping
    def quantised_airspeed(self, airspeed_m_s: float) -> float:
        """The airspeed actually used for the discretisation (quantised, kept inside the range)."""
        if self.airspeed_quantum_m_s <= 0:
            return airspeed_m_s
        lo, hi = self.model.airspeed_range_m_s
        return min(max(quantise(airspeed_m_s, self.airspeed_quantum_m_s), lo), hi)

    def discretisation(self, airspeed_m_s: float) -> tuple[np.ndarray, np.ndarray]:
        """Cached exact ZOH ``(Ad, Bd)`` at the quantised airspeed."""
        return self._discretisation_at(self.quantised_airspeed(airspeed_m_s))

    def _discretise(self, airspeed_m_s: float) -> tuple[np.ndarray, np.ndarray]:
        pair = self.model.discrete(airspeed_m_s, self.dt_s)  # docs/spec.md §7: exact discretisation, fixed step
        self.discretisations += 1
        return pair

    def step(self) -> None:
        """Advance one step with the held inputs (a diverged plant only advances time)."""
        z = self._rng.standard_normal()  # drawn every step: the sequence does not depend on rms
        start_ns = self.time_ns
        self.step_index += 1
        if self.diverged:
            return
        Ad, Bd = self.discretisation(self.airspeed_m_s)
        x = self.x
        if self._pending_impulse_n_s:
            x = x + self._B[:, -1] * self._pending_impulse_n_s
            self._pending_impulse_n_s = 0.0
        force_n = self.tip_force_n + self.tip_force_noise_rms_n * z
        if self.tip_excitation is not None and self.tip_excitation.active:
            force_n += float(self.tip_excitation.command(start_ns, math.inf)[0])
        u = np.concatenate([self.actuator_v, [force_n]])
        x_new = Ad @ x + Bd @ u
        tip = float(self._C[0] @ x_new)
        if not np.isfinite(x_new).all():
            self._diverge(f"non-finite state at t={self.time_ns * 1e-9:.6f} s")
        elif abs(tip) > self.divergence_limit_m:
            self._diverge(f"|tip displacement| {abs(tip):.3g} m > divergence_limit_m "
                          f"{self.divergence_limit_m:g} at t={self.time_ns * 1e-9:.6f} s")
        else:
            self.x = x_new
            self.max_abs_tip_m = max(self.max_abs_tip_m, abs(tip))

    def _diverge(self, reason: str) -> None:
        self.diverged = True
        self.divergence_reason = reason


T = TypeVar("T")


class StampedInputs(Generic[T]):
    """Inputs stamped in simulation time, looked up by "the newest one stamped at or before t".

    The rig's contract (docs/rig.md): a command or airspeed stamped t (the time of the sample it
    answers) is applied by the plant from its first step after t, i.e. over [t_k, t_k+1) the plant
    applies the newest input stamped <= t_(k-1): one step of computational delay, as a DAC written
    at the next tick. Entries older than the one in effect are dropped. The controller node looks
    up the airspeed of each sample the same way.
    """

    def __init__(self, maxlen: int = 4096):
        self._items: deque[tuple[int, T]] = deque(maxlen=maxlen)

    def add(self, stamp_ns: int, value: T) -> None:
        """Add (stamp, value); an equal stamp replaces, an older one than the newest is ignored."""
        items = self._items
        if items and stamp_ns <= items[-1][0]:
            if stamp_ns == items[-1][0]:
                items[-1] = (stamp_ns, value)
            return
        items.append((stamp_ns, value))

    @property
    def newest_stamp_ns(self) -> int | None:
        return self._items[-1][0] if self._items else None

    @property
    def newest_item(self) -> tuple[int, T] | None:
        return self._items[-1] if self._items else None

    def at(self, t_ns: int) -> tuple[int, T] | None:
        """(stamp, value) of the newest input stamped <= t_ns, or None."""
        items = self._items
        while len(items) > 1 and items[1][0] <= t_ns:
            items.popleft()
        if items and items[0][0] <= t_ns:
            return items[0]
        return None


class HeldCommand:
    """Actuator commands by stamp, with a staleness timeout (the plant-side watchdog).

    The timeout counts the wall time the plant ran without a command; a stall of the plant process
    (:meth:`excuse`) does not count, so a machine pause holds the last command (as a DAC does)
    instead of switching the actuator off.

    :meth:`value` returns the command in effect for the step that starts after ``t_max_ns`` (the
    newest one stamped <= ``t_max_ns``, see :class:`StampedInputs`), or zeros when there is none or
    the controller has been silent for longer than ``timeout_s`` (wall time).

    Parameters
    ----------
    n_actuators : int
    timeout_s : float
        A command older than this is stale: :meth:`value` returns zeros.
    """

    def __init__(self, n_actuators: int, timeout_s: float):
        self.timeout_s = float(timeout_s)
        self._zero = np.zeros(n_actuators)
        self._zero.flags.writeable = False
        self._inputs: StampedInputs[np.ndarray] = StampedInputs()
        self._received_s: float | None = None
        self.stale_events = 0
        self.applied_stamp_ns: int | None = None
        self._was_stale = True

    def update(self, voltages_v: ArrayLike, now_s: float, stamp_ns: int = 0) -> None:
        self._received_s = now_s
        self._inputs.add(stamp_ns, np.asarray(voltages_v, float).reshape(-1))

    @property
    def stamp_ns(self) -> int | None:
        """The newest stamp received (None before the first command)."""
        return self._inputs.newest_stamp_ns

    @property
    def zero_v(self) -> np.ndarray:
        """Zero volts on every actuator (read only: shared)."""
        return self._zero

    def excuse(self, stall_s: float) -> None:
        """The plant itself was stalled for ``stall_s`` (a machine pause stops every process): the
        controller had no chance to answer, so the pause does not count towards the timeout."""
        if self._received_s is not None and stall_s > 0:
            self._received_s += stall_s

    def is_stale(self, now_s: float | None) -> bool:
        if self._received_s is None:
            return True
        return now_s is not None and now_s - self._received_s > self.timeout_s

    def value(self, now_s: float | None, t_max_ns: int | None = None) -> tuple[np.ndarray, bool]:
        """(voltages, stale) of the command stamped <= ``t_max_ns`` (default: the newest).

        Zeros when stale (nothing received, or nothing for ``timeout_s`` before ``now_s``; ``now_s``
        None: no wall-time timeout, as in lockstep) or when no command is stamped early enough;
        counts transitions to stale. ``applied_stamp_ns`` is the stamp of the command returned
        (None for zeros).
        """
        stale = self.is_stale(now_s)
        if stale and not self._was_stale:
            self.stale_events += 1
        self._was_stale = stale
        hit = None
        if not stale:
            hit = self._inputs.newest_item if t_max_ns is None else self._inputs.at(t_max_ns)
        self.applied_stamp_ns = None if hit is None else hit[0]
        return (self._zero if hit is None else hit[1]), stale
