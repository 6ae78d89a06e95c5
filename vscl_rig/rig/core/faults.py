"""Fault injection of the rig (no ROS): the fault list, its validation, the per-node fault state and
the judgement of the rig's reaction.

A fault is one mapping (a line of a scenario file for ``vscl-rig up --faults FILE``, or the JSON of a
``std_msgs/String`` on ``/rig/fault`` at run time)::

    {kind: sensor_bias, at_s: 2.0, duration_s: 0.5, bias_v: 1.5}

``at_s`` is simulation time (omitted on ``/rig/fault``: at once, the next sample the node handles);
``duration_s`` omitted = until the end of the run. The kinds, who applies them, their fields:

=====================  ===========  ===============================================================
kind                   applied by   effect (fields)
=====================  ===========  ===============================================================
sensor_dropout         sensor       the sensor signal is lost: 0 V plus the measurement noise
                                    (``mode: zero``) or no samples at all (``mode: silent``, real
                                    time only: the controller's watchdog acts)
sensor_bias            sensor       ``bias_v`` added to the voltage (``sensor``: 1-based index,
                                    default all)
sensor_noise_burst     sensor       extra white noise of ``rms_v`` (seeded)
sensor_stuck           sensor       the voltage stays at its value when the fault starts
actuator_stuck         plant        the patch keeps the voltage applied when the fault starts
actuator_lost          plant        zero authority: 0 V on the patch (``actuator``: index, default all)
actuator_saturation    plant        the amplifier saturates at ``limit_v`` (below the design limit)
tunnel_gust            tunnel       an airspeed step of ``delta_m_s`` on top of the profile
setpoint               tunnel       a set-point ``value_m_s`` (through the envelope: may be refused)
controller_restart     launcher     the controller process is killed (SIGKILL) and started again
                                    after ``down_s`` wall seconds (its observer starts from live data)
recorder_kill          launcher     the recorder process is killed (SIGKILL); the others carry on
=====================  ===========  ===============================================================

Every start and end of a fault and every reaction is an event on ``/rig/events`` (recorded in the
bag); :class:`FaultJudge` (run by the tunnel, the rig's safety supervisor) decides each fault's
outcome: ``tripped`` (the rig tripped while the fault was active or within the settling window),
``recovered`` (the tip amplitude came back below ``max(2 x the amplitude before the fault,
recovered_floor_m)`` within ``settle_s`` of the fault's end), ``held`` (a refused set-point: the
airspeed was held), else ``not_recovered``.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from vscl_rig.errors import ConfigError
from vscl_rig.rig import topics
from vscl_rig.rig.core.tunnel_logic import finite_number

#: kind -> (node applying it, required fields, optional fields with defaults)
FAULT_KINDS: dict[str, tuple[str, dict[str, Any], dict[str, Any]]] = {
    "sensor_dropout": ("sensor", {}, {"mode": "zero"}),
    "sensor_bias": ("sensor", {"bias_v": float}, {"sensor": 0}),
    "sensor_noise_burst": ("sensor", {"rms_v": float}, {"sensor": 0, "seed": 7}),
    "sensor_stuck": ("sensor", {}, {"sensor": 0}),
    "actuator_stuck": ("plant", {}, {"actuator": 0}),
    "actuator_lost": ("plant", {}, {"actuator": 0}),
    "actuator_saturation": ("plant", {"limit_v": float}, {"actuator": 0}),
    "tunnel_gust": ("tunnel", {"delta_m_s": float}, {}),
    "setpoint": ("tunnel", {"value_m_s": float}, {}),
    "controller_restart": ("launcher", {}, {"down_s": 0.5}),
    "recorder_kill": ("launcher", {}, {}),
}
_COMMON = {"kind", "at_s", "duration_s", "id"}
#: a sanity bound on injected magnitudes (volts, m/s): beyond it the entry is a typo, not a test
_MAX_MAGNITUDE = 1e4


@dataclass(frozen=True)
class Fault:
    """One validated fault (see the module docstring)."""

    kind: str
    at_s: float | None
    duration_s: float | None
    fields: dict = field(default_factory=dict)
    id: str = ""

    @property
    def node(self) -> str:
        return FAULT_KINDS[self.kind][0]

    def end_s(self, start_s: float) -> float:
        return math.inf if self.duration_s is None else start_s + self.duration_s

    def to_json(self) -> str:
        data = {"kind": self.kind, "id": self.id, **self.fields}
        if self.at_s is not None:
            data["at_s"] = self.at_s
        if self.duration_s is not None:
            data["duration_s"] = self.duration_s
        return json.dumps(data, sort_keys=True)


def _finite(value, where: str, minimum: float | None = None, positive: bool = False) -> float:
    value = finite_number(value, where, minimum, positive)
    if abs(value) > _MAX_MAGNITUDE:
        raise ConfigError(f"{where}={value!r}: magnitude above {_MAX_MAGNITUDE:g}")
    return value


def parse_fault(entry: Any, where: str = "fault", lockstep: bool = False, default_id: str = "") -> Fault:
    """Validate one fault mapping; raise ConfigError naming the field and the value."""
    if not isinstance(entry, dict):
        raise ConfigError(f"{where}={entry!r}: must be a mapping with a kind")
    kind = entry.get("kind")
    if kind not in FAULT_KINDS:
        raise ConfigError(f"{where}.kind={kind!r}: must be one of {', '.join(FAULT_KINDS)}")
    _, required, optional = FAULT_KINDS[kind]
    unknown = set(entry) - _COMMON - set(required) - set(optional)
    if unknown:
        raise ConfigError(f"{where}: unknown field(s) {sorted(unknown)} for kind {kind} "
                          f"(fields: {sorted(_COMMON | set(required) | set(optional))})")
    missing = set(required) - set(entry)
    if missing:
        raise ConfigError(f"{where}: kind {kind} needs {sorted(missing)}")
    at_s = None if entry.get("at_s") is None else _finite(entry["at_s"], f"{where}.at_s", minimum=0.0)
    duration = entry.get("duration_s")
    duration = None if duration is None else _finite(duration, f"{where}.duration_s", positive=True)
    fields: dict[str, Any] = {}
    for name in required:
        fields[name] = _finite(entry[name], f"{where}.{name}")
    for name, default in optional.items():
        value = entry.get(name, default)
        if isinstance(default, int) and not isinstance(default, bool):
            if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                raise ConfigError(f"{where}.{name}={value!r}: must be an integer >= 0 (0 = all)")
        elif isinstance(default, float):
            value = _finite(value, f"{where}.{name}", positive=True)
        fields[name] = value
    if kind == "sensor_dropout" and fields["mode"] not in ("zero", "silent"):
        raise ConfigError(f"{where}.mode={fields['mode']!r}: must be zero or silent")
    if kind == "sensor_dropout" and fields["mode"] == "silent" and lockstep:
        raise ConfigError(f"{where}.mode='silent': not in lockstep (the plant would wait for the missing "
                          "samples); use mode: zero")
    if kind == "sensor_noise_burst" and fields["rms_v"] < 0:
        raise ConfigError(f"{where}.rms_v={fields['rms_v']!r}: must be >= 0")
    if kind == "actuator_saturation" and fields["limit_v"] < 0:
        raise ConfigError(f"{where}.limit_v={fields['limit_v']!r}: must be >= 0")
    if kind == "setpoint" and fields["value_m_s"] < 0:
        raise ConfigError(f"{where}.value_m_s={fields['value_m_s']!r}: must be >= 0")
    if kind in ("controller_restart", "recorder_kill", "setpoint") and duration is not None:
        raise ConfigError(f"{where}.duration_s: kind {kind} is instantaneous (no duration_s)")
    fault_id = entry.get("id", default_id)
    if not isinstance(fault_id, str):
        raise ConfigError(f"{where}.id={fault_id!r}: must be a string")
    return Fault(kind, at_s, duration, fields, fault_id or default_id)


def parse_fault_message(text: str, index: int) -> Fault:
    """The JSON of a ``/rig/fault`` message -> Fault (ConfigError with one line if malformed)."""
    try:
        entry = json.loads(text)
    except ValueError as exc:
        raise ConfigError(f"/rig/fault: not JSON ({exc})") from None
    return parse_fault(entry, topics.RIG_FAULT, default_id=f"topic{index}")


def load_scenario(path: str | Path, lockstep: bool = False) -> list[Fault]:
    """Read and validate a fault scenario file (YAML ``faults: [ ... ]``); every fault needs ``at_s``."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"--faults {str(path)!r}: no such file")
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        problem = str(exc).replace("\n", " ")
        raise ConfigError(f"--faults {str(path)!r}: not valid YAML ({problem})") from None
    if not isinstance(data, dict) or set(data) - {"faults", "description"} or "faults" not in data:
        raise ConfigError(f"--faults {str(path)!r}: must be a mapping with a list `faults` (and `description`)")
    entries = data["faults"]
    if not isinstance(entries, list) or not entries:
        raise ConfigError(f"--faults {str(path)!r}: faults={entries!r}: must be a non-empty list")
    faults = []
    for i, entry in enumerate(entries):
        where = f"{path.name}: faults[{i}]"
        fault = parse_fault(entry, where, lockstep, default_id=f"f{i}")
        if fault.at_s is None:
            raise ConfigError(f"{where}.at_s: required in a scenario file (simulation time, s)")
        faults.append(fault)
    ids = [f.id for f in faults]
    if len(set(ids)) != len(ids):
        raise ConfigError(f"--faults {str(path)!r}: fault ids must be unique, got {ids}")
    return faults


