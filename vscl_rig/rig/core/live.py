"""ROS-free logic of the live view: the Foxglove bridge's and the flutter-test console's rules.

What lives here (and is unit-tested without ROS):

- :class:`DropOldestQueue`: the bounded hand-off between the ROS thread and a server thread; a full
  queue drops its oldest item, so a slow consumer never blocks the producer (the rig).
- :class:`Decimator` and :func:`parse_decimation`: forward every N-th message of a topic.
- :class:`Access` and :func:`is_loopback`: who may send commands (controls off unless allowed; a
  token when the server listens on a non-loopback address).
- :func:`parse_console_command` and :func:`decode_client_command`: every client message is checked
  here (size, JSON/CDR shape, topic, field types, finite values, confirmation) before anything
  reaches a node; the result is a typed :class:`Command` or a :class:`LiveInputError` naming the field.
- :class:`ConsoleState`: the console's view of the rig: decimated strip-chart samples, the
  monitor's estimates and predictions, the rig's state from ``/diagnostics``, and the model's p-k
  curves; :meth:`ConsoleState.frame` is what the page receives.

The monitor topics' layouts (``/monitor/estimates``: rows of ``time_s airspeed_m_s mode
frequency_hz damping_g frequency_std_hz damping_g_std``; ``/monitor/predictions``: one
``DiagnosticStatus`` per method named ``monitor/prediction/<method>``) are read as documented in
the README's topic table.
"""

from __future__ import annotations

import hmac
import ipaddress
import json
import math
import threading
from collections import deque
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any, cast

from vscl_rig.errors import VsclError
from vscl_rig.rig.topics import AIRSPEED_SETPOINT, CONTROLLER_ENABLE, RESET_TRIP, TUNNEL_HOLD

#: Largest client message accepted (bytes); a command is a few dozen bytes.
MAX_CLIENT_MESSAGE_BYTES = 4096

#: The command topics a client may publish on, their message types and the console's command name.
COMMAND_TOPICS: dict[str, str] = {
    AIRSPEED_SETPOINT: "std_msgs/msg/Float64",
    TUNNEL_HOLD: "std_msgs/msg/Bool",
    CONTROLLER_ENABLE: "std_msgs/msg/Bool",
    RESET_TRIP: "std_msgs/msg/Empty",
}
CONSOLE_COMMANDS: dict[str, str] = {
    "setpoint": AIRSPEED_SETPOINT,
    "hold": TUNNEL_HOLD,
    "controller_enable": CONTROLLER_ENABLE,
    "reset_trip": RESET_TRIP,
}

#: Columns of one ``/monitor/estimates`` row (a publisher of the first seven only, without ``track``,
#: is read too: its rows get track = mode).
ESTIMATE_COLUMNS = ("time_s", "airspeed_m_s", "mode", "frequency_hz", "damping_g", "frequency_std_hz",
                    "damping_g_std", "track")
PREDICTION_PREFIX = "monitor/prediction/"


class LiveInputError(VsclError, ValueError):
    """A client message refused (the message names the field and the value)."""


class AccessDenied(VsclError, PermissionError):
    """A command from a client that may not send commands."""


# ------------------------------------------------------------------------------------- plumbing
class DropOldestQueue:
    """Thread-safe bounded FIFO; :meth:`put` never blocks and drops the oldest item when full.

    Parameters
    ----------
    maxlen : int
        Capacity (>= 1).
    """

    def __init__(self, maxlen: int):
        if maxlen < 1:
            raise ValueError(f"maxlen={maxlen!r}: must be >= 1")
        self._items: deque = deque(maxlen=maxlen)
        self._lock = threading.Lock()
        self.dropped = 0

    def put(self, item) -> None:
        with self._lock:
            if len(self._items) == self._items.maxlen:
                self.dropped += 1
            self._items.append(item)

    def drain(self) -> list:
        """Every queued item, oldest first (the queue is then empty)."""
        with self._lock:
            items = list(self._items)
            self._items.clear()
        return items

    def __len__(self) -> int:
        return len(self._items)


