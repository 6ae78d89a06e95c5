"""The graph launcher behind ``vscl-rig up``: one process per node, live progress, clean stop.

Each node runs as its own process (``vscl-rig-<node>`` or ``python -m vscl_rig.rig.<node>_node``)
with its parameter file ``config/nodes/<node>.yaml`` and ``-p <node>:name:=value`` overrides. The
launcher watches ``/diagnostics`` with a small rclpy node of its own (it does not subscribe to the
1 kHz streams), prints progress on stderr and ends the run when

- the tunnel reports ``profile_complete`` (the profile ended, or it tripped and reached the safe
  airspeed) -> exit code 0;
- a node process dies -> the others are stopped, exit code 3;
- Ctrl-C / SIGTERM -> exit code 130; the wall-clock ``timeout_s`` -> exit code 4;
- the start does not complete (no plant step) within ``startup_timeout_s`` -> exit code 5, with what
  the nodes were waiting for.

Children are first taken off real-time scheduling (:func:`~vscl_rig.rig.core.scheduling.demote_process`),
then stopped with SIGINT, then SIGTERM, then SIGKILL of their process group (measured here: SIGTERM alone
can leave a node stuck), and get SIGTERM if the launcher itself dies (Linux PR_SET_PDEATHSIG); a node
that has to stop ends within its own bound (:data:`vscl_rig.rig.node_common.EXIT_BOUND_S`).
"""

from __future__ import annotations

import ctypes
import importlib.util
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, cast

import rclpy
import yaml
from rclpy.executors import SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions

from vscl_rig.errors import ConfigError, InputError
from vscl_rig.model.modelfile import load_plant_model
from vscl_rig.rig import limit_blas_threads, topics
from vscl_rig.rig.core import scheduling
from vscl_rig.rig.core.diagnostics import decode_values, finite_or_none, node_of
from vscl_rig.rig.core.excitation import Excitation
from vscl_rig.rig.core.faults import (
    Fault,
    RestartSupervisor,
    event,
    fault_outcomes,
    load_scenario,
    parse_fault_message,
)
from vscl_rig.rig.core.launch_checks import check_overrides, check_record_path
from vscl_rig.rig.core.middleware import check_user_profiles, use_rig_profiles
from vscl_rig.rig.core.params import NODE_PARAMS, validate_params
from vscl_rig.rig.core.profile_schema import read_profile_file
from vscl_rig.rig.core.recording import decode_published, merge_published, message_accounting
from vscl_rig.rig.core.safety import DISCOVERY_ENV, AirspeedEnvelope, discovery_name
from vscl_rig.rig.core.startup import StartupWatch
from vscl_rig.rig.core.tunnel_logic import load_profile

NODES = ("plant", "sensor", "controller", "tunnel")
LIVE_NODES = ("foxglove", "console")  # the live view: off the control loop, niced
LIVE_NICE = 5
EXIT_OK, EXIT_NODE_DIED, EXIT_TIMEOUT, EXIT_START_FAILED, EXIT_INTERRUPTED = 0, 3, 4, 5, 130


def config_dir() -> Path:
    """The shipped ``config/`` directory (:func:`vscl_rig.model.config.shipped_config_dir`)."""
    from vscl_rig.model.config import shipped_config_dir

    return shipped_config_dir()


AUTO_REAL_TIME_PRIORITY = 20


def real_time_permitted() -> bool:
    """Whether this process may use real-time scheduling (root, CAP_SYS_NICE or an RLIMIT_RTPRIO):
    tried on a short-lived thread, which then ends (nothing of this process changes)."""
    result = []

    def probe():
        try:
            os.sched_setscheduler(0, scheduling.REAL_TIME_POLICY, os.sched_param(1))
            result.append(True)
        except (OSError, AttributeError):
            result.append(False)

    thread = threading.Thread(target=probe, name="real-time-probe")
    thread.start()
    thread.join()
    return bool(result and result[0])


def auto_cpu_layout(cpus: list[int]) -> dict[str, int]:
    """Where ``cpu_affinity: auto`` puts the nodes: {node: cpu}, empty when it does not pin.

    On two (or three) CPUs the kernel's placement of the four busy processes costs a quarter of the
    lockstep speed (measured with scripts/bench_rig.py: 2.0 x real time unpinned, 2.5-2.7 x with the
    plant and the tunnel on one CPU and the sensor and the controller on the other; 1.9 x and 2.2 x
    for the two other pairings). With four or more CPUs nothing is pinned (not measured).
    """
    if not 2 <= len(cpus) <= 3:
        return {}
    return {"plant": cpus[0], "tunnel": cpus[0], "sensor": cpus[1], "controller": cpus[1]}


def node_command(name: str) -> list[str]:
    """How to start a node: its console script next to this Python, on PATH, or ``python -m``."""
    exe = f"vscl-rig-{name}"
    local = Path(sys.executable).parent / exe
    if local.is_file() and os.access(local, os.X_OK):
        return [str(local)]
    found = shutil.which(exe)
    if found:
        return [found]
    return [sys.executable, "-m", f"vscl_rig.rig.{name}_node"]


def recorder_command() -> list[str] | None:
    """The recorder executable if it is installed, else None."""
    if importlib.util.find_spec("vscl_rig.rig.recorder_node") is None:
        return None
    return node_command("recorder")


def format_param(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, str) and value != yaml.safe_load(value if value else "''"):
        return repr(value)  # a string ROS would read as a number or a bool: quote it ('0', 'true')
    return str(value)


def child_environment(network: bool = False) -> dict[str, str]:
    """The nodes' environment: ours, with one BLAS thread (see :mod:`vscl_rig.rig`) and discovery on
    the local host only unless ``network`` (then the local network: SUBNET)."""
    env = dict(os.environ)
    limit_blas_threads(env)
    env[DISCOVERY_ENV] = "SUBNET" if network else "LOCALHOST"
    use_rig_profiles(env)  # the rig's Fast DDS defaults (heartbeat period), unless the user has a file
    env.setdefault("PYTHONUNBUFFERED", "1")
    return env


#: Fast DDS transports of a node restarted into a running rig (``FASTDDS_BUILTIN_TRANSPORTS``, unless
#: the user set it): UDP only. Over shared memory, a process started in place of one killed with SIGKILL
#: sometimes matched every writer but never received some topics (a restarted controller got its sensor
#: samples but not one /tunnel/airspeed message in 400 s, so it never engaged: once in a fresh-clone
#: CI run, once with deeper histories); Fast DDS 2.14's issue tracker has the same report for SHM after
#: a restart (eProsima/Fast-DDS #5053, "does not exist when using UDP").
RESTART_TRANSPORTS = "UDPv4"


def _set_pdeathsig() -> None:  # runs in the child between fork and exec
    try:
        ctypes.CDLL(None).prctl(1, signal.SIGTERM, 0, 0, 0)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


def _set_pdeathsig_rr1() -> None:  # a node restarted into a running real-time rig
    """SCHED_RR 1 from the exec on: below every thread of the running rig (the recorder's writer
    shares it), above the host's ordinary processes. Left at normal scheduling, a restarted controller
    got what the real-time threads leave of two shared cores and took 45 s of wall time to import
    and start (measured; 2 s when the rig is not running); the node raises itself to its own
    ``real_time_priority`` once it exists."""
    _set_pdeathsig()
    try:
        os.sched_setscheduler(0, scheduling.REAL_TIME_POLICY, os.sched_param(1))
    except (OSError, AttributeError):
        pass


