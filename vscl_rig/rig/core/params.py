"""Parameter specifications of the rig nodes and their validation (no ROS).

Each node declares a list of :class:`ParamSpec`. The node shell declares them as ROS parameters,
reads the values given by ``--params-file`` / ``-p`` and passes them to :func:`validate_params`,
which returns the typed values or raises :class:`~vscl_rig.errors.ConfigError` with a message naming
the parameter and the value. The same check runs in the run-time parameter callback; parameters that
are not ``runtime`` are refused at run time. The defaults here are the ones documented in
``config/nodes/*.yaml`` (a test checks that the files agree).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

from vscl_rig.errors import ConfigError
from vscl_rig.rig.core.startup import required_entry

Check = Callable[[Any], str | None]


@dataclass(frozen=True)
class ParamSpec:
    """One node parameter.

    Attributes
    ----------
    name : str
        Parameter name (with units in the name, e.g. ``rate_hz``).
    default : bool, int, float, str or tuple of str
        Default value; its Python type is the parameter's type (an int is accepted for a float; a
        tuple is a string array).
    description : str
        One line for the documentation.
    check : callable or None
        ``check(value) -> None | str``: ``None`` if valid, else what is wrong ("must be > 0").
    runtime : bool
        True if the parameter may be changed while the node runs.
    """

    name: str
    default: Any
    description: str
    check: Check | None = None
    runtime: bool = False

    @property
    def type_name(self) -> str:
        return {bool: "bool", int: "int", float: "float", str: "str", tuple: "string[]"}[type(self.default)]


def params_file_text(node: str) -> str:
    """The documented ``config/nodes/<node>.yaml`` (ROS 2 params-file format, ``/**`` wildcard)."""
    lines = [f"# Parameters of the {node} node (ROS 2 params-file format; override with "
             "--ros-args -p name:=value).",
             "# Defaults = vscl_rig/rig/core/params.py (regenerate with params_file_text); "
             "'run time: yes' parameters may be changed while it runs.", "/**:", "  ros__parameters:"]
    for spec in NODE_PARAMS[node]:
        v = spec.default
        text = _yaml_text(v)
        lines.append(f"    # {spec.description}{' (run time: yes)' if spec.runtime else ''}")
        lines.append(f"    {spec.name}: {text}")
    return "\n".join(lines) + "\n"


def _yaml_text(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, tuple):
        return "[" + ", ".join(f'"{v}"' for v in value) + "]"
    return repr(value)


def positive(value) -> str | None:
    return None if value > 0 else "must be > 0"


def non_negative(value) -> str | None:
    return None if value >= 0 else "must be >= 0"


def at_most(limit: float) -> Check:
    def check(value) -> str | None:
        if value <= 0:
            return "must be > 0"
        return None if value <= limit else f"must be <= {limit:g}"

    return check


def at_most_int(limit: int) -> Check:
    def check(value) -> str | None:
        return None if 0 <= value <= limit else f"must be in 0..{limit}"

    return check


def one_of(*choices: str) -> Check:
    def check(value) -> str | None:
        return None if value in choices else f"must be one of {', '.join(choices)}"

    return check


def parse_cpu_list(text: str) -> set[int]:
    """``"0"``, ``"0,2"``, ``"1-3"`` -> set of CPU numbers (``""``: empty = no pinning). ValueError if bad."""
    cpus: set[int] = set()
    for part in filter(None, (p.strip() for p in str(text).split(","))):
        lo, sep, hi = part.partition("-")
        a, b = int(lo), int(hi) if sep else int(lo)
        if a < 0 or b < a:
            raise ValueError(part)
        cpus.update(range(a, b + 1))
    return cpus


def cpu_list(value: str) -> str | None:
    try:
        parse_cpu_list(value)
    except ValueError:
        return "must be a CPU list such as '0', '0,2' or '1-3' (empty: any CPU)"
    return None


def mode_shape(value: str) -> str | None:
    """``flutter`` (critical eigenvector), ``none`` or ``modeN`` (N >= 1)."""
    if value in ("flutter", "none"):
        return None
    if value.startswith("mode") and value[4:].isdigit() and int(value[4:]) >= 1:
        return None
    return "must be 'flutter', 'none' or 'modeN' (N >= 1)"


def coerce(spec: ParamSpec, value: Any, node_name: str) -> Any:
    """Convert a ROS parameter value to the spec's type; raise ConfigError naming the parameter."""
    want = type(spec.default)
    where = f"parameter {node_name}.{spec.name}"
    if want is bool:
        if isinstance(value, bool):
            return value
    elif want is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
    elif want is float:
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            value = float(value)
            if not math.isfinite(value):
                raise ConfigError(f"{where}={value!r}: must be a finite number")
            return value
    elif want is str:
        if isinstance(value, str):
            return value
        if spec.check is cpu_list and isinstance(value, int) and not isinstance(value, bool):
            return str(value)  # `-p cpu_affinity:=0` arrives as an integer
    elif want is tuple:
        if isinstance(value, (list, tuple)) and all(isinstance(v, str) for v in value):
            return tuple(v for v in value if v)
    raise ConfigError(f"{where}={value!r}: expected a {spec.type_name}, got {type(value).__name__}")


def validate_value(spec: ParamSpec, value: Any, node_name: str) -> Any:
    """Coerce and check one value; return it typed or raise ConfigError."""
    typed = coerce(spec, value, node_name)
    if spec.check is not None:
        problem = spec.check(typed)
        if problem:
            raise ConfigError(f"parameter {node_name}.{spec.name}={typed!r}: {problem}")
    return typed


def validate_params(specs: Iterable[ParamSpec], values: dict[str, Any], node_name: str) -> dict[str, Any]:
    """Validate every parameter (missing ones take the default); return name -> typed value."""
    out = {}
    for spec in specs:
        out[spec.name] = validate_value(spec, values.get(spec.name, spec.default), node_name)
    return out


def check_runtime_change(specs: Iterable[ParamSpec], name: str, value: Any, node_name: str) -> Any:
    """Validate a run-time change of one parameter; raise ConfigError if refused."""
    by_name = {s.name: s for s in specs}
    if name not in by_name:
        return value  # ROS-owned parameters such as use_sim_time
    spec = by_name[name]
    if not spec.runtime:
        raise ConfigError(f"parameter {node_name}.{name} cannot be changed at run time (restart the node)")
    return validate_value(spec, value, node_name)


# ---------------------------------------------------------------------------------------------------
# The parameters of each node. Defaults = config/nodes/<node>.yaml.

#: shared by every node: a rig on a real-time host runs its threads under SCHED_RR (core.scheduling)
REAL_TIME_PRIORITY = ParamSpec("real_time_priority", 0, "SCHED_RR priority of the node's thread, its other "
                               "threads one below (1-99; 0 = normal scheduling; needs CAP_SYS_NICE, else a "
                               "warning)", at_most_int(99))

#: shared by every node: the CPUs its threads may run on (the launcher pins the lockstep graph)
CPU_AFFINITY = ParamSpec("cpu_affinity", "", "CPUs the node's threads run on, e.g. '0' or '0,2-3' (empty: any)",
                         cpu_list)

#: shared by every node: with a recorder, the first status waits for every /diagnostics subscriber that
#: must not miss it (the launcher, the tunnel, the recorder), so that the bag holds every status published
DIAGNOSTICS_MIN_SUBSCRIBERS = ParamSpec(
    "diagnostics_min_subscribers", 0, "publish /diagnostics and /rig/events only once /diagnostics has this "
    "many subscribers (0 = at once; `vscl-rig up --record` sets 3: launcher, tunnel, recorder)", non_negative)

def _required_entry_ok(entry: str) -> bool:
    name, topic = required_entry(entry)
    return bool(name) and (not topic or topic.startswith("/"))


#: shared by the nodes with a start-up gate: subscribers that must have matched by name, beside the count
#: (a Foxglove bridge or a monitor also subscribes and could otherwise open the gate before the recorder)
START_REQUIRED_SUBSCRIBERS = ParamSpec(
    "start_required_subscribers", "", "comma-separated node names that must be among the subscribers of the "
    "start-gated publishers before the first message; 'name@/topic' requires it on that topic only (empty = "
    "none; `vscl-rig up --record` sets 'recorder', a lockstep monitor adds 'monitor' where it subscribes)",
    lambda v: None if not v or all(_required_entry_ok(n) for n in v.split(","))
    else "must be node names (or name@/topic) separated by commas")

#: shared by the nodes that apply faults: the scenario file of `vscl-rig up --faults`
FAULTS_FILE = ParamSpec("faults_file", "", "fault scenario YAML (see vscl_rig/rig/core/faults.py; empty = none; "
                        "/rig/fault adds faults at run time)")

PLANT_PARAMS = [
    ParamSpec("model_file", "", "plant model file (.npz from `vscl-rig build`); required"),
    ParamSpec("rate_hz", 1000.0, "integration step rate (simulation time), Hz", at_most(20000.0)),
    ParamSpec("aero_model", "rfa", "'rfa' (Roger model with lag states, default) or 'frozen_k' "
              "(k of the critical p-k mode at each V)", one_of("rfa", "frozen_k")),
    ParamSpec("clock_rate_hz", 100.0, "/clock publication rate in simulation time (0 = every step)",
              non_negative),
    ParamSpec("real_time_factor", 1.0, "simulated seconds per wall second in real-time mode",
              at_most(100.0)),
    ParamSpec("lockstep", False, "wait for the controller's command and the tunnel's airspeed each step"),
    REAL_TIME_PRIORITY,
    CPU_AFFINITY,
    ParamSpec("lockstep_timeout_s", 1.0, "lockstep: wall time to wait for a command/airspeed "
              "before treating it as stale", positive),
    ParamSpec("startup_timeout_s", 60.0, "lockstep: wall time to wait for the first command", positive),
    ParamSpec("prestart_timeout_s", 120.0, "wall time to wait before the first step for the first airspeed and "
              "the subscribers; then the plant ends with one error line naming what it waited for, exit code 5 "
              "(0 = no limit; `vscl-rig up` sets 0: its --startup-timeout bounds the start)", non_negative),
    ParamSpec("start_min_subscribers", 1, "wait until /plant/state and /plant/tip_displacement have "
              "this many subscribers each before step 1 (sensor, tunnel; +1 per recorder or probe that must not "
              "miss the start)", non_negative),
    ParamSpec("clock_min_subscribers", 0, "... and /clock this many (no rig node subscribes to it; "
              "`vscl-rig up --record` sets 1: the recorder)", non_negative),
    ParamSpec("command_timeout_s", 0.05, "real-time: a command older than this (wall s) is stale and "
              "the actuator voltage goes to zero", positive, runtime=True),
    ParamSpec("airspeed_quantum_m_s", 0.01, "airspeed resolution of the cached discretisations "
              "(0 = exact: rediscretise whenever V changes)", non_negative),
    ParamSpec("initial_disturbance_m", 0.001, "initial tip displacement of the disturbance shape, m"),
    ParamSpec("initial_disturbance_shape", "flutter", "'flutter' (critical eigenvector at the "
              "flutter speed), 'modeN' or 'none'", mode_shape),
    ParamSpec("tip_force_noise_rms_n", 1.0, "white tip-force disturbance, rms N per step",
              non_negative, runtime=True),
    ParamSpec("noise_seed", 1, "seed of the tip-force noise (numpy default_rng)"),
    ParamSpec("tip_excitation_pulse_n", 0.0, "the rig's tip exciter: rectangular tip-force pulses of this amplitude, "
              "random sign, for identification (0 = none; any plate, with or without patches)", non_negative,
              runtime=True),
    ParamSpec("tip_excitation_rms_n", 0.0, "the rig's tip exciter: white random tip force, rms N per step "
              "(0 = none; adds to the pulses and to the disturbance noise)", non_negative, runtime=True),
    ParamSpec("tip_excitation_pulse_width_s", 0.005, "width of the tip exciter's pulses, s", positive),
    ParamSpec("tip_excitation_pulse_period_s", 0.5, "mean interval of the tip exciter's pulses, s (each drawn "
              "from 0.75-1.25 x; at least 4 widths)", positive),
    ParamSpec("tip_excitation_seed", 5, "seed of the tip exciter (numpy default_rng)"),
    ParamSpec("divergence_limit_m", 1.0, "tip displacement treated as divergence (state frozen, "
              "rig trips)", positive),
    ParamSpec("diagnostics_period_s", 0.2, "wall time between /diagnostics messages", positive),
    ParamSpec("time_policy", "slip", "real time, after a host pause: 'slip' (simulation time pauses with the "
              "host, the plant waits for a late command) or 'catch_up' (missed steps integrated with the held "
              "command)", one_of("slip", "catch_up")),
    ParamSpec("slip_max_wait_s", 0.5, "slip: longest wall-time wait for a late command before going on "
              "with the held one", positive),
    ParamSpec("max_tip_force_n", 1000.0, "/plant/tip_force above this magnitude is refused, N", positive),
    ParamSpec("max_tip_impulse_n_s", 10.0, "/plant/tip_impulse above this magnitude is refused, N s", positive),
    FAULTS_FILE,
    DIAGNOSTICS_MIN_SUBSCRIBERS,
    START_REQUIRED_SUBSCRIBERS,
]

SENSOR_PARAMS = [
    ParamSpec("model_file", "", "plant model file (sensor matrix Cs); required"),
    ParamSpec("sample_rate_hz", 0.0, "sample rate in simulation time, Hz (0 = every plant step; "
              "lockstep needs 0)", non_negative),
    ParamSpec("noise_rms_v", 0.005, "white measurement noise, rms V", non_negative, runtime=True),
    ParamSpec("noise_seed", 2, "seed of the measurement noise (numpy default_rng)"),
    ParamSpec("adc_lsb_v", 0.003, "ADC resolution (one least significant bit), V (0 = none); "
              "default: 16 bit over +/-100 V", non_negative),
    ParamSpec("adc_range_v", 100.0, "ADC input range +/-, V (clipped; bkwd1: about 7 V per mm of "
              "flutter-mode tip displacement)", positive),
    ParamSpec("lockstep", False, "lockstep graph (sample every plant step)"),
    ParamSpec("start_min_subscribers", 1, "publish the first sample only once /sensor/voltage has this many "
              "subscribers (the controller; +1 per recorder that must not miss the start)", non_negative),
    REAL_TIME_PRIORITY,
    CPU_AFFINITY,
    FAULTS_FILE,
    DIAGNOSTICS_MIN_SUBSCRIBERS,
    START_REQUIRED_SUBSCRIBERS,
]

CONTROLLER_PARAMS = [
    ParamSpec("model_file", "", "plant model file (controller schedule); required"),
    ParamSpec("enabled", True, "closed loop when true; false commands 0 V (observer keeps running)",
              runtime=True),
    ParamSpec("voltage_limit_v", 1000.0, "actuator saturation +/-, V", positive, runtime=True),
    ParamSpec("watchdog_timeout_s", 0.1, "wall time without sensor data after which 0 V is commanded",
              positive, runtime=True),
    ParamSpec("airspeed_quantum_m_s", 0.01, "airspeed resolution of the cached observer "
              "discretisations (0 = exact)", non_negative),
    ParamSpec("lockstep", False, "process sample t only once the airspeed at t is known"),
    ParamSpec("start_min_subscribers", 1, "answer the first sample only once /controller/actuator_voltage has "
              "this many subscribers (the plant; +1 per recorder that must not miss the start)", non_negative),
    ParamSpec("sample_rate_hz", 1000.0, "the sensor's sample rate, Hz: each command is predicted one "
              "sample interval ahead (`vscl-rig up` sets it from the plant and sensor rates)", positive),
    ParamSpec("diagnostics_period_s", 0.2, "wall time between /diagnostics messages", positive),
    ParamSpec("bumpless_start", False, "this start joins a running rig (a restart): engage bumplessly from the "
              "first sample (`vscl-rig up` sets it when it restarts the controller)"),
    ParamSpec("restart_fault_id", "", "set by `vscl-rig up` on a restart: the id of the controller_restart "
              "fault, whose end (fault_end on /rig/events) the controller reports when it engages"),
    ParamSpec("engage_warmup_s", 0.05, "after a bumpless start or an observer reset: 0 V for "
              "this long (simulation time) while the observer converges on live data", non_negative),
    ParamSpec("engage_ramp_s", 0.1, "then the command is ramped in over this long (bumpless)", non_negative),
    ParamSpec("excitation_rms_v", 0.0, "open loop only: white random actuator voltage, rms V, for "
              "identification (0 = none; ignored while enabled)", non_negative, runtime=True),
    ParamSpec("excitation_pulse_v", 0.0, "open loop only: rectangular actuator voltage pulses of this "
              "amplitude, random sign, for identification (0 = none; adds to the white voltage; ignored while "
              "enabled)", non_negative, runtime=True),
    ParamSpec("excitation_pulse_width_s", 0.005, "width of the excitation pulses, s (amplitude spectrum sinc(f w): "
              "first zero at 1/w)", positive),
    ParamSpec("excitation_pulse_period_s", 0.5, "mean interval of the excitation pulses, s (each drawn from "
              "0.75-1.25 x; at least 4 widths)", positive),
    ParamSpec("excitation_seed", 3, "seed of the excitation (numpy default_rng; white: one draw per sample)"),
    REAL_TIME_PRIORITY,
    CPU_AFFINITY,
    DIAGNOSTICS_MIN_SUBSCRIBERS,
    START_REQUIRED_SUBSCRIBERS,
]

TUNNEL_PARAMS = [
    ParamSpec("profile_file", "", "ramp profile YAML (config/profiles/); empty = set-point mode"),
    ParamSpec("initial_airspeed_m_s", 0.0, "airspeed before a set-point arrives (set-point mode)",
              non_negative),
    ParamSpec("setpoint_rate_m_s2", 2.0, "rate limit towards a commanded set-point, m/s^2",
              positive, runtime=True),
    ParamSpec("max_airspeed_m_s", 400.0, "set-points above this are refused (and reported)",
              positive, runtime=True),
    ParamSpec("model_file", "", "model file: its verified closed-loop range and open-loop flutter speed "
              "bound the set-points (empty: only max_airspeed_m_s)"),
    ParamSpec("allow_beyond_verified", False, "accept set-points above the verified closed-loop range "
              "(only with the controller enabled)"),
    ParamSpec("allow_open_loop_above_flutter", False, "accept set-points above the open-loop flutter speed "
              "with the controller off"),
    ParamSpec("controller_enabled", True, "whether the controller is enabled until its /diagnostics says "
              "(the envelope depends on it)"),
    ParamSpec("trip_amplitude_m", 0.01, "safety trip when |tip displacement| exceeds this, m",
              positive, runtime=True),
    ParamSpec("trip_ramp_rate_m_s2", 100.0, "ramp-down rate after a trip, m/s^2 (an emergency stop: "
              "above the flutter speed the amplitude grows until V is below it)", positive, runtime=True),
    ParamSpec("safe_airspeed_m_s", 100.0, "airspeed the tunnel ramps down to after a trip",
              non_negative, runtime=True),
    ParamSpec("rate_hz", 100.0, "airspeed publication rate in simulation time (real-time mode; "
              "lockstep publishes every step)", positive),
    ParamSpec("amplitude_window_s", 0.1, "window of the reported tip amplitude (max |w|), s", positive),
    ParamSpec("lockstep", False, "publish the airspeed for every plant step"),
    ParamSpec("start_min_subscribers", 2, "publish the airspeed only once /tunnel/airspeed has this many "
              "subscribers (plant, controller; +1 per recorder that must not miss the start)", non_negative),
    ParamSpec("diagnostics_period_s", 0.2, "wall time between /diagnostics messages", positive),
    ParamSpec("envelope_protection", False, "hold the airspeed when /monitor/predictions or "
              "/monitor/estimates say the flutter (or divergence) speed is near", runtime=True),
    ParamSpec("protection_margin", 0.05, "hold when a predicted critical speed's lower bound is below "
              "(1 + margin) x the airspeed", positive, runtime=True),
    ParamSpec("protection_damping_threshold", -0.01, "hold when a tracked mode's identified damping g "
              "exceeds this in two successive estimates", runtime=True),
    ParamSpec("protection_max_interval_fraction", 0.25, "a prediction whose interval is wider than this "
              "fraction of the airspeed is too uncertain: hold when its lower bound is within 3 margins",
              positive, runtime=True),
    ParamSpec("prediction_timeout_s", 5.0, "hold when no prediction arrived for this long (simulation "
              "time) once the monitor had started", positive, runtime=True),
    ParamSpec("hold_timeout_s", 10.0, "a profile run held this long (simulation time) with no operator "
              "action ends (held: true)", positive, runtime=True),
    ParamSpec("protection_rearm_m_s", 2.0, "after the operator resumes, protection acts again once the "
              "airspeed exceeds the hold airspeed by this much", non_negative, runtime=True),
    ParamSpec("monitor_sync_step_s", 0.0, "lockstep with the monitor: its update period (window grid), s; "
              "each tip sample waits for the update of the window that ended monitor_sync_lag_s before it "
              "(0 = no wait; the launcher sets it for --lockstep --monitor)", non_negative),
    ParamSpec("monitor_sync_rate_hz", 1000.0, "lockstep with the monitor: its sample rate (the plant's step rate)",
              positive),
    ParamSpec("monitor_sync_lag_s", 0.1, "lockstep with the monitor: simulation time after a window's last "
              "sample from which its update acts (the plant runs on meanwhile)", non_negative),
    ParamSpec("monitor_sync_timeout_s", 30.0, "lockstep with the monitor: wall time after which a silent "
              "monitor is declared absent (no more waiting until it reports again)", positive),
    REAL_TIME_PRIORITY,
    CPU_AFFINITY,
    FAULTS_FILE,
    DIAGNOSTICS_MIN_SUBSCRIBERS,
    START_REQUIRED_SUBSCRIBERS,
    ParamSpec("fault_settle_s", 2.0, "simulation time after a fault's end within which the tip amplitude must "
              "be back for the outcome 'recovered'", positive),
]

def tcp_port(value) -> str | None:
    return None if 0 <= value <= 65535 else "must be a TCP port 1-65535 (0: any free port)"


def bind_address(value: str) -> str | None:
    import ipaddress

    if value == "localhost":
        return None
    try:
        ipaddress.ip_address(value)
    except ValueError:
        return "must be an IP address (127.0.0.1, ::1, 0.0.0.0, ...) or 'localhost'"
    return None


FOXGLOVE_PARAMS = [
    ParamSpec("port", 8765, "TCP port of the Foxglove WebSocket server (0: any free port)", tcp_port),
    ParamSpec("bind", "127.0.0.1", "address the server listens on; another than loopback needs the "
              "control token for commands", bind_address),
    ParamSpec("allow_control", False, "advertise client publish: operator commands (set-point, hold, "
              "controller enable, trip reset) from Foxglove clients"),
    ParamSpec("decimation", "", "per-topic decimation, e.g. '/plant/state=10,/sensor/voltage=2' (forward "
              "every N-th message; others: default_decimation)"),
    ParamSpec("default_decimation", 1, "forward every N-th message of the topics not in decimation",
              positive),
    ParamSpec("message_backlog", 1024, "outgoing messages buffered per client; the oldest is dropped when "
              "a slow client's buffer is full", positive),
    ParamSpec("diagnostics_period_s", 1.0, "wall time between /diagnostics messages", positive),
    REAL_TIME_PRIORITY,
    CPU_AFFINITY,
]

CONSOLE_PARAMS = [
    ParamSpec("port", 8080, "TCP port of the console's web server (0: any free port)", tcp_port),
    ParamSpec("bind", "127.0.0.1", "address the server listens on; another than loopback needs the "
              "control token for commands", bind_address),
    ParamSpec("allow_control", True, "operator controls on the page (false: read-only)"),
    ParamSpec("model_file", "", "plant model file for the p-k curves and the verified closed-loop range "
              "(empty: the one named on /rig/config)"),
    ParamSpec("chart_rate_hz", 500.0, "strip-chart samples per second of simulation time sent to the page",
              at_most(5000.0)),
    ParamSpec("frame_rate_hz", 20.0, "updates per second sent to each page", at_most(100.0)),
    ParamSpec("client_queue", 50, "updates queued per page; the oldest is dropped for a slow page", positive),
    ParamSpec("diagnostics_period_s", 1.0, "wall time between /diagnostics messages", positive),
    REAL_TIME_PRIORITY,
    CPU_AFFINITY,
]


RECORDER_PARAMS = [
    ParamSpec("output", "", "bag directory to create (must not exist); empty: bag_<YYYYmmdd_HHMMSS>"),
    ParamSpec("storage", "mcap", "bag storage: 'mcap' or 'sqlite3'", one_of("mcap", "sqlite3")),
    ParamSpec("topics", (), "topics to record; empty: every topic in the graph except /rosout and "
              "/parameter_events"),
    ParamSpec("discovery_period_s", 0.5, "topic discovery period, s", positive),
    ParamSpec("flush_period_s", 0.5, "the open MCAP chunk is closed and the file flushed (sqlite3: "
              "committed) this often, s: a SIGKILL loses at most this much", positive),
    ParamSpec("drain_quiet_s", 0.3, "on SIGINT/SIGTERM keep taking messages until none came for this long, s",
              positive),
    ParamSpec("drain_max_s", 3.0, "... but at most this long, s (a second signal closes at once)", positive),
    ParamSpec("real_time_priority", 0, "SCHED_RR priority of the take thread, the middleware's threads one below "
              "(0 = normal; `vscl-rig up` gives it one below the nodes'); the writer thread runs at SCHED_RR 1 then",
              at_most_int(99)),
    ParamSpec("queue_capacity", 300_000, "messages queued for the writer thread at most (five minutes of the "
              "rig's streams); beyond it a message is dropped and counted (queue_overflow)", positive),
]

MONITOR_PARAMS = [
    ParamSpec("sample_rate_hz", 1000.0, "rate of the measured signals (the plant's step rate)", positive),
    ParamSpec("window_s", 2.0, "identification window, s of simulation time", positive),
    ParamSpec("step_s", 0.5, "update period (windows end on multiples of it), s of simulation time",
              positive),
    ParamSpec("max_lag_s", 0.08, "NExT correlation length, s (0.08: at 0.15 the bkwd1 flutter mode's identified "
              "g was 0.026 less damped than the model's, at 0.08 0.014)", positive),
    ParamSpec("frequency_max_hz", 200.0, "highest mode frequency reported, Hz", positive),
    ParamSpec("min_energy", 0.01, "modes with less of a window's correlation energy are not reported",
              non_negative),
    ParamSpec("fit_span_m_s", 40.0, "the predictions fit the estimates of this airspeed span", positive),
    ParamSpec("min_points", 6, "fewest estimates a prediction fits", positive),
    ParamSpec("min_q_span_fraction", 0.25, "a prediction's estimates span at least this fraction of the newest "
              "dynamic pressure (0.25: from 0.77 x on bkwd2, over less, the flutter margin was 8-18 % low)",
              non_negative),
    ParamSpec("use_sensor", True, "identify from the AFC sensor voltages too (else the tip displacement only)"),
    ParamSpec("diagnostics_period_s", 0.5, "wall time between /diagnostics messages", positive),
    ParamSpec("niceness", 5, "nice increment of the monitor process (it must never slow the plant)",
              non_negative),
    CPU_AFFINITY,
]

NODE_PARAMS = {"plant": PLANT_PARAMS, "sensor": SENSOR_PARAMS, "controller": CONTROLLER_PARAMS,
               "tunnel": TUNNEL_PARAMS, "recorder": RECORDER_PARAMS, "monitor": MONITOR_PARAMS,
               "foxglove": FOXGLOVE_PARAMS, "console": CONSOLE_PARAMS}


def param_table_markdown(node: str) -> str:
    """Markdown table of one node's parameters (for docs/rig.md)."""
    lines = ["| parameter | type | default | run time | meaning |", "|---|---|---|---|---|"]
    for s in NODE_PARAMS[node]:
        lines.append(f"| `{s.name}` | {s.type_name} | `{s.default!r}` | {'yes' if s.runtime else 'no'} "
                     f"| {s.description} |")
    return "\n".join(lines)
