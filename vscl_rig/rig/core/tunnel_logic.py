"""Wind-tunnel logic: airspeed ramp profiles, rate-limited set-points and the safety trip (no ROS).

Profile file (YAML, ``config/profiles/*.yaml``)::

    initial_airspeed_m_s: 150.0
    segments:                       # run in order, starting at simulation time 0
      - hold: {duration_s: 2.0}     # keep the airspeed
      - ramp: {to_m_s: 240.0, rate_m_s2: 2.0}   # linear ramp at |rate| towards to_m_s
      - step: {to_m_s: 200.0}       # jump
    complete_hold_s: 0.0            # optional: hold at the end before reporting "complete"

The airspeed of a profile is a closed-form function of time (no integration error). Set-points from
the topic abandon the profile and are approached at ``setpoint_rate_m_s2``. A trip (|tip| over
``trip_amplitude_m``, or a diverged plant) latches: the tunnel ramps down at ``trip_ramp_rate_m_s2``
to ``safe_airspeed_m_s`` and ignores set-points until the trip is reset.

A hold (:meth:`TunnelLogic.hold`: the envelope protection or the operator's /tunnel/hold) keeps the
airspeed where it is and pauses the profile; :meth:`TunnelLogic.release_hold` (or a reset) resumes the
profile where it paused, a set-point resumes in set-point mode. A profile run held for
``hold_timeout_s`` with no operator action is complete (the run ends, ``held`` stays true). The trip
acts while held.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import cast

from vscl_rig.errors import ConfigError


@dataclass(frozen=True)
class Segment:
    """One profile segment: ``kind`` hold / ramp / step, starting at ``start_s`` from ``start_m_s``."""

    kind: str
    start_s: float
    duration_s: float
    start_m_s: float
    end_m_s: float

    def airspeed_at(self, t_s: float) -> float:
        if self.kind == "ramp" and self.duration_s > 0:
            frac = min(max((t_s - self.start_s) / self.duration_s, 0.0), 1.0)
            return self.start_m_s + frac * (self.end_m_s - self.start_m_s)
        return self.end_m_s if self.kind == "step" else self.start_m_s


class AirspeedProfile:
    """A sequence of segments as a function of time since the profile started.

    Parameters
    ----------
    initial_airspeed_m_s : float
    segments : list of dict
        ``{"hold": {"duration_s": T}}``, ``{"ramp": {"to_m_s": V, "rate_m_s2": r}}`` or
        ``{"step": {"to_m_s": V}}``.
    complete_hold_s : float
        Extra hold at the end before the profile reports complete.
    source : str
        Name used in error messages (the file).
    """

    def __init__(self, initial_airspeed_m_s: float, segments: list, complete_hold_s: float = 0.0,
                 source: str = "profile"):
        self.source = source
        v0 = finite_number(initial_airspeed_m_s, f"{source}: initial_airspeed_m_s", minimum=0.0)
        self.initial_airspeed_m_s = v0
        if not isinstance(segments, list) or not segments:
            raise ConfigError(f"{source}: segments={segments!r}: must be a non-empty list")
        t, v = 0.0, v0
        self.segments: list[Segment] = []
        for i, entry in enumerate(segments):
            where = f"{source}: segments[{i}]"
            if not isinstance(entry, dict) or len(entry) != 1:
                raise ConfigError(f"{where}={entry!r}: must be one of hold/ramp/step with its fields")
            ((kind, body),) = entry.items()
            body = body or {}
            if not isinstance(body, dict):
                raise ConfigError(f"{where}.{kind}={body!r}: must be a mapping of fields")
            allowed = {"hold": {"duration_s"}, "ramp": {"to_m_s", "rate_m_s2"}, "step": {"to_m_s"}}
            if kind not in allowed:
                raise ConfigError(f"{where}: segment kind {kind!r} is not hold, ramp or step")
            extra = set(body) - allowed[kind]
            missing = allowed[kind] - set(body)
            if extra or missing:
                raise ConfigError(f"{where}.{kind}: fields {sorted(body)} (needs {sorted(allowed[kind])})")
            if kind == "hold":
                dur = finite_number(body["duration_s"], f"{where}.hold.duration_s", minimum=0.0)
                seg = Segment("hold", t, dur, v, v)
            elif kind == "ramp":
                target = finite_number(body["to_m_s"], f"{where}.ramp.to_m_s", minimum=0.0)
                rate = finite_number(body["rate_m_s2"], f"{where}.ramp.rate_m_s2", positive=True)
                seg = Segment("ramp", t, abs(target - v) / rate, v, target)
            else:
                target = finite_number(body["to_m_s"], f"{where}.step.to_m_s", minimum=0.0)
                seg = Segment("step", t, 0.0, v, target)
            self.segments.append(seg)
            t, v = t + seg.duration_s, seg.end_m_s
        self.complete_hold_s = finite_number(complete_hold_s, f"{source}: complete_hold_s", minimum=0.0)
        self.duration_s = t + self.complete_hold_s
        self.final_airspeed_m_s = v
        self.max_airspeed_m_s = max([v0] + [s.end_m_s for s in self.segments])

    def airspeed_at(self, t_s: float) -> float:
        """Airspeed at time ``t_s`` since the start (held at the ends)."""
        t_s = max(t_s, 0.0)
        for seg in self.segments:
            if t_s < seg.start_s + seg.duration_s:
                return seg.airspeed_at(t_s)
        return self.final_airspeed_m_s

    def is_complete(self, t_s: float) -> bool:
        return t_s >= self.duration_s


def finite_number(value, where: str, minimum: float | None = None, positive: bool = False) -> float:
    """A finite number from a config value (not a bool), optionally > 0 or >= minimum; else one-line ConfigError."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ConfigError(f"{where}={value!r}: must be a finite number")
    value = float(value)
    if positive and value <= 0:
        raise ConfigError(f"{where}={value!r}: must be > 0")
    if minimum is not None and value < minimum:
        raise ConfigError(f"{where}={value!r}: must be >= {minimum:g}")
    return value