def faults_for(faults: list[Fault], node: str) -> list[Fault]:
    return [f for f in faults if f.node == node]


def event(t_s: float, node: str, name: str, fault: Fault | None = None, **extra) -> dict:
    """One ``/rig/events`` record (JSON object)."""
    data: dict[str, Any] = {"t_s": round(float(t_s), 9), "node": node, "event": name}
    if fault is not None:
        data.update({"id": fault.id, "kind": fault.kind})
    data.update(extra)
    return data


def fault_outcomes(events: list[dict]) -> dict[str, dict]:
    """The faults of a run and their outcomes from its ``/rig/events`` records: {fault id: {kind,
    outcome, start_s, end_s, refused}} (the keys a record gave). An outcome event carries the judge's
    start and end, which fill in a fault_start or fault_end the listener missed."""
    faults: dict[str, dict] = {}
    for ev in events:
        fid = ev.get("id")
        if not fid:
            continue
        entry = faults.setdefault(fid, {"kind": ev.get("kind"), "outcome": None})
        if ev.get("event") == "fault_start":
            entry["start_s"] = ev.get("t_s")
        elif ev.get("event") == "fault_end":
            entry["end_s"] = ev.get("t_s")
        elif ev.get("event") == "outcome":
            entry["outcome"] = ev.get("outcome")
            for key in ("start_s", "end_s"):  # the tunnel's view, for events the listener missed
                if ev.get(key) is not None:
                    entry.setdefault(key, ev[key])
        elif ev.get("event") == "refused":
            entry["refused"] = ev.get("reason")
    return faults


