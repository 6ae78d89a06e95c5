"""Open-loop identification excitation of the AFC actuators (no ROS).

Two signals, which add:

- **white**: a random voltage of ``white_rms_v`` rms, one independent draw per sample, in the order
  the samples are processed (flat spectrum up to half the sample rate). The response it drives is as
  random as the rig's own disturbance, so the random error of an identified damping (about
  1/sqrt(zeta omega T) of zeta for a record of T seconds) does not shrink with its level; it only
  outweighs the disturbance.
- **pulse**: rectangular pulses of ``pulse_v`` and ``pulse_width_s`` (a "rap" or "bonker" of a flight
  flutter test), of random sign, at intervals drawn uniformly from 0.75-1.25 x ``pulse_period_s``.
  Each pulse is followed by a free decay of every mode it excites; the decays of successive pulses
  hardly overlap (a mode of g = -0.05 at 58 Hz decays by e^-4.5 in 0.5 s) and their random signs make
  their cross terms average out, so the output correlation of a window is mostly that of a few free
  decays, of the form ``C A^k G`` with little random error (the disturbance's response adds its own;
  on bkwd2's model at 176-186 m/s the flutter mode's g scatter of 2 s windows fell from 0.021 to 0.0035
  with 1000 V pulses, against 0.018 with 300 V rms white). A rectangular pulse of width w
  has the spectrum |sinc(f w)| (first zero at 1/w; 5 ms: 200 Hz, -3 dB at 0.44/w = 89 Hz), so it covers
  the monitor's band of 1-200 Hz. The jittered timing keeps the pulses from locking onto the monitor's
  window grid.

The pulses of sample ``k`` are a function of ``k`` and the seed only; the sum is clipped to the
actuator's limit.
"""

from __future__ import annotations

import math

import numpy as np

from vscl_rig.errors import ConfigError


def check_pulses(pulse_width_s: float, pulse_period_s: float, sample_period_s: float,
                 prefix: str = "excitation_") -> None:
    """Raise :class:`ConfigError` (naming the parameter ``<prefix>pulse_width_s`` or ``..._period_s`` and
    the value) unless pulses of ``pulse_width_s`` at a mean interval of ``pulse_period_s`` can be made at
    this sample interval: at least one sample wide, at least 4 widths apart (checked where the pulses are
    switched on, at the start or at run time)."""
    if not (math.isfinite(pulse_width_s) and pulse_width_s >= sample_period_s):
        raise ConfigError(f"{prefix}pulse_width_s={pulse_width_s!r}: must be at least one sample "
                          f"({sample_period_s:g} s)")
    if not (math.isfinite(pulse_period_s) and pulse_period_s >= 4 * pulse_width_s):
        raise ConfigError(f"{prefix}pulse_period_s={pulse_period_s!r}: must be at least 4 pulse widths "
                          f"({4 * pulse_width_s:g} s)")


class Excitation:
    """The excitation voltages of ``n_actuators`` actuators (see the module docstring), or of any other
    input: the plant's tip exciter uses it for a force (``unit="n"``, parameters ``tip_excitation_*``).

    Parameters
    ----------
    n_actuators : actuators (one independent signal each)
    sample_period_ns : the sample interval (commands are per sample)
    white_rms_v : rms of the white random voltage, V (0 = none)
    pulse_v, pulse_width_s, pulse_period_s : amplitude (0 = none), width and mean interval of the pulses
    seed : of both signals (numpy default_rng)
    prefix, unit : name the parameters in error messages: ``<prefix>rms_<unit>``, ``<prefix>pulse_<unit>``,
        ``<prefix>pulse_width_s``, ``<prefix>pulse_period_s``
    """

    def __init__(self, n_actuators: int, sample_period_ns: int, white_rms_v: float = 0.0, pulse_v: float = 0.0,
                 pulse_width_s: float = 0.005, pulse_period_s: float = 0.5, seed: int = 3,
                 prefix: str = "excitation_", unit: str = "v"):
        for name, value in ((f"rms_{unit}", white_rms_v), (f"pulse_{unit}", pulse_v)):
            if not (math.isfinite(value) and value >= 0):
                raise ConfigError(f"{prefix}{name}={value!r}: must be a number >= 0")
        if sample_period_ns <= 0:
            raise ConfigError(f"sample_period_ns={sample_period_ns!r}: must be > 0")
        self.dt_s = sample_period_ns * 1e-9
        if pulse_v > 0:
            check_pulses(pulse_width_s, pulse_period_s, self.dt_s, prefix)
        self.pulse_width_s, self.pulse_period_s, self.prefix = pulse_width_s, pulse_period_s, prefix
        self.n_actuators = n_actuators
        self.period_ns = int(sample_period_ns)
        self.white_rms_v = float(white_rms_v)
        self.pulse_v = float(pulse_v)
        self.width = max(1, int(round(pulse_width_s / self.dt_s)))
        self.mean_gap = pulse_period_s / self.dt_s
        self.seed = int(seed)
        self._white_rng = np.random.default_rng(self.seed)
        # pulse schedule per actuator: (start sample, sign), extended as samples ask for it
        self._pulse_rng = np.random.default_rng([self.seed, 1])
        self._pulses: list[list[tuple[int, float]]] = [[] for _ in range(n_actuators)]
        self._next_start = [int(self._gap()) for _ in range(n_actuators)]

    def check_pulses_on(self, pulse_v: float) -> None:
        """Before pulses of amplitude ``pulse_v`` are switched on at run time: raise :class:`ConfigError`
        (as the constructor does when they start on) unless the width and period it was made with fit the
        sample interval. Pulses already on were checked then."""
        if pulse_v > 0 and self.pulse_v == 0:
            check_pulses(self.pulse_width_s, self.pulse_period_s, self.dt_s, self.prefix)

    @property
    def active(self) -> bool:
        return self.n_actuators > 0 and (self.white_rms_v > 0 or self.pulse_v > 0)

    def _gap(self) -> float:
        return self.mean_gap * (0.75 + 0.5 * self._pulse_rng.random())

    def _pulse_at(self, j: int, k: int) -> float:
        pulses = self._pulses[j]
        while self._next_start[j] <= k:
            pulses.append((self._next_start[j], 1.0 if self._pulse_rng.random() < 0.5 else -1.0))
            self._next_start[j] += max(self.width + 1, int(round(self._gap())))
            del pulses[:-4]  # a sample is never processed after one four pulses later
        # pulses are few (two a second): search back from the newest
        for start, sign in reversed(pulses):
            if start <= k:
                return sign * self.pulse_v if k < start + self.width else 0.0
        return 0.0

    def command(self, t_ns: int, limit_v: float) -> np.ndarray:
        """The excitation voltages of the sample stamped ``t_ns``, clipped to +/- ``limit_v`` (call once
        per sample, in order: the white signal takes one draw per call)."""
        k = int(round(t_ns / self.period_ns))
        u = np.zeros(self.n_actuators)
        if self.white_rms_v > 0:
            u += self.white_rms_v * self._white_rng.standard_normal(self.n_actuators)
        if self.pulse_v > 0:
            u += np.array([self._pulse_at(j, k) for j in range(self.n_actuators)])
        return np.clip(u, -limit_v, limit_v)