class Decimator:
    """Pass every ``factor``-th call of :meth:`keep` (the first one included)."""

    __slots__ = ("factor", "_count")

    def __init__(self, factor: int):
        if int(factor) != factor or factor < 1:
            raise LiveInputError(f"decimation {factor!r}: must be an integer >= 1")
        self.factor = int(factor)
        self._count = 0

    def keep(self) -> bool:
        keep = self._count == 0
        self._count = (self._count + 1) % self.factor
        return keep


def parse_decimation(text: str, known_topics: Iterable[str], what: str = "decimation") -> dict[str, int]:
    """``"/plant/state=10,/sensor/voltage=2"`` -> ``{topic: factor}`` (empty text: ``{}``).

    Raises
    ------
    LiveInputError
        Unknown topic, or a factor that is not an integer >= 1.
    """
    known = set(known_topics)
    out: dict[str, int] = {}
    for item in (s.strip() for s in text.split(",")):
        if not item:
            continue
        topic, sep, value = item.partition("=")
        if not sep:
            raise LiveInputError(f"{what} {item!r}: expected TOPIC=N, e.g. /plant/state=10")
        if topic not in known:
            raise LiveInputError(f"{what} {item!r}: unknown topic {topic!r} (topics: {', '.join(sorted(known))})")
        try:
            factor = int(value)
        except ValueError:
            factor = 0
        if factor < 1:
            raise LiveInputError(f"{what} {item!r}: N must be an integer >= 1, got {value!r}")
        out[topic] = factor
    return out


def is_loopback(address: str) -> bool:
    """Whether a bind address only accepts connections from this machine."""
    if address in ("localhost", ""):
        return address == "localhost"
    try:
        return ipaddress.ip_address(address).is_loopback
    except ValueError:
        return False


@dataclass(frozen=True)
class Access:
    """Who may command the rig through a live-view server.

    Attributes
    ----------
    allow_control : bool
        Controls are enabled at all (``--allow-control`` for the bridge; the console's default).
    token : str
        When not empty, a command must carry this token (servers bound to a non-loopback address).
    """

    allow_control: bool
    token: str = ""

    def check(self, presented: object) -> None:
        """Raise :class:`AccessDenied` unless a command with this token may pass (``presented``: what
        the client sent, of any type: only the configured token string passes)."""
        if not self.allow_control:
            raise AccessDenied("read-only: controls are disabled on this server")
        if self.token and not (isinstance(presented, str)
                               and hmac.compare_digest(presented.encode(), self.token.encode())):
            raise AccessDenied("read-only: this server needs the control token printed at its start-up")

    def may_control(self, presented: object) -> bool:
        try:
            self.check(presented)
        except AccessDenied:
            return False
        return True


# ------------------------------------------------------------------------------------- commands
@dataclass(frozen=True)
class Command:
    """A validated operator command for one of :data:`COMMAND_TOPICS`.

    Attributes
    ----------
    topic : str
    value : float, bool or None
        ``std_msgs/Float64.data`` (m/s), ``std_msgs/Bool.data``, or None for ``std_msgs/Empty``.
    """

    topic: str
    value: float | bool | None = None


def needs_confirmation(command: Command, airspeed_m_s: float | None, verified_max_m_s: float | None) -> bool:
    """Whether a command asks for confirmation: the rig is, or would be sent, above the model's
    verified closed-loop range (``closed_loop_verified_max_m_s`` of the model file)."""
    if verified_max_m_s is None:
        return False
    if airspeed_m_s is not None and airspeed_m_s > verified_max_m_s:
        return True
    # a setpoint command's value is the float its parser checked (parse_console_command, decode_client_command)
    return command.topic == AIRSPEED_SETPOINT and cast(float, command.value) > verified_max_m_s