class ActiveFaults:
    """The faults of one node on the node's own simulation time: which are active at ``t_s``.

    :meth:`advance` returns the start/end events since the last call. A fault without ``at_s``
    (from ``/rig/fault``) starts at the first :meth:`advance` after it was added.
    """

    def __init__(self, node: str, faults: list[Fault] = ()):  # type: ignore[assignment]
        self.node = node
        self._pending: list[Fault] = sorted(faults_for(list(faults), node), key=lambda f: f.at_s or 0.0)
        self.active: list[tuple[Fault, float, float]] = []  # (fault, start, end)
        self.started = 0

    @property
    def idle(self) -> bool:
        """No fault active or still to come (the node's hot path skips the fault code)."""
        return not self.active and not self._pending

    def add(self, fault: Fault) -> None:
        self._pending.append(fault)
        self._pending.sort(key=lambda f: -1.0 if f.at_s is None else f.at_s)

    def advance(self, t_s: float) -> list[dict]:
        events = []
        still = []
        for fault, start, end in self.active:
            if t_s >= end:
                events.append(event(t_s, self.node, "fault_end", fault))
            else:
                still.append((fault, start, end))
        self.active = still
        while self._pending and (self._pending[0].at_s is None or self._pending[0].at_s <= t_s):
            fault = self._pending.pop(0)
            end = fault.end_s(t_s)
            self.started += 1
            events.append(event(t_s, self.node, "fault_start", fault, fields=fault.fields,
                                duration_s=fault.duration_s))
            self.on_start(fault, t_s)
            if t_s >= end:
                events.append(event(t_s, self.node, "fault_end", fault))
            else:
                self.active.append((fault, t_s, end))
        return events

    def on_start(self, fault: Fault, t_s: float) -> None:
        """Hook: remember what the fault needs from the moment it starts."""

    def of_kind(self, kind: str):
        return [(f, s) for f, s, _ in self.active if f.kind == kind]


def _selected(index: int, size: int) -> np.ndarray:
    mask = np.zeros(size, bool)
    if index == 0:
        mask[:] = True
    elif 1 <= index <= size:
        mask[index - 1] = True
    return mask