def _supervise_at_rr1() -> None:
    """The launcher of a real-time run (its monitor and the faults it injects) at SCHED_RR 1, like a
    restarted node: on a loaded host at normal priority it saw the plant's statuses seconds late
    (measured: its view of simulation time 4-6 s behind), so a fault it injects at ``at_s`` and the
    ``down_s`` of a restart were off by as much. Reset on fork: the nodes start at normal priority and
    set their own."""
    try:
        os.sched_setscheduler(0, scheduling.REAL_TIME_POLICY | os.SCHED_RESET_ON_FORK, os.sched_param(1))
    except (OSError, AttributeError):
        pass


def _set_pdeathsig_niced() -> None:  # a live-view server: yields the CPUs to the rig's nodes
    _set_pdeathsig()
    try:
        os.nice(LIVE_NICE)
    except OSError:
        pass


@dataclass
class LaunchOptions:
    """What ``vscl-rig up`` runs.

    Attributes
    ----------
    model_file : str
        Plant model file.
    profile_file : str or None
        Tunnel ramp profile (None: set-point mode, airspeed from /tunnel/airspeed_setpoint).
    open_loop, lockstep : bool
    record_bag : str or None
        Bag directory to record into (needs the recorder node).
    overrides : dict
        ``{node: {param: value}}`` given to the nodes as ``-p node:param:=value``.
    timeout_s : float or None
        Wall-clock limit of the run.
    startup_timeout_s : float
        Wall time the start may take (the first process to the plant's first step), s: beyond it the
        run ends with exit code 5 and what the nodes were waiting for.
    real_time_priority : int or None
        Real-time priority (SCHED_RR) of every node's loop thread (0: normal scheduling). None ("auto"): 20
        for a real-time run where this host permits it (:func:`real_time_permitted`), 0 in lockstep (its result
        does not depend on timing, and at full speed it would take the CPUs from everything else).
    monitor : bool
        Start the flutter-test monitor node (``vscl-rig-monitor``).
    envelope_protection : bool
        The tunnel holds on the monitor's predictions (implies ``monitor``).
    protection_margin, hold_timeout_s : float or None
        Tunnel parameters ``protection_margin`` and ``hold_timeout_s`` (None: the parameter file's).
    excitation_rms_v : float
        Open loop: white random actuator voltage (controller ``excitation_rms_v``), rms V.
    excitation_pulse_v : float
        Open loop: rectangular actuator voltage pulses of random sign (controller ``excitation_pulse_v``,
        width ``excitation_pulse_width_s``, every ``excitation_pulse_period_s`` on average), V.
    tip_excitation_pulse_n : float
        The rig's tip exciter, open or closed loop, any plate: rectangular tip-force pulses of random sign
        (plant ``tip_excitation_pulse_n``, width ``tip_excitation_pulse_width_s``, every
        ``tip_excitation_pulse_period_s`` on average), N.
    cpu_affinity : str
        "auto": on a host with 2 or 3 usable CPUs pin the plant and the tunnel to one and the sensor
        and the controller to another (:func:`auto_cpu_layout`); "off": let the kernel place them.
    log_dir : str or None
        Where the nodes' stdout/stderr go (a temporary directory if None).
    faults_file : str or None
        Fault scenario (validated before the start; see :mod:`vscl_rig.rig.core.faults`).
    restart_engage_timeout_s, restart_max_attempts : float, int
        A controller restarted for a ``controller_restart`` fault that has not engaged after this
        many wall seconds is started again, up to this many starts
        (:class:`vscl_rig.rig.core.faults.RestartSupervisor`).
    time_policy : str
        Real time after a host pause: "slip" (default) or "catch_up" (:mod:`vscl_rig.rig.core.time_policy`).
    network : bool
        Discovery on the local network (SUBNET) instead of the local host only.
    allow_beyond_verified, allow_open_loop_above_flutter : bool
        The tunnel's envelope overrides (:class:`vscl_rig.rig.core.safety.AirspeedEnvelope`).
    foxglove_port, console_port : int or None
        Run the Foxglove bridge / the flutter-test console on this port (None: not started).
    bind : str
        Address the live-view servers listen on (127.0.0.1 by default; another address makes
        commands need the control token printed at start-up).
    allow_control : bool
        Client publish (operator commands) through the Foxglove bridge.
    console_read_only : bool
        The console without its controls.
    """

    model_file: str
    profile_file: str | None = None
    open_loop: bool = False
    lockstep: bool = False
    record_bag: str | None = None
    overrides: dict[str, dict[str, Any]] = field(default_factory=dict)
    timeout_s: float | None = None
    startup_timeout_s: float = 120.0
    log_dir: str | None = None
    quiet: bool = False
    real_time_priority: int | None = None
    cpu_affinity: str = "auto"
    faults_file: str | None = None
    time_policy: str = "slip"
    network: bool = False
    allow_beyond_verified: bool = False
    allow_open_loop_above_flutter: bool = False
    foxglove_port: int | None = None
    console_port: int | None = None
    bind: str = "127.0.0.1"
    allow_control: bool = False
    console_read_only: bool = False
    monitor: bool = False
    envelope_protection: bool = False
    protection_margin: float | None = None
    excitation_rms_v: float = 0.0
    excitation_pulse_v: float = 0.0
    tip_excitation_pulse_n: float = 0.0
    restart_engage_timeout_s: float = 20.0
    restart_max_attempts: int = 3
    hold_timeout_s: float | None = None