def _finite_airspeed(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise LiveInputError(f"{where}={value!r}: must be a number (m/s)")
    value = float(value)
    if not math.isfinite(value) or value < 0.0:
        raise LiveInputError(f"{where}={value!r}: must be a finite airspeed >= 0 m/s")
    return value


def parse_console_command(text: str | bytes) -> tuple[Command, str | None, bool]:
    """One console client message -> (command, token, confirmed).

    The message is a JSON object ``{"type": "command", "command": NAME, "value": ..., "token": ...,
    "confirmed": bool}`` with NAME one of :data:`CONSOLE_COMMANDS` (``setpoint`` takes a number in
    m/s, ``hold`` and ``controller_enable`` a boolean, ``reset_trip`` nothing).

    Raises
    ------
    LiveInputError
        Oversized, not JSON, not an object, unknown command or field, wrong value type.
    """
    size = len(text.encode() if isinstance(text, str) else text)
    if size > MAX_CLIENT_MESSAGE_BYTES:
        raise LiveInputError(f"message of {size} bytes refused (at most {MAX_CLIENT_MESSAGE_BYTES})")
    try:
        msg = json.loads(text)
    except (ValueError, UnicodeDecodeError) as exc:
        raise LiveInputError(f"message is not JSON ({exc})") from None
    if not isinstance(msg, dict):
        raise LiveInputError(f"message {type(msg).__name__}: must be a JSON object")
    unknown = set(msg) - {"type", "command", "value", "token", "confirmed", "id"}
    if unknown:
        raise LiveInputError(f"message field(s) {sorted(unknown)} unknown")
    if msg.get("type") != "command":
        raise LiveInputError(f"type={msg.get('type')!r}: expected 'command'")
    name = msg.get("command")
    if name not in CONSOLE_COMMANDS:
        raise LiveInputError(f"command={name!r}: expected one of {', '.join(CONSOLE_COMMANDS)}")
    topic = CONSOLE_COMMANDS[name]
    value = msg.get("value")
    if name == "setpoint":
        command = Command(topic, _finite_airspeed(value, "value"))
    elif name in ("hold", "controller_enable"):
        if not isinstance(value, bool):
            raise LiveInputError(f"{name} value={value!r}: must be true or false")
        command = Command(topic, value)
    else:
        if value is not None:
            raise LiveInputError(f"reset_trip value={value!r}: takes no value")
        command = Command(topic, None)
    token = msg.get("token")
    if token is not None and not isinstance(token, str):
        raise LiveInputError("token: must be a string")
    confirmed = msg.get("confirmed", False)
    if not isinstance(confirmed, bool):
        raise LiveInputError(f"confirmed={confirmed!r}: must be true or false")
    return command, token, confirmed


def _schema_type(schema_name: str) -> str:
    """``std_msgs/Float64`` or ``std_msgs/msg/Float64`` -> ``std_msgs/msg/Float64``."""
    parts = schema_name.split("/")
    if len(parts) == 2:
        parts = [parts[0], "msg", parts[1]]
    return "/".join(parts)


def check_client_channel(topic: str, encoding: str, schema_name: str) -> str:
    """Check a channel a Foxglove client advertises for publishing; return the ROS type.

    Raises
    ------
    LiveInputError
        A topic that is not an operator command, a type that is not the topic's, or an encoding
        other than ``cdr`` / ``json``.
    """
    if topic not in COMMAND_TOPICS:
        raise LiveInputError(f"client channel {topic!r} refused: clients may publish only on "
                             f"{', '.join(COMMAND_TOPICS)}")
    expected = COMMAND_TOPICS[topic]
    if _schema_type(schema_name or "") != expected:
        raise LiveInputError(f"client channel {topic!r}: schema {schema_name!r} refused (expected {expected})")
    if encoding not in ("cdr", "json"):
        raise LiveInputError(f"client channel {topic!r}: encoding {encoding!r} refused (cdr or json)")
    return expected


def decode_client_command(topic: str, encoding: str, data: bytes, deserialize_cdr) -> Command:
    """A Foxglove client's message on a checked command channel -> :class:`Command`.

    Parameters
    ----------
    topic : str
        One of :data:`COMMAND_TOPICS` (see :func:`check_client_channel`).
    encoding : ``"cdr"`` or ``"json"``
    data : bytes
    deserialize_cdr : callable (bytes, ROS type name) -> message
        CDR decoder (rclpy's or rosbags'); its exceptions mean a malformed message.

    Raises
    ------
    LiveInputError
        Oversized or malformed data, or a value that is not finite / not of the field's type.
    """
    if len(data) > MAX_CLIENT_MESSAGE_BYTES:
        raise LiveInputError(f"{topic}: message of {len(data)} bytes refused (at most {MAX_CLIENT_MESSAGE_BYTES})")
    msgtype = COMMAND_TOPICS[topic]
    if encoding == "json":
        try:
            obj = json.loads(data)
        except (ValueError, UnicodeDecodeError) as exc:
            raise LiveInputError(f"{topic}: message is not JSON ({exc})") from None
        if not isinstance(obj, dict):
            raise LiveInputError(f"{topic}: message must be a JSON object")
        extra = set(obj) - ({"data"} if msgtype != "std_msgs/msg/Empty" else set())
        if extra:
            raise LiveInputError(f"{topic}: unknown field(s) {sorted(extra)}")
        value = obj.get("data")
    else:
        try:
            msg = deserialize_cdr(bytes(data), msgtype)
        except Exception as exc:  # any decoder error is a malformed message
            raise LiveInputError(f"{topic}: malformed CDR message ({exc})") from None
        value = getattr(msg, "data", None)
    if msgtype == "std_msgs/msg/Float64":
        return Command(topic, _finite_airspeed(value, f"{topic} data"))
    if msgtype == "std_msgs/msg/Bool":
        if not isinstance(value, bool):
            raise LiveInputError(f"{topic} data={value!r}: must be true or false")
        return Command(topic, value)
    return Command(topic, None)


# ------------------------------------------------------------------------------------- console view
class SeriesBuffer:
    """(t, value) samples of one strip chart at most every ``min_interval_s`` of simulation time,
    collected between two frames (bounded: a page that does not take them loses the oldest)."""

    __slots__ = ("min_interval_s", "samples", "last", "_next_t")

    def __init__(self, min_interval_s: float, maxlen: int = 20000):
        self.min_interval_s = float(min_interval_s)
        self.samples: deque[tuple[float, float]] = deque(maxlen=maxlen)
        self.last: tuple[float, float] | None = None
        self._next_t = -math.inf

    def add(self, t_s: float, value: float) -> None:
        if not math.isfinite(value):
            return
        if t_s < self._next_t - self.min_interval_s:  # time went back (a new run): start again
            self._next_t = -math.inf
        if t_s >= self._next_t:
            self._next_t = t_s + self.min_interval_s * (1 - 1e-9)
            self.samples.append((t_s, value))
            self.last = (t_s, value)

    def take(self) -> list[list[float]]:
        out = [[round(t, 6), v] for t, v in self.samples]
        self.samples.clear()
        return out


def parse_estimates(data: list[float], dims: list[tuple[str, int]]) -> list[dict[str, float | None]]:
    """``/monitor/estimates`` (Float64MultiArray data and layout dims as (label, size)) -> rows.

    Raises
    ------
    LiveInputError
        A layout other than rows x 8 (or the first 7) columns, or data of another length.
    """
    width = dims[1][1] if len(dims) == 2 else -1
    if width not in (len(ESTIMATE_COLUMNS), len(ESTIMATE_COLUMNS) - 1):
        raise LiveInputError(f"/monitor/estimates layout {dims!r}: expected rows x {len(ESTIMATE_COLUMNS)} "
                             f"(or rows x 7 without track)")
    rows = dims[0][1]
    if len(data) != rows * width:
        raise LiveInputError(f"/monitor/estimates: {len(data)} values for {rows} rows x {width}")
    out = []
    for i in range(rows):
        row = dict(zip(ESTIMATE_COLUMNS[:width], data[i * width:(i + 1) * width], strict=True))
        row.setdefault("track", row["mode"])
        if all(math.isfinite(row[k]) for k in ("airspeed_m_s", "frequency_hz", "damping_g", "mode", "track")):
            row["mode"], row["track"] = int(row["mode"]), int(row["track"])
            out.append({k: (None if not math.isfinite(v) else v) for k, v in row.items()})
    return out


def parse_prediction(name: str, values: dict[str, str]) -> dict[str, Any] | None:
    """One ``/monitor/predictions`` status -> {method, airspeed_m_s, predicted_flutter_m_s, low_m_s,
    high_m_s, kind, based_on_m_s}; None for a status of another name."""
    if not name.startswith(PREDICTION_PREFIX):
        return None

    def number(key):
        try:
            v = float(values.get(key, "nan"))
        except ValueError:
            return None
        return v if math.isfinite(v) else None

    based = []
    for part in values.get("based_on_m_s", "").split(","):
        try:
            based.append(float(part))
        except ValueError:
            continue
    return {"method": name[len(PREDICTION_PREFIX):], "airspeed_m_s": number("airspeed_m_s"),
            "predicted_flutter_m_s": number("predicted_flutter_m_s"), "low_m_s": number("low_m_s"),
            "high_m_s": number("high_m_s"), "kind": values.get("kind", "none"), "based_on_m_s": based}


@dataclass
class RigState:
    """The rig's state as the console shows it (from ``/diagnostics``)."""

    running: bool = False
    held: bool = False
    hold_reason: str = ""
    tripped: bool = False
    trip_reason: str = ""
    tunnel_state: str = "-"
    airspeed_m_s: float | None = None
    setpoint_m_s: float | None = None
    controller_enabled: bool | None = None
    controller_message: str = ""
    overruns: int | None = None
    steps: int | None = None
    sim_time_s: float | None = None
    messages: dict[str, str] = field(default_factory=dict)


def _bool(values: dict[str, str], key: str) -> bool:
    return values.get(key) == "true"


def _num(values: dict[str, str], key: str) -> float | None:
    try:
        v = float(values[key])
    except (KeyError, ValueError):
        return None
    return v if math.isfinite(v) else None


class ConsoleState:
    """What the console shows, updated from the ROS thread and read by the server thread.

    Parameters
    ----------
    chart_rate_hz : float
        Strip-chart samples per second of simulation time (airspeed, tip, voltage).
    model_info : dict
        From :func:`model_summary` (p-k curves, flutter speed, verified range); may be empty.
    max_estimates : int
        The most recent estimates kept for the V-g / V-f plots.
    """

    def __init__(self, chart_rate_hz: float, model_info: dict | None = None, max_estimates: int = 5000):
        self._lock = threading.Lock()
        self.series = {name: SeriesBuffer(1.0 / chart_rate_hz) for name in ("airspeed", "tip", "voltage")}
        self.model_info = dict(model_info or {})
        self._max_estimates = max_estimates
        self.estimates: deque[dict] = deque(maxlen=max_estimates)
        self._new_estimates: list[dict] = []
        self.predictions: dict[str, dict] = {}
        self.rig = RigState()
        self._last_plant_s: float | None = None
        self.rejected = 0

    # --- inputs (ROS thread)
    def add_sample(self, series: str, t_s: float, value: float) -> None:
        with self._lock:
            self.series[series].add(t_s, value)

    def add_estimates(self, rows: list[dict]) -> None:
        with self._lock:
            self.estimates.extend(rows)
            self._new_estimates.extend(rows)
            del self._new_estimates[:-self._max_estimates]

    def add_diagnostics(self, statuses: list[tuple[str, str, dict[str, str]]], now_s: float) -> None:
        """``[(name, message, {key: value})]`` of one DiagnosticArray; ``now_s`` a monotonic time."""
        with self._lock:
            rig = self.rig
            for name, message, values in statuses:
                prediction = parse_prediction(name, values)
                if prediction is not None:
                    self.predictions[prediction["method"]] = prediction
                    continue
                node = name.split("/", 1)[-1]
                rig.messages[node] = message
                if name == "vscl_rig/tunnel":
                    rig.tripped = _bool(values, "tripped")
                    rig.trip_reason = values.get("trip_reason", "")
                    rig.held = _bool(values, "held")
                    rig.hold_reason = values.get("hold_reason", "")
                    rig.tunnel_state = values.get("state", "-")
                    rig.airspeed_m_s = _num(values, "airspeed_m_s")
                    rig.setpoint_m_s = _num(values, "setpoint_m_s")
                elif name == "vscl_rig/controller":
                    rig.controller_enabled = _bool(values, "enabled")
                    rig.controller_message = message
                elif name == "vscl_rig/plant":
                    overruns, steps = _num(values, "overruns"), _num(values, "steps")
                    rig.overruns = None if overruns is None else int(overruns)
                    rig.steps = None if steps is None else int(steps)
                    rig.sim_time_s = _num(values, "sim_time_s")
                    self._last_plant_s = now_s

    def add_predictions(self, statuses: list[tuple[str, dict[str, str]]]) -> None:
        with self._lock:
            for name, values in statuses:
                prediction = parse_prediction(name, values)
                if prediction is not None:
                    self.predictions[prediction["method"]] = prediction

    def set_model(self, model_info: dict) -> None:
        with self._lock:
            self.model_info = dict(model_info)

    def verified_max_m_s(self) -> float | None:
        with self._lock:
            return self.model_info.get("closed_loop_verified_max_m_s")

    def current_airspeed_m_s(self) -> float | None:
        with self._lock:
            last = self.series["airspeed"].last
            return last[1] if last is not None else self.rig.airspeed_m_s

    # --- output (server thread)
    def frame(self, now_s: float, stale_after_s: float = 2.0) -> dict[str, Any]:
        """New samples since the last frame, new estimates, predictions and the rig state (JSON-able)."""
        with self._lock:
            rig = self.rig
            rig.running = self._last_plant_s is not None and now_s - self._last_plant_s < stale_after_s
            frame = {
                "type": "frame",
                "series": {name: s.take() for name, s in self.series.items()},
                "estimates": self._new_estimates,
                "predictions": list(self.predictions.values()),
                "state": {k: v for k, v in rig.__dict__.items()},
            }
            self._new_estimates = []
        return frame

    def snapshot(self) -> dict[str, Any]:
        """What a newly connected page needs first: the model curves and every kept estimate."""
        with self._lock:
            return {"type": "hello", "model": self.model_info, "estimates": list(self.estimates)}


def model_summary(model) -> dict[str, Any]:
    """The console's model information of a :class:`~vscl_rig.model.aeroelastic.plant.PlantModel`:
    p-k curves per mode (V, g, f), flutter and divergence speeds, the verified closed-loop range, the
    number of actuators and why the model is open loop only (None when it has a controller)."""
    info: dict[str, Any] = {
        "plate": getattr(model, "plate_name", ""),
        "n_actuators": int(getattr(model, "n_actuators", 0)),
        "open_loop_only": getattr(model, "open_loop_only", None),
        "flutter_speed_m_s": model.flutter_speed_m_s,
        "flutter_frequency_hz": model.flutter_frequency_hz,
        "divergence_speed_m_s": getattr(model, "divergence_speed_m_s", None),
        "airspeed_range_m_s": [float(x) for x in model.airspeed_range_m_s],
        "closed_loop_verified_max_m_s": model.closed_loop_verified_max_m_s,
        "pk_curves": [],
    }
    if model.pk_table is not None:
        for i, table in enumerate(model.pk_table):
            info["pk_curves"].append({"mode": i + 1, "airspeed_m_s": [float(v) for v in table[:, 0]],
                                      "damping_g": [float(v) for v in table[:, 2]],
                                      "frequency_hz": [float(v) for v in table[:, 3]]})
    for key in ("flutter_speed_m_s", "flutter_frequency_hz", "divergence_speed_m_s", "closed_loop_verified_max_m_s"):
        v = info[key]
        info[key] = None if v is None or not math.isfinite(float(v)) else float(v)
    return info