class SensorFaults(ActiveFaults):
    """Sensor-side faults on the voltages y (n_sensors,)."""

    def __init__(self, faults: list[Fault] = (), n_sensors: int = 1):  # type: ignore[assignment]
        super().__init__("sensor", faults)
        self.n = n_sensors
        self._stuck_at: dict[str, np.ndarray] = {}
        self._rngs: dict[str, np.random.Generator] = {}
        self.last_y = np.zeros(n_sensors)

    def on_start(self, fault: Fault, t_s: float) -> None:
        if fault.kind == "sensor_stuck":
            self._stuck_at[fault.id] = self.last_y.copy()
        elif fault.kind == "sensor_noise_burst":
            self._rngs[fault.id] = np.random.default_rng(int(fault.fields["seed"]))

    @property
    def silent(self) -> bool:
        """A ``sensor_dropout`` with ``mode: silent`` is active: publish nothing."""
        return any(f.fields["mode"] == "silent" for f, _ in self.of_kind("sensor_dropout"))

    def apply(self, y: np.ndarray, noise_v: np.ndarray) -> np.ndarray:
        """The voltages after the active faults; ``noise_v`` is the measurement noise of this sample
        (a lost signal still shows it). Remembers the unfaulted value for a later ``sensor_stuck``."""
        clean = np.asarray(y, float)
        out = clean.copy()
        for fault, _, _ in self.active:
            f = fault.fields
            mask = _selected(f.get("sensor", 0), self.n)
            if fault.kind == "sensor_dropout":
                out[mask] = np.asarray(noise_v, float)[mask]
            elif fault.kind == "sensor_bias":
                out[mask] += f["bias_v"]
            elif fault.kind == "sensor_noise_burst":
                out[mask] += f["rms_v"] * self._rngs[fault.id].standard_normal(int(mask.sum()))
            elif fault.kind == "sensor_stuck":
                out[mask] = self._stuck_at[fault.id][mask]
        self.last_y = clean
        return out


class ActuatorFaults(ActiveFaults):
    """Plant-side (actuator and amplifier) faults on the applied voltages (n_actuators,)."""

    def __init__(self, faults: list[Fault] = (), n_actuators: int = 1):  # type: ignore[assignment]
        super().__init__("plant", faults)
        self.n = n_actuators
        self._stuck_at: dict[str, np.ndarray] = {}
        self.last_v = np.zeros(n_actuators)

    def on_start(self, fault: Fault, t_s: float) -> None:
        if fault.kind == "actuator_stuck":
            self._stuck_at[fault.id] = self.last_v.copy()

    def apply(self, volts: np.ndarray) -> np.ndarray:
        commanded = np.asarray(volts, float)
        out = commanded.copy()
        for fault, _, _ in self.active:
            f = fault.fields
            mask = _selected(f.get("actuator", 0), self.n)
            if fault.kind == "actuator_stuck":
                out[mask] = self._stuck_at[fault.id][mask]
            elif fault.kind == "actuator_lost":
                out[mask] = 0.0
            elif fault.kind == "actuator_saturation":
                out[mask] = np.clip(out[mask], -f["limit_v"], f["limit_v"])
        self.last_v = out
        return out


class TunnelFaults(ActiveFaults):
    """Tunnel-side faults: the gust offset and injected set-points."""

    def __init__(self, faults: list[Fault] = ()):  # type: ignore[assignment]
        super().__init__("tunnel", faults)
        self.setpoints: list[tuple[Fault, float]] = []

    def on_start(self, fault: Fault, t_s: float) -> None:
        if fault.kind == "setpoint":
            self.setpoints.append((fault, fault.fields["value_m_s"]))

    def gust_m_s(self) -> float:
        return sum(f.fields["delta_m_s"] for f, _ in self.of_kind("tunnel_gust"))


@dataclass
class _Watch:
    fault_id: str
    kind: str
    start_s: float
    end_s: float | None
    before_m: float
    outcome: str | None = None