class _Monitor:
    """rclpy node of the launcher: the last /diagnostics status of every node, decoded."""

    def __init__(self):
        self.context = rclpy.Context()
        rclpy.init(context=self.context, signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node("vscl_rig_launcher", context=self.context)
        self.status: dict[str, dict[str, Any]] = {}
        self.messages: dict[str, str] = {}
        self.received: dict[str, float] = {}
        self.events: list[dict] = []
        self.fault_requests: list[str] = []
        topics.create_subscription(self.node, topics.DIAGNOSTICS, self._on_diagnostics)
        topics.create_subscription(self.node, topics.RIG_EVENTS, self._on_event)
        topics.create_subscription(self.node, topics.RIG_FAULT, lambda msg: self.fault_requests.append(msg.data))
        self.events_pub = topics.create_publisher(self.node, topics.RIG_EVENTS)
        self.published_events = 0
        self.predictions: list[dict] = []
        self.estimates_count = 0
        self.estimate_messages = 0
        topics.create_subscription(self.node, topics.MONITOR_PREDICTIONS, self._on_predictions)
        topics.create_subscription(self.node, topics.MONITOR_ESTIMATES, self._on_estimates)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def _on_diagnostics(self, msg) -> None:
        for s in msg.status:
            name = node_of(s.name)
            if name is not None:
                self.status[name] = decode_values(name, ((kv.key, kv.value) for kv in s.values))
                self.messages[name] = s.message
                self.received[name] = time.monotonic()

    def _on_event(self, msg) -> None:
        try:
            ev = json.loads(msg.data)
        except ValueError:
            return
        if isinstance(ev, dict):
            self.events.append(ev)

    def publish_event(self, ev: dict) -> None:
        from std_msgs.msg import String

        self.events_pub.publish(String(data=json.dumps(ev, sort_keys=True)))
        self.published_events += 1
    def _on_predictions(self, msg) -> None:
        for s in msg.status:
            if not s.name.startswith("monitor/prediction/"):
                continue
            v = {kv.key: kv.value for kv in s.values}
            self.predictions.append({
                "airspeed_m_s": _finite(v.get("airspeed_m_s")), "method": s.name.rsplit("/", 1)[1],
                "predicted_flutter_m_s": _finite(v.get("predicted_flutter_m_s")),
                "low_m_s": _finite(v.get("low_m_s")), "high_m_s": _finite(v.get("high_m_s")),
                "kind": v.get("kind", "none")})

    def _on_estimates(self, msg) -> None:
        self.estimate_messages += 1
        dims = msg.layout.dim
        self.estimates_count += int(dims[0].size) if dims else len(msg.data) // 8

    def spin(self, duration_s: float) -> None:
        end = time.monotonic() + duration_s
        while True:
            remaining = end - time.monotonic()
            if remaining <= 0:
                return
            self.executor.spin_once(timeout_sec=min(remaining, 0.05))

    def close(self) -> None:
        self.executor.shutdown(timeout_sec=0.5)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def _float(values: dict[str, Any], key: str) -> float | None:
    return finite_or_none(values.get(key))


def _finite(text: str | None) -> float | None:
    """A number of a /monitor/predictions value, None when absent, NaN or infinite (JSON)."""
    if text is None:
        return None
    try:
        v = float(text)
    except ValueError:
        return None
    return v if math.isfinite(v) else None


def _flag_signals(interrupted: list[int]) -> dict:
    """SIGINT and SIGTERM append their number to ``interrupted``; return the handlers they replaced (none
    off the main thread, where the default behaviour stays)."""
    previous = {}
    for sig in (signal.SIGINT, signal.SIGTERM):
        try:
            previous[sig] = signal.signal(sig, lambda signum, _frame: interrupted.append(signum))
        except ValueError:  # not the main thread: keep the default behaviour
            pass
    return previous


def _check_files_and_overrides(options: LaunchOptions) -> None:
    """The profile file exists, the ``--param`` overrides name known nodes and parameters, the bag path is free."""
    if options.profile_file is not None and not Path(options.profile_file).is_file():
        raise InputError(f"--profile {options.profile_file!r}: no such file")
    check_overrides({node: v for node, v in options.overrides.items() if node not in LIVE_NODES})
    check_record_path(options.record_bag)
    check_user_profiles()
    unknown = set(options.overrides) - set(NODES) - set(LIVE_NODES) - {"recorder", "monitor"}
    if unknown:
        raise InputError(f"--param: unknown node(s) {sorted(unknown)} (nodes: {', '.join(NODES)})")


def _recorder_if_requested(options: LaunchOptions) -> list[str] | None:
    """The recorder's command with ``--record`` (InputError when it is not installed), else None."""
    if not options.record_bag:
        return None
    recorder = recorder_command()
    if recorder is None:
        raise InputError(f"--record {options.record_bag!r}: the recorder node "
                         "(vscl_rig.rig.recorder_node) is not installed")
    return recorder


def _load_faults(options: LaunchOptions) -> list[Fault]:
    """The ``--faults`` scenario (empty without one), its errors as InputError."""
    if not options.faults_file:
        return []
    try:
        faults = load_scenario(options.faults_file, options.lockstep)
    except ConfigError as exc:
        raise InputError(str(exc)) from None
    if any(f.kind == "recorder_kill" for f in faults) and not options.record_bag:
        raise InputError(f"--faults {options.faults_file!r}: recorder_kill needs --record")
    return faults


def _real_time_priority(options: LaunchOptions) -> int:
    """The rig nodes' real-time priority: the option, else automatic (0 in lockstep or without permission)."""
    if options.real_time_priority is None:
        return 0 if options.lockstep or not real_time_permitted() else AUTO_REAL_TIME_PRIORITY
    return int(options.real_time_priority)


def _live_control_token(options: LaunchOptions, live: list[str]) -> str:
    """The live view's control token: needed when it accepts commands on a non-loopback address ("" else);
    checks ``--bind``."""
    from vscl_rig.rig.core.live import is_loopback
    from vscl_rig.rig.core.params import bind_address

    problem = bind_address(options.bind)
    if problem:
        raise InputError(f"--bind {options.bind!r}: {problem}")
    controls = options.allow_control or ("console" in live and not options.console_read_only)
    if controls and not is_loopback(options.bind):
        import secrets

        return os.environ.get("VSCL_RIG_LIVE_TOKEN") or secrets.token_urlsafe(18)
    return ""


class RigLauncher:
    """Start, watch and stop the rig graph (see the module docstring)."""

    def __init__(self, options: LaunchOptions):
        self.options = options
        self.model_file = str(Path(options.model_file).resolve())
        self.model = load_plant_model(self.model_file)  # fail early on a bad file
        self.open_loop_only = self.model.open_loop_only
        if self.open_loop_only:  # no controller schedule: the controller node commands 0 V throughout
            for flag, volts in (("--excitation", options.excitation_rms_v),
                                ("--excitation-pulses", options.excitation_pulse_v)):
                if volts and self.model.n_actuators == 0:
                    raise InputError(f"{flag} {volts:g}: {self.open_loop_only} to excite it with")
            self.options = options = replace(options, open_loop=True)
        _check_files_and_overrides(options)
        self.recorder = _recorder_if_requested(options)
        self.config = config_dir()
        self.faults: list[Fault] = _load_faults(options)
        if not options.startup_timeout_s > 0:
            raise InputError(f"--startup-timeout must be > 0 s, got {options.startup_timeout_s}")
        if options.time_policy not in ("slip", "catch_up"):
            raise InputError(f"--time-policy {options.time_policy!r}: must be slip or catch_up")
        self.envelope = AirspeedEnvelope(
            float(options.overrides.get("tunnel", {}).get("max_airspeed_m_s", 400.0)),
            self.model.closed_loop_verified_max_m_s,
            self.model.flutter_speed_m_s or self.model.divergence_speed_m_s,  # open-loop critical speed
            options.allow_beyond_verified, options.allow_open_loop_above_flutter)
        if options.profile_file is not None:
            self._check_profile_in_envelope(options.profile_file)
        self.real_time_priority = _real_time_priority(options)
        self._check_excitation()
        self.processes: dict[str, subprocess.Popen] = {}
        self._logs: dict[str, Any] = {}
        self.killed_by_fault: set[str] = set()
        self._launcher_faults = [f for f in self.faults if f.node == "launcher"]
        self._restarts: list[tuple[float, Fault]] = []
        self.restart_supervisor = RestartSupervisor(options.restart_engage_timeout_s, options.restart_max_attempts)
        self._restart_faults: dict[str, Fault] = {}
        self._events_seen = 0
        self._fault_index = 0
        self.recorder_killed = False
        self.start_failure: str | None = None  # what the start waited for when it did not complete
        self.carried_counts: list[dict[str, int]] = []
        self.counts_exact = True
        self.monitor_on = bool(options.monitor or options.envelope_protection)
        self.live = [n for n, port in (("foxglove", options.foxglove_port), ("console", options.console_port))
                     if port is not None]
        self.urls: dict[str, str] = {}
        self.control_token = _live_control_token(options, self.live) if self.live else ""
        self.check_parameters()  # before the first process starts (and before the log directory)
        self.log_dir = Path(options.log_dir or tempfile.mkdtemp(prefix="vscl_rig_up_"))
        self.log_dir.mkdir(parents=True, exist_ok=True)

    def _check_profile_in_envelope(self, profile_file: str) -> None:
        """A ``--profile`` whose highest airspeed the tunnel envelope refuses is refused before the start."""
        try:
            profile_max = load_profile(profile_file).max_airspeed_m_s
        except ConfigError as exc:
            raise InputError(str(exc)) from None
        problem = self.envelope.check(profile_max, controller_enabled=not self.options.open_loop)
        if problem:
            why = f" ({self.open_loop_only}: open loop only)" if self.open_loop_only else ""
            raise InputError(f"--profile {profile_file!r}: refused by the tunnel envelope{why}: {problem}")

    # ------------------------------------------------------------------ parameters
    def file_parameters(self, node: str) -> dict[str, Any]:
        """The values of ``config/nodes/<node>.yaml`` (empty when the node has none)."""
        params_file = self.config / "nodes" / f"{node}.yaml"
        if not params_file.is_file():
            return {}
        data = yaml.safe_load(params_file.read_text()) or {}
        out: dict[str, Any] = {}
        for entry in data.values():
            if isinstance(entry, dict):
                out.update(entry.get("ros__parameters", {}) or {})
        return out

    def check_parameters(self) -> None:
        """Every node's parameters as it will get them (params file, the launcher's, ``--param``) through
        the node's own validation, and a profile given as a tunnel parameter through the profile schema:
        a bad value is reported before any process starts."""
        for name in list(NODES) + (["recorder"] if self.recorder else []) + (["monitor"] if self.monitor_on else []):
            values = {**self.file_parameters(name), **self.node_parameters(name)}
            validate_params(NODE_PARAMS[name], values, name)
            if name == "tunnel" and values.get("profile_file"):
                read_profile_file(values["profile_file"])

    def plate_trip_amplitude_m(self) -> float | None:
        """The plate config's ``tip_amplitude_trip_m`` (embedded in the model file), if any."""
        if not self.model.config_yaml:
            return None
        value = (yaml.safe_load(self.model.config_yaml) or {}).get("tip_amplitude_trip_m")
        return None if value is None else float(value)

    def setpoint_start(self) -> tuple[float, str]:
        """Set-point mode (no profile): the tunnel's first airspeed and where it comes from. The tunnel's
        ``initial_airspeed_m_s`` when given (``--param`` or its params file), else the model's lowest
        airspeed (below it the plant would clamp the airspeed it simulates)."""
        over = self.options.overrides.get("tunnel", {})
        if "initial_airspeed_m_s" in over:
            return float(over["initial_airspeed_m_s"]), "--param tunnel.initial_airspeed_m_s"
        from_file = float(self.file_parameters("tunnel").get("initial_airspeed_m_s", 0.0) or 0.0)
        if from_file > 0:
            return from_file, f"initial_airspeed_m_s of {self.config / 'nodes' / 'tunnel.yaml'}"
        return float(self.model.airspeed_range_m_s[0]), "the model's lowest airspeed"

    # ------------------------------------------------------------------ commands
    def node_parameters(self, name: str) -> dict[str, Any]:
        """The ``-p`` parameters the launcher gives node ``name``: what the rig nodes share, the node's own,
        then its ``--param`` overrides (all of them on top of its params file)."""
        params = self._shared_parameters(name)
        own = {"plant": self._plant_parameters, "sensor": self._sensor_parameters,
               "controller": self._controller_parameters, "tunnel": self._tunnel_parameters,
               "monitor": self._monitor_parameters, "recorder": self._recorder_parameters,
               "foxglove": self._foxglove_parameters, "console": self._console_parameters}.get(name)
        if own is not None:
            params.update(own())
        params.update(self.options.overrides.get(name, {}))
        return params

    def _shared_parameters(self, name: str) -> dict[str, Any]:
        """The model file, lockstep, real-time priority, CPU, start-up subscriber counts and faults file."""
        o = self.options
        params: dict[str, Any] = {}
        if name in ("plant", "sensor", "controller"):
            params["model_file"] = self.model_file
        if name in NODES and o.lockstep:
            params["lockstep"] = True
        if name in NODES and self.real_time_priority:
            params["real_time_priority"] = self.real_time_priority
        if name in NODES and o.cpu_affinity == "auto":
            cpus = auto_cpu_layout(sorted(os.sched_getaffinity(0))).get(name)
            if cpus is not None:
                params["cpu_affinity"] = str(cpus)
        if self.recorder and name in NODES:  # the rig's own subscribers + the recorder
            params["start_min_subscribers"] = {"plant": 2, "sensor": 2, "controller": 2, "tunnel": 3}[name]
            params["diagnostics_min_subscribers"] = 3  # the launcher, the tunnel, the recorder
            if name == "plant":
                params["clock_min_subscribers"] = 1  # the recorder (no rig node subscribes to /clock)
        required = self._required_subscribers(name)
        if required:
            params["start_required_subscribers"] = ",".join(required)
        if name in ("plant", "sensor", "tunnel") and o.faults_file:
            params["faults_file"] = str(Path(o.faults_file).resolve())
        return params

    def _required_subscribers(self, name: str) -> list[str]:
        """Who must have subscribed to the node's start-gated publishers before its first message: the
        recorder (it records from the first step) and, in lockstep, the monitor where it listens (the
        tunnel waits for the monitor's first window: a monitor that saw no sample would stall the run
        until its timeout; a slow-starting monitor process had, in 1 of 1 runs, on a quick host)."""
        if name not in NODES:
            return []
        out = ["recorder"] if self.recorder else []
        if self.options.lockstep and self.monitor_on:
            if name == "plant":
                out.append(f"monitor@{topics.TIP_DISPLACEMENT}")
            elif name == "tunnel" or (name == "sensor" and self._monitor_uses_sensor()):
                out.append("monitor")
        return out

    def _monitor_uses_sensor(self) -> bool:
        params = {**self.file_parameters("monitor"), **self.node_parameters("monitor")}
        return bool(params.get("use_sensor", True))

    def _plant_parameters(self) -> dict[str, Any]:
        # the launcher bounds the start itself (--startup-timeout, exit 5, with every node's state)
        params: dict[str, Any] = {"time_policy": self.options.time_policy, "prestart_timeout_s": 0.0}
        if self.options.tip_excitation_pulse_n:
            params["tip_excitation_pulse_n"] = float(self.options.tip_excitation_pulse_n)
        if self.options.lockstep and self.monitor_on:  # the tunnel may wait this long for the monitor: so may the plant
            params["lockstep_timeout_s"] = max(self.param_value("plant", "lockstep_timeout_s"),
                                               self.param_value("tunnel", "monitor_sync_timeout_s") + 5.0)
        return params

    def _sensor_parameters(self) -> dict[str, Any]:
        return {"sample_rate_hz": 0.0} if self.options.lockstep else {}

    def _controller_parameters(self) -> dict[str, Any]:
        o = self.options
        params: dict[str, Any] = {"enabled": not o.open_loop, "sample_rate_hz": self.sample_rate_hz()}
        if o.excitation_rms_v:
            params["excitation_rms_v"] = float(o.excitation_rms_v)
        if o.excitation_pulse_v:
            params["excitation_pulse_v"] = float(o.excitation_pulse_v)
        return params

    def _tunnel_parameters(self) -> dict[str, Any]:
        o = self.options
        params: dict[str, Any] = {}
        if o.profile_file:
            params["profile_file"] = str(Path(o.profile_file).resolve())
        lo = self.model.airspeed_range_m_s[0]
        params["safe_airspeed_m_s"] = max(float(lo), 100.0)
        trip = self.plate_trip_amplitude_m()
        if trip is not None:  # the plate's own safety limit (--param tunnel.trip_amplitude_m overrides)
            params["trip_amplitude_m"] = trip
        if not o.profile_file:
            params["initial_airspeed_m_s"] = self.setpoint_start()[0]
        params["model_file"] = self.model_file
        params["controller_enabled"] = not o.open_loop
        params["allow_beyond_verified"] = o.allow_beyond_verified
        params["allow_open_loop_above_flutter"] = o.allow_open_loop_above_flutter
        if o.envelope_protection:
            params["envelope_protection"] = True
        if o.protection_margin is not None:
            params["protection_margin"] = float(o.protection_margin)
        if o.hold_timeout_s is not None:
            params["hold_timeout_s"] = float(o.hold_timeout_s)
        if o.lockstep and self.monitor_on:  # the monitor in the lockstep: results independent of load
            params["monitor_sync_step_s"] = self.param_value("monitor", "step_s")
            params["monitor_sync_rate_hz"] = self.param_value("plant", "rate_hz")
        return params

    def _monitor_parameters(self) -> dict[str, Any]:
        plant_hz = self.param_value("plant", "rate_hz")
        params: dict[str, Any] = {"sample_rate_hz": plant_hz}
        if abs(self.sample_rate_hz() - plant_hz) > 1e-9 * plant_hz:
            params["use_sensor"] = False  # the sensor samples slower than the tip displacement
        return params

    def _recorder_parameters(self) -> dict[str, Any]:
        bag = cast(str, self.options.record_bag)  # the recorder runs only with --record
        params: dict[str, Any] = {"output": str(Path(bag).resolve())}
        if self.real_time_priority:  # its own priority: just below the rig's loop, above everything else
            params["real_time_priority"] = max(1, self.real_time_priority - 1)
        return params

    def _foxglove_parameters(self) -> dict[str, Any]:
        o = self.options
        # the live nodes run only with their port given (self.live)
        return {"port": int(cast(int, o.foxglove_port)), "bind": o.bind, "allow_control": bool(o.allow_control)}

    def _console_parameters(self) -> dict[str, Any]:
        o = self.options
        return {"port": int(cast(int, o.console_port)), "bind": o.bind, "model_file": self.model_file,
                "allow_control": not o.console_read_only}

    def param_value(self, node: str, key: str) -> float:
        """A node parameter as the node will get it: override, else its params file, else the default."""
        over = self.options.overrides.get(node, {})
        if key in over:
            return float(over[key])
        from_file = self.file_parameters(node)
        if key in from_file:
            return float(from_file[key])
        return float(next(s.default for s in NODE_PARAMS[node] if s.name == key))

    def _check_excitation(self) -> None:
        """The controller's and the plant's tip exciter's pulse parameters checked as the nodes will check
        them, so that a bad combination is one line before anything starts, not a node that dies at its
        start."""
        pulse_v = self.options.excitation_pulse_v or self.param_value("controller", "excitation_pulse_v")
        if pulse_v and self.model.n_actuators > 0:
            try:
                Excitation(self.model.n_actuators, int(round(1e9 / self.sample_rate_hz())), 0.0, pulse_v,
                           self.param_value("controller", "excitation_pulse_width_s"),
                           self.param_value("controller", "excitation_pulse_period_s"))
            except ConfigError as exc:
                raise InputError(f"controller parameter {exc}") from None
        tip_n = self.options.tip_excitation_pulse_n or self.param_value("plant", "tip_excitation_pulse_n")
        if tip_n:
            try:
                Excitation(1, int(round(1e9 / self.param_value("plant", "rate_hz"))), 0.0, tip_n,
                           self.param_value("plant", "tip_excitation_pulse_width_s"),
                           self.param_value("plant", "tip_excitation_pulse_period_s"), prefix="tip_excitation_",
                           unit="n")
            except ConfigError as exc:
                raise InputError(f"plant parameter {exc}") from None

    def sample_rate_hz(self) -> float:
        """The sensor's sample rate: its ``sample_rate_hz``, or the plant's step rate when that is 0."""
        sensor = 0.0 if self.options.lockstep else self.param_value("sensor", "sample_rate_hz")
        return sensor if sensor > 0 else self.param_value("plant", "rate_hz")

    def command(self, name: str, extra: dict[str, Any] | None = None) -> list[str]:
        exe = cast(list[str], self.recorder) if name == "recorder" else node_command(name)  # with --record
        cmd = list(exe) + ["--ros-args"]
        params_file = self.config / "nodes" / f"{name}.yaml"
        if params_file.is_file():
            cmd += ["--params-file", str(params_file)]
        for key, value in {**self.node_parameters(name), **(extra or {})}.items():
            cmd += ["-p", f"{name}:{key}:={format_param(value)}"]
        return cmd

    # ------------------------------------------------------------------ processes
    def start(self) -> None:
        plant_hz, sample_hz = self.param_value("plant", "rate_hz"), self.sample_rate_hz()
        if not self.options.quiet and abs(sample_hz - plant_hz) > 1e-9 * plant_hz:
            print(f"[vscl-rig up] note: the sensor samples at {sample_hz:g} Hz, the plant steps at "
                  f"{plant_hz:g} Hz: a command applies one plant step after its sample, while the controller's "
                  "observer assumes one sample interval (a small model mismatch)", file=sys.stderr, flush=True)
        # the recorder and the monitor first: they must not miss the start
        names = (["recorder"] if self.recorder else []) + (["monitor"] if self.monitor_on else []) + list(NODES)
        names = self.live + names  # the live view first: a page or a client can connect before the run
        for name in names:
            self._spawn(name)

    def _spawn(self, name: str, extra: dict[str, Any] | None = None, restart: bool = False) -> None:
        """Start node ``name`` (``restart``: into the running rig, see :func:`_set_pdeathsig_rr1` and
        :data:`RESTART_TRANSPORTS`)."""
        env = child_environment(self.options.network)
        if restart:
            env.setdefault("FASTDDS_BUILTIN_TRANSPORTS", RESTART_TRANSPORTS)
        if self.control_token:
            env["VSCL_RIG_LIVE_TOKEN"] = self.control_token
        log = self._logs.get(name) or open(self.log_dir / f"{name}.log", "ab")  # noqa: SIM115 - closed in stop()
        self._logs[name] = log
        if name in LIVE_NODES:
            preexec = _set_pdeathsig_niced
        elif restart and self.real_time_priority:
            preexec = _set_pdeathsig_rr1
        else:
            preexec = _set_pdeathsig
        self.processes[name] = subprocess.Popen(
            self.command(name, extra), stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
            start_new_session=True, preexec_fn=preexec, env=env)

    def live_urls(self, timeout_s: float = 0.0) -> dict[str, str]:
        """The live-view servers' addresses, read from their start-up lines ("<node>: serving URL")."""
        end = time.monotonic() + timeout_s
        while True:
            for name in self.live:
                if name in self.urls:
                    continue
                path = self.log_dir / f"{name}.log"
                text = path.read_text(errors="replace") if path.is_file() else ""
                for line in text.splitlines():
                    if line.startswith(f"{name}: serving "):
                        self.urls[name] = next(w for w in line.split() if "://" in w)
            if len(self.urls) == len(self.live) or time.monotonic() >= end:
                return dict(self.urls)
            if any(self.processes[n].poll() is not None for n in self.live if n in self.processes):
                return dict(self.urls)
            time.sleep(0.05)

    def dead_nodes(self) -> dict[str, int]:
        """Processes that exited on their own (a process killed by an injected fault is not one)."""
        return {n: p.returncode for n, p in self.processes.items()
                if p.poll() is not None and n not in self.killed_by_fault}

    # ------------------------------------------------------------------ process faults
    def _process_faults(self, monitor: _Monitor, now: float) -> None:
        """controller_restart and recorder_kill: from the scenario (at simulation time ``at_s``, read
        from the plant's status) and from /rig/fault (at once)."""
        while monitor.fault_requests:
            text = monitor.fault_requests.pop(0)
            self._fault_index += 1
            try:
                fault = parse_fault_message(text, self._fault_index)
            except ConfigError:
                continue  # the plant reports it
            if fault.node == "launcher":
                self._launcher_faults.append(fault)
        sim_t = _float(monitor.status.get("plant", {}), "sim_time_s") or 0.0
        for fault in list(self._launcher_faults):
            if fault.at_s is not None and sim_t < fault.at_s:
                continue
            self._launcher_faults.remove(fault)
            monitor.publish_event(event(sim_t, "launcher", "fault_start", fault, fields=fault.fields))
            target = "controller" if fault.kind == "controller_restart" else "recorder"
            proc = self.processes.get(target)
            if proc is None or proc.poll() is not None:
                monitor.publish_event(event(sim_t, "launcher", "refused", fault, reason=f"no {target} running"))
                continue
            self._kill_for_fault(target, monitor)
            if fault.kind == "controller_restart":
                for fid in self.restart_supervisor.waiting:  # killed before it engaged: this fault takes over
                    self.restart_supervisor.abandon(fid)
                self._restarts.append((now + float(fault.fields["down_s"]), fault))
            else:
                monitor.publish_event(event(sim_t, "launcher", "fault_end", fault))
                self.recorder_killed = True
        for due, fault in list(self._restarts):
            if now >= due:
                self._restarts.remove((due, fault))
                self._start_restarted_controller(fault, now, 1)
        self._supervise_restarts(monitor, now, sim_t)

    def _kill_for_fault(self, name: str, monitor: _Monitor) -> None:
        """SIGKILL node ``name`` for an injected fault (a killed node is not a died one). Its counts die
        with it: the last ones it reported (at most one status period old) are carried into the totals."""
        proc = self.processes.get(name)
        if proc is not None and proc.poll() is None:
            self.killed_by_fault.add(name)
            proc.kill()
            proc.wait()
        self.carried_counts.append(decode_published(monitor.status.pop(name, {}).get("published")))
        self.counts_exact = False

    def _start_restarted_controller(self, fault: Fault, now: float, attempt: int) -> None:
        recorder_up = self.recorder is not None and not self.recorder_killed
        # mid-run: wait only for the subscribers still there (the plant, the recorder if alive)
        # the restarted controller reports the fault's end itself, at the first sample it runs
        # its law on (simulation time; a status the launcher receives late cannot end it early)
        self._spawn("controller", {"start_min_subscribers": 2 if recorder_up else 1,
                                   "start_required_subscribers": "recorder" if recorder_up else "",
                                   "diagnostics_min_subscribers": 3 if recorder_up else 0,
                                   "bumpless_start": True, "restart_fault_id": fault.id}, restart=True)
        self.killed_by_fault.discard("controller")
        self._restart_faults[fault.id] = fault
        self.restart_supervisor.started(fault.id, now, attempt)

    def _supervise_restarts(self, monitor: _Monitor, now: float, sim_t: float) -> None:
        """A restarted controller that has not engaged in time is started once more (an event says
        why: what its status reported), up to the supervisor's limit."""
        if not self.restart_supervisor.waiting:
            return
        for ev in monitor.events[self._events_seen:]:
            if ev.get("event") == "fault_end" and ev.get("kind") == "controller_restart":
                self.restart_supervisor.engaged(str(ev.get("id")))
        self._events_seen = len(monitor.events)
        status = monitor.status.get("controller", {})
        for fid in self.restart_supervisor.waiting:
            if status.get("restart_fault_id") == fid and (_float(status, "engagements") or 0) > 0:
                self.restart_supervisor.engaged(fid)
        for fid, attempt, again in self.restart_supervisor.overdue(now):
            fault = self._restart_faults[fid]
            seen = (f"its status: {_float(status, 'samples') or 0:.0f} sensor samples, "
                    f"{_float(status, 'restart_airspeeds') or 0:.0f} airspeed messages"
                    if status.get("restart_fault_id") == fid else "no status from it")
            reason = (f"not engaged {self.restart_supervisor.engage_timeout_s:g} s after start {attempt} ({seen})")
            monitor.publish_event(event(sim_t, "launcher", "restart_retry" if again else "restart_last_attempt",
                                        fault, reason=reason, attempt=attempt))
            if not self.options.quiet:
                print(f"[vscl-rig up] controller restart {fid}: {reason}; "
                      + ("starting it again" if again else "no more attempts: this start is left to engage"),
                      file=sys.stderr, flush=True)
            if not again:
                continue
            self._kill_for_fault("controller", monitor)
            self._start_restarted_controller(fault, now, attempt + 1)

    def stop(self, sigint_wait_s: float = 8.0, sigterm_wait_s: float = 3.0,
             spin=None) -> dict[str, int]:
        """SIGINT, wait, SIGTERM, wait, SIGKILL (of the process group); the nodes first, then the recorder
        (so that it drains everything they published before closing the bag, their final statuses
        included). The nodes leave real-time scheduling before the SIGINT, the recorder (which drains
        at its priority) before the SIGTERM: nothing a stopping process waits for can be starved, and
        this launcher keeps the CPU time to escalate. ``spin(s)`` runs while waiting (the monitor takes
        the nodes' final counts). Return the exit codes."""
        groups = [[n for n in self.processes if n != "recorder"], [n for n in self.processes if n == "recorder"]]
        for group in groups:
            procs = [self.processes[n] for n in group]
            # the recorder drains its queue before it closes the bag: on a loaded host that takes a while
            first_wait_s = max(sigint_wait_s, 120.0) if group == ["recorder"] else sigint_wait_s
            for sig, wait_s in ((signal.SIGINT, first_wait_s), (signal.SIGTERM, sigterm_wait_s),
                                (signal.SIGKILL, 5.0)):
                alive = [p for p in procs if p.poll() is None]
                if not alive:
                    break
                for p in alive:
                    if sig != signal.SIGINT or group != ["recorder"]:
                        scheduling.demote_process(p.pid)
                    try:
                        if sig == signal.SIGKILL:
                            os.killpg(p.pid, sig)  # each node leads its own session (start_new_session)
                        else:
                            p.send_signal(sig)
                    except ProcessLookupError:
                        pass
                end = time.monotonic() + wait_s
                while spin is not None and time.monotonic() < end and any(p.poll() is None for p in alive):
                    spin(0.05)
                if spin is not None:
                    spin(0.1)  # the last statuses still in flight
                for p in alive:
                    try:
                        p.wait(timeout=max(0.0, end - time.monotonic()))
                    except subprocess.TimeoutExpired:
                        pass
        for log in self._logs.values():
            log.close()
        return {n: p.returncode for n, p in self.processes.items()}

    def log_tail(self, name: str, lines: int = 15) -> str:
        path = self.log_dir / f"{name}.log"
        if not path.is_file():
            return ""
        return "\n".join(path.read_text(errors="replace").splitlines()[-lines:])

    # ------------------------------------------------------------------ run
    def _progress_line(self, monitor: _Monitor) -> str:
        p, t, c = (monitor.status.get(n, {}) for n in ("plant", "tunnel", "controller"))
        sim_t = _float(p, "sim_time_s") or 0.0
        v = _float(t, "airspeed_m_s")
        amp = _float(t, "tip_amplitude_m")
        mx = _float(p, "max_abs_tip_m")
        ctrl = monitor.messages.get("controller", "?")
        parts = [f"t={sim_t:7.2f} s", f"V={v:7.2f} m/s" if v is not None else "V=   -   ",
                 f"tip amp={amp * 1e3:7.3f} mm" if amp is not None else "tip amp=   -  ",
                 f"(max {mx * 1e3:.3f} mm)" if mx is not None else "",
                 f"tunnel={t.get('state', '-')}", f"controller={ctrl}",
                 f"steps={p.get('steps', '-')} overruns={p.get('overruns', '-')}"]
        if c.get("saturated_samples"):
            parts.append(f"saturated={c['saturated_samples']}")
        return "  ".join(x for x in parts if x)

    def run(self) -> tuple[int, dict[str, Any]]:
        """Start the graph, wait for the end of the run, stop it; return (exit code, result)."""
        o = self.options
        os.environ[DISCOVERY_ENV] = "SUBNET" if o.network else "LOCALHOST"  # the monitor's own participant
        use_rig_profiles()
        if self.real_time_priority and not o.lockstep:
            _supervise_at_rr1()  # before the monitor's participant: its middleware threads inherit it
        monitor = _Monitor()
        code, reason = EXIT_OK, "profile_complete"
        died: dict[str, int] = {}
        t_start = time.monotonic()
        tty = sys.stderr.isatty()
        # Ctrl-C / SIGTERM set a flag instead of raising: a KeyboardInterrupt raised inside an rclpy
        # call (a take in the monitor's executor) surfaces as a RuntimeError from pybind11 instead
        interrupted: list[int] = []
        previous = _flag_signals(interrupted)
        try:
            self.start()
            if self.live:
                self._announce_live()
            code, reason, died = self._watch(monitor, interrupted, t_start, tty)
        except KeyboardInterrupt:
            code, reason = EXIT_INTERRUPTED, "interrupted"
        finally:
            exit_codes = self.stop(spin=monitor.spin)
            result = self._result(monitor, reason, exit_codes, time.monotonic() - t_start)
            monitor.close()
            for sig, handler in previous.items():
                signal.signal(sig, handler)
        if self.start_failure:  # an error, also with --quiet
            print(f"[vscl-rig up] error: {self.start_failure}; logs in {self.log_dir}", file=sys.stderr, flush=True)
        if not o.quiet:
            self._print_summary(reason, result, died, tty)
        return code, result

    def _announce_live(self) -> None:
        """Wait (up to 30 s) for the live-view servers' addresses and print them, with the control token."""
        urls = self.live_urls(timeout_s=30.0)
        if self.options.quiet:
            return
        for name in self.live:
            print(f"[vscl-rig up] {name}: {urls.get(name, 'not serving (see its log)')}", file=sys.stderr,
                  flush=True)
        if self.control_token:
            print(f"[vscl-rig up] control token {self.control_token} (console: "
                  f"{urls.get('console', 'http://HOST:PORT/')}?token={self.control_token}; Foxglove: set "
                  "the server parameter control_token)", file=sys.stderr, flush=True)

    def _watch(self, monitor: _Monitor, interrupted: list[int], t_start: float,
               tty: bool) -> tuple[int, str, dict[str, int]]:
        """Spin the monitor, run the process faults and print progress until the run ends: return (exit
        code, end reason, the nodes that died). KeyboardInterrupt when ``interrupted`` gets a signal."""
        o = self.options
        last_progress = 0.0
        complete_at = None
        watch = StartupWatch(NODES, o.startup_timeout_s, t_start)
        while True:
            if interrupted:
                raise KeyboardInterrupt
            monitor.spin(0.1)
            if interrupted:
                raise KeyboardInterrupt
            self._process_faults(monitor, time.monotonic())
            died = self.dead_nodes()
            if died:
                return EXIT_NODE_DIED, "node_died", died
            now = time.monotonic()
            self.start_failure = watch.failure(now, monitor.status)
            if self.start_failure:
                return EXIT_START_FAILED, "start_failed", {}
            tunnel = monitor.status.get("tunnel", {})
            if complete_at is None and tunnel.get("profile_complete"):
                complete_at = now
            if complete_at is not None and (monitor.received.get("plant", 0) > complete_at + 0.05
                                            or now - complete_at > 3.0):
                return EXIT_OK, "profile_complete", {}  # a plant status from after the end, for the final numbers
            if o.timeout_s is not None and now - t_start > o.timeout_s:
                return EXIT_TIMEOUT, "timeout", {}
            if not o.quiet and now - last_progress >= (0.5 if tty else 2.0):
                last_progress = now
                line = self._progress_line(monitor)
                print(("\r" + line) if tty else f"[vscl-rig up] {line}", end="" if tty else "\n",
                      file=sys.stderr, flush=True)

    def _print_summary(self, reason: str, result: dict[str, Any], died: dict[str, int], tty: bool) -> None:
        """The end of the run on stderr: the dead nodes' last log lines and one summary line."""
        if tty:
            print(file=sys.stderr)
        for name in died:
            print(f"[vscl-rig up] node {name} exited with code {died[name]}; last lines of "
                  f"{self.log_dir / (name + '.log')}:\n{self.log_tail(name)}", file=sys.stderr)
        max_v, max_tip = result["max_airspeed_m_s"], result["max_tip_amplitude_m"]
        held = f" held={result['held']} at {result['hold_airspeed_m_s']} m/s ({result['hold_reason']})" \
            if result.get("held") else ""
        print(f"[vscl-rig up] {reason}: tripped={result['tripped']}{held} max V "
              f"{'-' if max_v is None else f'{max_v:.2f}'} m/s, max tip "
              f"{'-' if max_tip is None else f'{1e3 * max_tip:.3f}'} mm; logs in {self.log_dir}", file=sys.stderr)

    def _result(self, monitor: _Monitor, reason: str, exit_codes: dict[str, int], wall_s: float) -> dict:
        p, t, c = (monitor.status.get(n, {}) for n in ("plant", "tunnel", "controller"))
        max_tip = [v for v in (_float(p, "max_abs_tip_m"), _float(t, "max_abs_tip_m")) if v is not None]
        steps = _float(p, "steps")
        overruns = _float(p, "overruns")
        return {
            "tripped": bool(t.get("tripped")),
            "trip_airspeed_m_s": _float(t, "trip_airspeed_m_s"),
            "trip_time_s": _float(t, "trip_time_s"),
            "trip_reason": t.get("trip_reason") or None,
            "max_airspeed_m_s": _float(t, "max_airspeed_m_s"),
            "max_tip_amplitude_m": max(max_tip) if max_tip else None,
            "bag": str(Path(self.options.record_bag).resolve()) if self.options.record_bag else None,
            "controller_enabled": bool(c.get("enabled")) if c else not self.options.open_loop,
            "open_loop_only": self.open_loop_only,
            "steps": int(steps) if steps is not None else None,
            "overruns": int(overruns) if overruns is not None else None,
            "sim_time_s": _float(p, "sim_time_s"),
            "wall_time_s": wall_s,
            "lockstep": self.options.lockstep, "real_time_priority": self.real_time_priority,
            "diverged": bool(p.get("diverged")),
            "stale_command_events": int(_float(p, "stale_events") or 0),
            "airspeed_clamped_count": int(_float(p, "airspeed_clamped_count") or 0),
            "max_abs_command_v": _float(c, "max_abs_command_v"),
            "saturated_samples": int(_float(c, "saturated_samples") or 0),
            "flutter_speed_m_s": self.model.flutter_speed_m_s,
            "divergence_speed_m_s": getattr(self.model, "divergence_speed_m_s", None),
            "model_file": self.model_file,
            "end_reason": reason,
            "start_failure": self.start_failure,
            "foxglove_url": self.urls.get("foxglove"),
            "console_url": self.urls.get("console"),
            "node_exit_codes": exit_codes,
            "log_dir": str(self.log_dir),
            "discovery": discovery_name("SUBNET" if self.options.network else "LOCALHOST"),
            "time_policy": "lockstep" if self.options.lockstep else p.get("time_policy", self.options.time_policy),
            "real_time_factor": _float(p, "real_time_factor"),
            "longest_pause_s": _float(p, "longest_pause_s") or 0.0,
            "slipped_s": _float(p, "slipped_s") or 0.0,
            "late_commands": int(_float(p, "late_commands") or 0),
            "refused_messages": sum(int(_float(monitor.status.get(n, {}), "refused_messages") or 0) for n in NODES),
            **self._fault_result(monitor),
            **self._message_counts(monitor),
            **self._monitor_result(monitor, t),
        }

    def _fault_result(self, monitor: _Monitor) -> dict:
        """The faults of the run and their outcomes (from /rig/events)."""
        return {"faults": fault_outcomes(monitor.events), "events_count": len(monitor.events),
                "recorder_killed": self.recorder_killed}

    def _message_counts(self, monitor: _Monitor) -> dict:
        """``topics`` {name: {published, recorded}} and ``lost_messages`` (with --record): published
        from the nodes' final statuses, recorded from the bag (its metadata, or the recovered file)."""
        if not self.options.record_bag:
            return {"topics": None, "lost_messages": None}
        per_node = [decode_published(monitor.status.get(n, {}).get("published")) for n in NODES]
        per_node += self.carried_counts
        published: dict[str, int | None] = dict(merge_published(per_node))
        recorded, bag_counts = _bag_counts(Path(self.options.record_bag))
        # the recorder outlives the nodes and has their final statuses even when this monitor missed
        # one on a loaded host: counts only grow, so the larger of the two is the newer
        for topic, entry in ((bag_counts or {}).get("topics") or {}).items():
            if entry.get("published") is not None:
                published[topic] = max(int(published.get(topic) or 0), int(entry["published"]))
        published[topics.RIG_EVENTS] = int(published.get(topics.RIG_EVENTS) or 0) + monitor.published_events
        for topic in recorded:
            published.setdefault(topic, None)
        table, lost = message_accounting(published, recorded, topics=recorded or None,
                                         received=(bag_counts or {}).get("received"))
        return {"topics": table, "lost_messages": lost, "published_counts_exact": self.counts_exact,
                "recorder_queue_overflow": (bag_counts or {}).get("queue_overflow"),
                "duplicates_dropped": (bag_counts or {}).get("duplicates_dropped")}

    def _monitor_result(self, monitor: _Monitor, tunnel: dict[str, str]) -> dict:
        """The monitor's and the envelope protection's keys of the summary."""
        out: dict[str, Any] = {}
        if self.options.envelope_protection or tunnel.get("held") is not None:
            out.update({"held": bool(tunnel.get("held")),
                        "hold_airspeed_m_s": _float(tunnel, "hold_airspeed_m_s"),
                        "hold_reason": tunnel.get("hold_reason") or None,
                        "holds": int(_float(tunnel, "holds") or 0),
                        "envelope_protection": bool(tunnel.get("envelope_protection"))})
        if not self.monitor_on:
            return out
        m = monitor.status.get("monitor", {})
        v_crit = self.model.flutter_speed_m_s or getattr(self.model, "divergence_speed_m_s", None)
        up_to = _float(m, "critical_negative_up_to_m_s")
        out.update({
            "predictions": monitor.predictions,
            "estimates_count": monitor.estimates_count,
            "monitor": {
                "updates": monitor.estimate_messages,
                "skipped_windows": int(_float(m, "skipped_windows") or 0),
                "critical_max_g": _float(m, "critical_max_g"),
                "damping_negative_up_to_m_s": up_to,
                "damping_negative_up_to_fraction": (up_to / v_crit) if (up_to and v_crit) else None,
                "latency_p50_s": _float(m, "latency_p50_s"), "latency_max_s": _float(m, "latency_max_s"),
                "compute_p50_s": _float(m, "compute_p50_s"), "compute_max_s": _float(m, "compute_max_s"),
                "cpu_s": _float(m, "cpu_s"), "excitation_rms_v": self.options.excitation_rms_v,
                "excitation_pulse_v": self.options.excitation_pulse_v,
                "tip_excitation_pulse_n": self.options.tip_excitation_pulse_n
                or self.param_value("plant", "tip_excitation_pulse_n"),
                "lockstep": bool(tunnel.get("monitor_sync")),
                "lockstep_waits": int(_float(tunnel, "monitor_waits") or 0),
                "lockstep_wait_s": _float(tunnel, "monitor_wait_s"),
                "lockstep_timeouts": int(_float(tunnel, "monitor_timeouts") or 0),
            },
        })
        return out


def _bag_counts(bag: Path) -> tuple[dict[str, int], dict | None]:
    """Messages per topic in a bag and its ``message_counts`` custom data (None for a recovered bag)."""
    from vscl_rig.analysis.bagio import read_bag
    from vscl_rig.errors import BagError

    try:
        contents = read_bag(bag, topics=())
    except (BagError, OSError):
        return {}, None
    recorded = {name: info.count for name, info in contents.topics.items()}
    if contents.recovered:  # no summary: count the recovered messages themselves
        try:
            contents = read_bag(bag)
        except (BagError, OSError):
            return recorded, None
        recorded = {name: len(contents.raw.get(name, [])) for name in contents.topics}
    counts = contents.custom_data.get("message_counts")
    return recorded, (json.loads(counts) if counts else None)