def load_profile(path: str | Path) -> AirspeedProfile:
    """Read and validate a profile YAML file (see the module docstring for the format; the schema is
    :class:`~vscl_rig.rig.core.profile_schema.ProfileFile`)."""
    from vscl_rig.rig.core.profile_schema import read_profile_file

    data = read_profile_file(path)
    return AirspeedProfile(data.initial_airspeed_m_s, [s.as_dict() for s in data.segments], data.complete_hold_s,
                           source=str(path))


class TunnelLogic:
    """State machine of the tunnel: profile / set-point / tripped, and the trip latch.

    Parameters
    ----------
    profile : AirspeedProfile or None
        None: set-point mode from the start, at ``initial_airspeed_m_s``.
    initial_airspeed_m_s, setpoint_rate_m_s2, max_airspeed_m_s : float
    trip_amplitude_m, trip_ramp_rate_m_s2, safe_airspeed_m_s, amplitude_window_s : float
        See the tunnel node parameters (``config/nodes/tunnel.yaml``).
    """

    def __init__(self, profile: AirspeedProfile | None, initial_airspeed_m_s: float = 0.0,
                 setpoint_rate_m_s2: float = 2.0, max_airspeed_m_s: float = 400.0,
                 trip_amplitude_m: float = 0.01, trip_ramp_rate_m_s2: float = 100.0,
                 safe_airspeed_m_s: float = 100.0, amplitude_window_s: float = 0.1,
                 hold_timeout_s: float = 10.0):
        self.profile = profile
        self.setpoint_rate_m_s2 = setpoint_rate_m_s2
        self.max_airspeed_m_s = max_airspeed_m_s
        self.trip_amplitude_m = trip_amplitude_m
        self.trip_ramp_rate_m_s2 = trip_ramp_rate_m_s2
        self.safe_airspeed_m_s = safe_airspeed_m_s
        self.amplitude_window_s = amplitude_window_s
        self.mode = "profile" if profile is not None else "setpoint"
        self.airspeed_m_s = profile.airspeed_at(0.0) if profile is not None else initial_airspeed_m_s
        self.setpoint_m_s = self.airspeed_m_s
        self.tripped = False
        self.trip_time_s: float | None = None
        self.trip_airspeed_m_s: float | None = None
        self.trip_reason = ""
        self.complete = False
        self.max_airspeed_seen_m_s = self.airspeed_m_s
        self.max_abs_tip_m = 0.0
        self._window: deque[tuple[float, float]] = deque()
        self._t_prev: float | None = None
        self._profile_t0: float | None = None
        self.last_message = ""
        #: the highest airspeed the envelope allows now (a profile is held there); set by the node
        self.envelope_limit_m_s = math.inf
        self.envelope_held = False
        self.hold_timeout_s = hold_timeout_s
        self.held = False
        self.hold_reason = ""
        self.hold_time_s: float | None = None
        self.hold_airspeed_m_s: float | None = None
        self.holds = 0
        self._held_from: str | None = None  # the mode a hold paused
        self._t_now = 0.0

    def start_profile_at(self, t_s: float) -> None:
        """Time origin of the profile (default: the first :meth:`update`); a lockstep tunnel starts it
        at the plant's t = 0, whichever of the first samples it takes first."""
        self._profile_t0 = float(t_s)

    @property
    def amplitude_m(self) -> float:
        """max |tip displacement| over the last ``amplitude_window_s``."""
        return max((a for _, a in self._window), default=0.0)

    def command_setpoint(self, setpoint_m_s: float) -> str:
        """Accept a set-point (abandons the profile); return a message for the diagnostics."""
        if not math.isfinite(setpoint_m_s) or setpoint_m_s < 0:
            self.last_message = f"set-point {setpoint_m_s!r} m/s refused (not a finite airspeed >= 0)"
        elif setpoint_m_s > self.max_airspeed_m_s:
            self.last_message = (f"set-point {setpoint_m_s:g} m/s refused (above max_airspeed_m_s "
                                 f"{self.max_airspeed_m_s:g})")
        elif self.tripped:
            self.last_message = f"set-point {setpoint_m_s:g} m/s ignored: tripped (reset the trip first)"
        else:
            if self.mode == "held":
                self._leave_hold()
            self.setpoint_m_s = float(setpoint_m_s)
            self.mode = "setpoint"
            self.complete = False
            self.last_message = f"set-point {setpoint_m_s:g} m/s"
        return self.last_message

    def hold(self, t_s: float, reason: str) -> bool:
        """Hold the airspeed here (pause the profile); True if a new hold began."""
        if self.tripped or self.mode == "held" or self.complete:
            return False
        self._held_from = self.mode
        self.mode = "held"
        self.held = True
        self.holds += 1
        self.hold_reason = reason
        self.hold_time_s = t_s
        self.hold_airspeed_m_s = self.airspeed_m_s
        self.setpoint_m_s = self.airspeed_m_s
        self.last_message = f"HOLD at t={t_s:.3f} s, {self.airspeed_m_s:.2f} m/s: {reason}"
        return True

    def _leave_hold(self) -> None:
        paused = self._t_now - (self.hold_time_s or self._t_now)
        if self._held_from == "profile" and self._profile_t0 is not None:
            self._profile_t0 += paused  # resume the profile where it paused
        self.mode = self._held_from or "setpoint"
        self._held_from = None
        self.held = False

    def release_hold(self, via: str = "operator") -> bool:
        """Resume after a hold (the profile where it paused); True if the tunnel was held."""
        if self.mode != "held":
            return False
        self._leave_hold()
        self.last_message = f"hold released ({via}) at {self.airspeed_m_s:.2f} m/s"
        return True

    def trip(self, t_s: float, reason: str) -> None:
        """Latch a trip (no effect if already tripped)."""
        if self.tripped:
            return
        self._held_from = None
        self.held = False
        self.tripped = True
        self.mode = "tripped"
        self.trip_time_s = t_s
        self.trip_airspeed_m_s = self.airspeed_m_s
        self.trip_reason = reason
        self.complete = False
        self.last_message = f"TRIP at t={t_s:.3f} s, {self.airspeed_m_s:.2f} m/s: {reason}"

    def reset_trip(self) -> bool:
        """Clear a latched trip: the tunnel holds its current airspeed in set-point mode. While held
        (not tripped) a reset releases the hold."""
        if not self.tripped:
            return self.release_hold("reset")
        self.tripped = False
        self.mode = "setpoint"
        self.setpoint_m_s = self.airspeed_m_s
        self.complete = False
        self.last_message = "trip reset"
        return True

    def observe_tip(self, t_s: float, tip_displacement_m: float) -> None:
        """Feed one tip-displacement sample: amplitude window and trip check."""
        a = abs(tip_displacement_m) if math.isfinite(tip_displacement_m) else math.inf
        self._window.append((t_s, a))
        while self._window and self._window[0][0] < t_s - self.amplitude_window_s:
            self._window.popleft()
        if math.isfinite(a):
            self.max_abs_tip_m = max(self.max_abs_tip_m, a)
        if a > self.trip_amplitude_m:
            self.trip(t_s, f"|tip displacement| {a:.4g} m > trip_amplitude_m {self.trip_amplitude_m:g} m")

    def update(self, t_s: float) -> float:
        """Advance to simulation time ``t_s``; return the airspeed there."""
        dt = 0.0 if self._t_prev is None else max(0.0, t_s - self._t_prev)
        self._t_prev = t_s
        self._t_now = t_s
        if self.mode == "profile":
            profile = cast(AirspeedProfile, self.profile)  # the mode is "profile" only with a profile
            if self._profile_t0 is None:
                self._profile_t0 = t_s
            tau = t_s - self._profile_t0
            wanted = profile.airspeed_at(tau)
            if wanted > self.envelope_limit_m_s:
                if not self.envelope_held:
                    self.last_message = (f"profile held at the envelope limit {self.envelope_limit_m_s:g} m/s "
                                         f"(profile asks {wanted:g} m/s) at t={t_s:.3f} s")
                self.envelope_held = True
                wanted = self.envelope_limit_m_s
            self.airspeed_m_s = wanted
            if profile.is_complete(tau) and not self.complete:
                self.complete = True
                self.last_message = f"profile complete at t={t_s:.3f} s"
        elif self.mode == "held":
            if (self._held_from == "profile" and self.hold_time_s is not None and not self.complete
                    and t_s - self.hold_time_s >= self.hold_timeout_s):
                self.complete = True
                self.last_message = (f"held for {self.hold_timeout_s:g} s with no operator action: run ends "
                                     f"at {self.airspeed_m_s:.2f} m/s (t={t_s:.3f} s)")
        elif self.mode == "setpoint":
            step = self.setpoint_rate_m_s2 * dt
            self.airspeed_m_s += min(max(self.setpoint_m_s - self.airspeed_m_s, -step), step)
        else:  # tripped: ramp down to the safe speed, never up
            if self.airspeed_m_s > self.safe_airspeed_m_s:
                self.airspeed_m_s = max(self.safe_airspeed_m_s,
                                        self.airspeed_m_s - self.trip_ramp_rate_m_s2 * dt)
            if self.airspeed_m_s <= self.safe_airspeed_m_s and not self.complete:
                self.complete = True
                self.last_message = f"tripped; at safe airspeed {self.airspeed_m_s:g} m/s (t={t_s:.3f} s)"
        self.max_airspeed_seen_m_s = max(self.max_airspeed_seen_m_s, self.airspeed_m_s)
        return self.airspeed_m_s
