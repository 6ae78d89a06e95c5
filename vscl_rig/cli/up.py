"""``vscl-rig up``: run the rig graph (tunnel, plant, sensor, controller [, recorder]).

Everything is checked before the first node process starts (and before a model file is built): the
``--param`` overrides against the nodes' declared parameters, the profile through its schema, the record
path, the plate and the model file (its embedded plate hash), then every node's parameters as it will get
them. A mistake is one line on stderr (also with ``--quiet``) and exit code 2.
"""

from __future__ import annotations

import argparse
import importlib.util
from pathlib import Path

import yaml

from vscl_rig.cli.common import add_output_flags, add_plate_argument, print_json, progress
from vscl_rig.errors import InputError, ModelFileError
from vscl_rig.model.config import config_sha256, load_plate, shipped_config_dir

DEFAULT_PLATE = "bkwd1"
DEFAULT_PROFILE = "ramp_150_220"


def _parse_param(text: str) -> tuple[str, str, object]:
    try:
        target, value = text.split("=", 1)
        node, name = target.split(".", 1)
    except ValueError:
        raise InputError(f"--param {text!r}: expected NODE.NAME=VALUE, e.g. plant.rate_hz=500") from None
    try:
        parsed = yaml.safe_load(value) if value != "" else ""
    except yaml.YAMLError:
        parsed = value
    return node, name, parsed


def resolve_profile(text: str) -> Path:
    """A profile YAML path, or the name of a shipped profile (``ramp_150_220``)."""
    path = Path(text).expanduser()
    if path.is_file():
        return path
    if path.suffix not in (".yaml", ".yml") and len(path.parts) == 1:
        shipped = shipped_config_dir() / "profiles" / f"{text}.yaml"
        if shipped.is_file():
            return shipped
    names = sorted(p.stem for p in (shipped_config_dir() / "profiles").glob("*.yaml"))
    raise InputError(f"--profile {text!r}: no such file and no shipped profile of that name "
                     f"(shipped: {', '.join(names)})")


def _model_file(args, quiet: bool) -> str:
    """The model file the rig runs: ``--model FILE`` (checked against ``--plate`` when both are given),
    else ``MODEL_DIR/<plate>.npz``, built or rebuilt when it is missing or was built from another version
    of the plate config (its embedded config hash differs)."""
    from vscl_rig.model.modelfile import load_plant_model  # here, not at the top: scipy (+0.3 s on --help)

    if args.model:
        config = load_plate(args.plate) if args.plate else None
        model = load_plant_model(args.model)
        if config is not None and model.config_sha256 and model.config_sha256 != config_sha256(config):
            same_name = model.plate_name == config.name
            raise InputError(
                f"--model {args.model!r} was built from plate {model.plate_name!r}"
                f"{' (another version of its config)' if same_name else ''}, not from --plate {args.plate!r}: "
                "give one of them, or rebuild the model with `vscl-rig build`")
        progress(f"model file {args.model}: plate {model.plate_name}", quiet)
        return args.model
    config = load_plate(args.plate or DEFAULT_PLATE)
    target = Path(args.model_dir) / f"{config.name}.npz"
    sha = config_sha256(config)
    reason = "it does not exist"
    if target.is_file():
        try:
            existing = load_plant_model(target)
        except ModelFileError as exc:
            existing, reason = None, f"it is unreadable ({exc})"
        if existing is not None:
            if existing.config_sha256 == sha:
                progress(f"model file {target}: plate {config.name}, up to date with its config", quiet)
                return str(target)
            reason = "the plate config changed since it was built"
    from vscl_rig.model.build import build_plant_model  # here: the physics (+4 s on --help)
    from vscl_rig.model.modelfile import save_plant_model

    progress(f"building the {config.name} model file {target} ({reason}) ...", quiet)
    save_plant_model(build_plant_model(config, progress=lambda m: progress(m, quiet)), target)
    return str(target)