class FaultJudge:
    """The outcome of every fault from the tip amplitude and the trip (see the module docstring).

    Parameters
    ----------
    settle_s : float
        Simulation time after a fault's end within which the amplitude must be back.
    recovered_floor_m : float
        Amplitude always counted as recovered (below the noise-driven level of a healthy loop).
    """

    def __init__(self, settle_s: float = 2.0, recovered_floor_m: float = 0.5e-3):
        self.settle_s = float(settle_s)
        self.recovered_floor_m = float(recovered_floor_m)
        self._watch: dict[str, _Watch] = {}
        self.outcomes: dict[str, str] = {}

    def on_event(self, ev: dict, amplitude_m: float) -> list[dict]:
        """Feed an event of any node; returns outcome events decided at once (``held``)."""
        fid, name = ev.get("id"), ev.get("event")
        if not fid:
            return []
        t_s = float(ev.get("t_s", 0.0))
        if name == "fault_start" and fid not in self._watch:
            self._watch[fid] = _Watch(fid, ev.get("kind", ""), t_s, None, amplitude_m)
        elif name == "fault_end" and fid in self._watch:
            self._watch[fid].end_s = t_s
        elif name == "refused" and fid in self._watch:
            return [self._decide(self._watch[fid], t_s, "held", ev.get("reason", ""))]
        return []

    def _decide(self, w: _Watch, t_s: float, outcome: str, detail: str = "") -> dict:
        w.outcome = outcome
        self.outcomes[w.fault_id] = outcome
        # the fault's start and end as the judge saw them: a reader that missed the events of a node it
        # matched late (a restarted controller killed again soon after) still has them from here
        return {"t_s": round(t_s, 9), "node": "tunnel", "event": "outcome", "id": w.fault_id,
                "kind": w.kind, "outcome": outcome, "detail": detail, "start_s": w.start_s, "end_s": w.end_s}

    def update(self, t_s: float, amplitude_m: float, tripped: bool) -> list[dict]:
        """Advance on a tip sample; returns the outcome events decided now."""
        out = []
        for w in self._watch.values():
            if w.outcome is not None:
                continue
            if tripped:
                out.append(self._decide(w, t_s, "tripped"))
                continue
            if w.end_s is None:
                continue
            bound = max(2.0 * w.before_m, self.recovered_floor_m)
            if t_s - w.end_s >= 0.2 and amplitude_m <= bound:  # past the fault's own transient
                out.append(self._decide(w, t_s, "recovered", f"amplitude {amplitude_m:.3g} m <= {bound:.3g} m"))
            elif t_s - w.end_s > self.settle_s:
                out.append(self._decide(w, t_s, "not_recovered", f"amplitude {amplitude_m:.3g} m > {bound:.3g} m"))
        return out

    def finish(self, t_s: float, tripped: bool) -> list[dict]:
        """At the end of the run: the faults still undecided (tripped, or still active)."""
        out = []
        for w in self._watch.values():
            if w.outcome is None:
                out.append(self._decide(w, t_s, "tripped" if tripped else "unresolved",
                                        "" if tripped else "run ended before the outcome was known"))
        return out


class RestartSupervisor:
    """Watches each controller started again for a ``controller_restart`` fault until it engages, and
    says when to start it once more (the launcher's side; no ROS).

    A restarted controller that does not engage within ``engage_timeout_s`` of wall time from its
    start is killed and started again, at most ``max_attempts`` starts in all; the last start is left
    running (it engages when it can, as a single start always did) and no longer watched. This is how a rig's
    supervisor treats a node that came up but never joined the loop: on this host a restarted
    controller received every sensor sample but not one ``/tunnel/airspeed`` message, or no sample
    at all, in about 2 of 30 restarts under heavy load (and once for 400 s), while a second start
    of the same process joins at once; the cause lies in the middleware's discovery of the new
    process and was not isolated. Engagement is seen from the controller's ``fault_end`` event or
    from its status (``engagements`` > 0).
    """

    def __init__(self, engage_timeout_s: float = 20.0, max_attempts: int = 3):
        if not engage_timeout_s > 0:
            raise ValueError(f"engage_timeout_s must be > 0 s, got {engage_timeout_s}")
        if max_attempts < 1:
            raise ValueError(f"max_attempts must be >= 1, got {max_attempts}")
        self.engage_timeout_s = float(engage_timeout_s)
        self.max_attempts = int(max_attempts)
        self._waiting: dict[str, tuple[float, int]] = {}  # fault id -> (start time, attempt)
        self.retries = 0
        self.given_up: list[str] = []

    def started(self, fault_id: str, now: float, attempt: int = 1) -> None:
        """The controller for ``fault_id`` was started (its ``attempt``-th start) at ``now``."""
        self._waiting[fault_id] = (now, attempt)

    def engaged(self, fault_id: str) -> None:
        self._waiting.pop(fault_id, None)

    def abandon(self, fault_id: str) -> None:
        """Another fault killed this controller before it engaged: stop watching it."""
        self._waiting.pop(fault_id, None)

    @property
    def waiting(self) -> dict[str, tuple[float, int]]:
        return dict(self._waiting)

    def overdue(self, now: float) -> list[tuple[str, int, bool]]:
        """The restarts not engaged in time: (fault id, attempts so far, whether to start it again).
        One at ``max_attempts`` is given up: left running, no longer watched."""
        out = []
        for fid, (t0, attempt) in list(self._waiting.items()):
            if now - t0 < self.engage_timeout_s:
                continue
            again = attempt < self.max_attempts
            if again:
                self.retries += 1
            else:
                self.given_up.append(fid)
            del self._waiting[fid]
            out.append((fid, attempt, again))
        return out