def _priority(text: str) -> int | None:
    if text == "auto":
        return None
    try:
        value = int(text)
    except ValueError:
        value = -1
    if not 0 <= value <= 99:
        raise argparse.ArgumentTypeError(f"{text!r}: 'auto' or an integer 0-99")
    return value


def _port(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = -1
    if not 0 <= value <= 65535:
        raise argparse.ArgumentTypeError(f"{text!r}: a TCP port 1-65535 (0: any free port)")
    return value


def _require_rclpy() -> None:
    """The rig needs ROS 2 (the physics subcommands do not): say how to get it instead of an ImportError."""
    if importlib.util.find_spec("rclpy") is None:
        raise InputError("the rig needs ROS 2 Jazzy's rclpy: pip install 'vscl_rig[ros]' (Python 3.11, Linux), "
                         "or source a ROS 2 Jazzy installation")


def _number(text: str, ok, what: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not (value == value and abs(value) != float("inf") and ok(value)):
        raise argparse.ArgumentTypeError(f"{text!r}: {what}")
    return value


def _fraction(text: str) -> float:
    return _number(text, lambda v: 0 < v < 1, "a number between 0 and 1")


def _positive(text: str) -> float:
    return _number(text, lambda v: v > 0, "a number > 0")


def _attempts(text: str) -> int:
    return int(_number(text, lambda v: v >= 1 and v == int(v), "a whole number >= 1"))


def _non_negative(text: str) -> float:
    return _number(text, lambda v: v >= 0, "a number >= 0")


def run(args) -> int:
    _require_rclpy()
    # here, after the check: the launcher imports rclpy (absent without the "ros" extra; +0.9 s on --help),
    # and importing vscl_rig.rig limits the BLAS threads of the environment (vscl_rig.blas), for the rig only
    from vscl_rig.rig.core.launch_checks import check_overrides, check_record_path
    from vscl_rig.rig.core.middleware import check_user_profiles
    from vscl_rig.rig.core.profile_schema import read_profile_file
    from vscl_rig.rig.launcher import LaunchOptions, RigLauncher

    # the cheap checks first: nothing is built or started on bad input
    overrides: dict[str, dict] = {}
    for text in args.param or []:
        node, name, value = _parse_param(text)
        overrides.setdefault(node, {})[name] = value
    check_overrides(overrides)
    if args.profile is not None and args.no_profile:
        raise InputError("--profile and --no-profile: give one of them")
    profile = None
    if not args.no_profile:
        profile = str(resolve_profile(args.profile or DEFAULT_PROFILE))
        read_profile_file(profile)
    check_record_path(args.record)
    check_user_profiles()
    if args.timeout is not None and not args.timeout > 0:
        raise InputError(f"--timeout must be > 0 s, got {args.timeout}")
    if not args.startup_timeout > 0:
        raise InputError(f"--startup-timeout must be > 0 s, got {args.startup_timeout}")
    if args.log_dir is not None and Path(args.log_dir).exists() and not Path(args.log_dir).is_dir():
        raise InputError(f"--log-dir {args.log_dir!r}: not a directory")
    options = LaunchOptions(model_file=_model_file(args, args.quiet), profile_file=profile, open_loop=args.open_loop,
                            lockstep=args.lockstep, record_bag=args.record, overrides=overrides,
                            timeout_s=args.timeout, startup_timeout_s=args.startup_timeout,
                            log_dir=args.log_dir, quiet=args.quiet,
                            real_time_priority=args.real_time_priority, cpu_affinity=args.cpu_affinity,
                            faults_file=args.faults, time_policy=args.time_policy, network=args.network,
                            allow_beyond_verified=args.allow_beyond_verified,
                            allow_open_loop_above_flutter=args.allow_open_loop_above_flutter,
                            foxglove_port=args.foxglove, console_port=args.console, bind=args.bind,
                            allow_control=args.allow_control, console_read_only=args.console_read_only,
                            monitor=args.monitor, envelope_protection=args.envelope_protection,
                            protection_margin=args.protection_margin, excitation_rms_v=args.excitation,
                            excitation_pulse_v=args.excitation_pulses,
                            tip_excitation_pulse_n=args.tip_excitation_pulses,
                            hold_timeout_s=args.hold_timeout, restart_engage_timeout_s=args.restart_timeout,
                            restart_max_attempts=args.restart_attempts)
    launcher = RigLauncher(options)  # checks every node's parameters
    if launcher.open_loop_only:
        progress(f"open loop: {launcher.open_loop_only} (the controller node commands 0 V)", args.quiet)
    if profile is None:
        v0, source = launcher.setpoint_start()
        lo = launcher.model.airspeed_range_m_s[0]
        note = f" (below the model's lowest {lo:g} m/s: the plant simulates {lo:g} m/s)" if v0 < lo else ""
        progress(f"set-point mode: the tunnel starts at {v0:g} m/s ({source}){note}; publish "
                 "/tunnel/airspeed_setpoint to change it, Ctrl-C to stop", args.quiet)
    trip = launcher.node_parameters("tunnel").get("trip_amplitude_m")
    if trip is not None:
        source = ("--param tunnel.trip_amplitude_m" if "trip_amplitude_m" in overrides.get("tunnel", {})
                  else "the plate config's tip_amplitude_trip_m")
        progress(f"safety trip at |tip| > {1e3 * float(trip):g} mm ({source})", args.quiet)
    code, result = launcher.run()
    if args.json:
        print_json(result)
    return code


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "up", help="run the rig: tunnel, plant, sensor, controller (one process each)",
        description="Start the rig graph with its parameter files (config/nodes/*.yaml), show progress, "
                    "stop when the tunnel profile completes (or trips and reaches the safe airspeed). "
                    "Every input is checked before the first process starts. "
                    "Exit codes: 0 done, 2 bad input, 3 a node died, 4 timeout, 5 the start did not complete, "
                    "130 interrupted.")
    add_plate_argument(p, "--plate", DEFAULT_PLATE)
    p.add_argument("--model", metavar="FILE",
                   help="plant model file (default: MODEL_DIR/<plate>.npz, built or rebuilt when the plate config "
                        "changed); refused when it was built from another plate than --plate")
    p.add_argument("--model-dir", default="out/models", metavar="DIR",
                   help="where the --plate model files are kept (default out/models)")
    p.add_argument("--profile", metavar="PROFILE",
                   help=f"tunnel ramp profile: a shipped name or a YAML path (default {DEFAULT_PROFILE})")
    p.add_argument("--no-profile", action="store_true",
                   help="set-point mode: the tunnel starts at its initial_airspeed_m_s (else the model's lowest "
                        "airspeed) and follows /tunnel/airspeed_setpoint; stop with Ctrl-C")
    p.add_argument("--open-loop", action="store_true", help="controller disabled (0 V)")
    p.add_argument("--lockstep", action="store_true", help="run the whole graph in lockstep")
    p.add_argument("--record", metavar="BAG", help="record every rig topic into this new bag directory")
    p.add_argument("--param", action="append", metavar="NODE.NAME=VALUE",
                   help="override a node parameter (repeatable), e.g. plant.rate_hz=500; checked against the "
                        "node's declared parameters")
    p.add_argument("--timeout", type=float, metavar="S", help="wall-clock limit of the run, s (default none)")
    p.add_argument("--startup-timeout", type=float, default=120.0, metavar="S",
                   help="wall time the start may take, s (default 120): a rig whose plant has not stepped by "
                        "then is stopped, exit code 5, with what the nodes were waiting for")
    p.add_argument("--cpu-affinity", choices=("auto", "off"), default="auto",
                   help="auto (default): on 2-3 CPUs pin plant+tunnel to one and sensor+controller to another")
    p.add_argument("--real-time-priority", type=_priority, default=None, metavar="N|auto",
                   help="real-time (SCHED_RR) priority of every node's threads (0 = normal scheduling); "
                        "auto (default): 20 in real time where permitted (root/CAP_SYS_NICE), 0 in lockstep")
    p.add_argument("--faults", metavar="FILE",
                   help="fault scenario YAML (faults: [{kind, at_s, ...}]; validated before the start; "
                        "see docs/rig.md); /rig/fault injects at run time")
    p.add_argument("--restart-timeout", type=_positive, default=20.0, metavar="S",
                   help="a controller restarted for a controller_restart fault that has not engaged after S wall "
                        "seconds is started again (default 20)")
    p.add_argument("--restart-attempts", type=_attempts, default=3, metavar="N",
                   help="starts of a restarted controller before the launcher gives up (default 3)")
    p.add_argument("--time-policy", choices=("slip", "catch_up"), default="slip",
                   help="real time, after a host pause: slip (simulation time pauses with the host) or "
                        "catch_up (the missed steps are integrated with the held command)")
    p.add_argument("--network", action="store_true",
                   help="discovery on the local network (ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET): any host of "
                        "the subnet on this ROS_DOMAIN_ID can then see every topic and publish commands; "
                        "default: this host only")
    p.add_argument("--allow-beyond-verified", action="store_true",
                   help="tunnel: accept airspeeds above the model file's verified closed-loop range "
                        "(controller enabled only)")
    p.add_argument("--allow-open-loop-above-flutter", action="store_true",
                   help="tunnel: accept airspeeds above the open-loop flutter speed with the controller off")
    p.add_argument("--foxglove", type=_port, nargs="?", const=8765, default=None, metavar="PORT",
                   help="serve every rig topic over the Foxglove WebSocket protocol (default port 8765); "
                        "open ws://127.0.0.1:PORT in Foxglove with config/foxglove/flutter_test.json")
    p.add_argument("--console", type=_port, nargs="?", const=8080, default=None, metavar="PORT",
                   help="serve the flutter-test console page (default port 8080): http://127.0.0.1:PORT/")
    p.add_argument("--bind", default="127.0.0.1", metavar="ADDRESS",
                   help="address the Foxglove bridge and the console listen on; another than loopback makes "
                        "commands need the control token printed at start-up")
    p.add_argument("--allow-control", action="store_true",
                   help="let Foxglove clients publish operator commands (set-point, hold, controller enable, "
                        "trip reset)")
    p.add_argument("--console-read-only", action="store_true", help="the console without its controls")
    p.add_argument("--log-dir", metavar="DIR", help="directory for the nodes' logs (default: a temp dir)")
    p.add_argument("--monitor", action="store_true",
                   help="start the flutter-test monitor (live damping, flutter-speed predictions)")
    p.add_argument("--envelope-protection", action="store_true",
                   help="the tunnel holds the airspeed on the monitor's predictions (implies --monitor)")
    p.add_argument("--protection-margin", type=_fraction, default=None, metavar="F",
                   help="hold when a predicted critical speed's lower bound is within F of the airspeed "
                        "(tunnel protection_margin, default 0.05)")
    p.add_argument("--hold-timeout", type=_positive, default=None, metavar="S",
                   help="a profile run held this long (simulation time) with no operator action ends (default 10)")
    p.add_argument("--excitation", type=_non_negative, default=0.0, metavar="V",
                   help="open loop: white random AFC actuator voltage of this rms for identification (default 0)")
    p.add_argument("--excitation-pulses", type=_non_negative, default=0.0, metavar="V",
                   help="open loop: AFC actuator pulses of this amplitude for identification (5 ms, random sign, "
                        "every 0.5 s on average; controller excitation_pulse_*; default 0)")
    p.add_argument("--tip-excitation-pulses", type=_non_negative, default=0.0, metavar="N",
                   help="the rig's tip exciter: tip-force pulses of this amplitude for identification, on any plate "
                        "(5 ms, random sign, every 0.5 s on average; plant tip_excitation_pulse_*; default 0)")
    add_output_flags(p, "the run's result (at the end)", progress_what="progress")
    p.set_defaults(func=run)
