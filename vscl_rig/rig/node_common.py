"""What the rig's rclpy nodes share: parameter declaration/validation, stamps, diagnostics, main().

Nodes are thin shells (the physics core knows nothing of ROS): they declare the parameters
of :mod:`vscl_rig.rig.core.params`, validate them at start-up and in a parameter callback, call the
core, and publish. Every node runs a ``spin_once`` loop on a ``SingleThreadedExecutor``
(``EventsExecutor`` is broken in this rclpy build) and shuts down on SIGINT/SIGTERM/Ctrl-C.
"""

from __future__ import annotations

import ctypes
import gc
import json
import os
import signal
import sys
import threading
import time
from collections.abc import Callable
from typing import Any

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter

from vscl_rig.errors import ConfigError, StartError, VsclError
from vscl_rig.rig import topics
from vscl_rig.rig.core import scheduling
from vscl_rig.rig.core.diagnostics import ERROR, OK, WARN, encode_values, status_name
from vscl_rig.rig.core.middleware import use_rig_profiles
from vscl_rig.rig.core.params import ParamSpec, check_runtime_change, parse_cpu_list, validate_params
from vscl_rig.rig.core.recording import PublishCounter
from vscl_rig.rig.core.safety import RefusalLog, restrict_discovery
from vscl_rig.rig.core.startup import required_subscribers
from vscl_rig.rig.wire import WireError

NS_PER_S = 1_000_000_000

#: set by the first SIGINT/SIGTERM: the node's loop ends, it publishes its final counts and closes
STOP = threading.Event()


def stamp_to_ns(stamp) -> int:
    """``builtin_interfaces/Time`` -> integer nanoseconds."""
    return int(stamp.sec) * NS_PER_S + int(stamp.nanosec)


def set_stamp(stamp, t_ns: int) -> None:
    """Write integer nanoseconds into a ``builtin_interfaces/Time`` in place."""
    stamp.sec, stamp.nanosec = divmod(int(t_ns), NS_PER_S)


class FastSubscriptions:
    """Wait on a few hot subscriptions with one reused rcl wait set.

    ``SingleThreadedExecutor.spin_once`` rebuilds its wait set from every entity of the node on each
    call (six parameter services, timers, guard conditions ...), which costs a few hundred
    microseconds of Python per message: more than the DDS hop itself. The 1 kHz streams are taken
    here instead; everything else still goes through the executor (see :meth:`RigNode.spin_some`).
    The hot subscriptions are taken out of the node's list of subscriptions, so that the executor
    does not also wait on them and take their messages through its slow path (measured: a fifth of
    the sensor node's time); :meth:`close` destroys them. Falls back to the executor if this rclpy
    lacks the (internal) wait-set API.
    """

    def __init__(self, node: Node, subscriptions: list):
        from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
        from rclpy.signals import SignalHandlerGuardCondition

        self.subscriptions = list(subscriptions)
        self._entries = [(s.handle, s.handle.pointer, s.msg_type, s.raw, s.callback) for s in self.subscriptions]
        self.wait_set = _rclpy.WaitSet(len(self.subscriptions), 1, 0, 0, 0, 0, node.context.handle)
        self.sigint_guard = SignalHandlerGuardCondition(context=node.context)
        self._guard = self.sigint_guard.handle
        self.detached = []
        node_subscriptions = getattr(node, "_subscriptions", None)
        if isinstance(node_subscriptions, list):
            for sub in self.subscriptions:
                if sub in node_subscriptions:
                    node_subscriptions.remove(sub)
                    self.detached.append(sub)

    def close(self) -> None:
        """Destroy the subscriptions taken from the node (the node no longer knows them)."""
        for sub in self.detached:
            try:
                sub.destroy()
            except Exception:  # noqa: BLE001 - shutting down anyway
                pass
        self.detached = []

    def poll(self, timeout_s: float) -> int:
        """Wait up to ``timeout_s`` for messages; run the callbacks of all that are there, in order."""
        ws = self.wait_set
        ws.clear_entities()
        for entry in self._entries:
            ws.add_subscription(entry[0])
        ws.add_guard_condition(self._guard)
        ws.wait(int(timeout_s * 1e9))
        ready = ws.get_ready_entities("subscription")
        taken = 0
        for handle, pointer, msg_type, raw, callback in self._entries:
            if pointer not in ready:
                continue
            while True:
                with handle:
                    info = handle.take_message(msg_type, raw)
                if info is None:
                    break
                taken += 1
                callback(info[0])
        return taken


def declare_params(node: Node, specs: list[ParamSpec]) -> dict[str, Any]:
    """Declare the node's parameters and return them validated (raises ConfigError naming the parameter).

    Parameters that cannot change at run time are read-only (rclpy refuses a change before any
    callback runs). Typing stays dynamic: ``-p rate_hz:=1000`` gives an integer for a float, which
    :func:`~vscl_rig.rig.core.params.validate_params` accepts and converts; a string array is
    declared with its type, since an empty default carries none.
    """
    values = {}
    for spec in specs:
        descriptor = ParameterDescriptor(description=spec.description, dynamic_typing=True,
                                         read_only=not spec.runtime)
        if isinstance(spec.default, tuple):
            descriptor.dynamic_typing = False
            value = node.declare_parameter(spec.name, Parameter.Type.STRING_ARRAY, descriptor).value
            values[spec.name] = spec.default if value is None else value
        else:
            values[spec.name] = node.declare_parameter(spec.name, spec.default, descriptor).value
    return validate_params(specs, values, node.get_name())


class RigNode(Node):
    """Base of the rig nodes: validated parameters and run-time parameter checks.

    Parameters
    ----------
    name : str
        Node name (``plant``, ``sensor``, ...).
    specs : list of ParamSpec
        The node's parameters.
    """

    def __init__(self, name: str, specs: list[ParamSpec]):
        super().__init__(name)
        self.specs = specs
        self.params: dict[str, Any] = declare_params(self, specs)  # raises ConfigError
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.executor_ = SingleThreadedExecutor(context=self.context)
        self.executor_.add_node(self)
        self.diagnostics_pub = None
        self.events_pub = topics.create_publisher(self, topics.RIG_EVENTS)
        self.published = PublishCounter()
        self.refusals = RefusalLog()
        self._last_status: tuple | None = None
        self._wall_start = time.perf_counter()
        self._fast: FastSubscriptions | None = None
        self._next_slow_spin = 0.0
        self._set_scheduling()

    def _set_scheduling(self) -> None:
        """Timer slack 1 ns (sleeps wake on time), CPU affinity and real-time priority (Linux).

        Affinity and priority go to every thread of the process, not only this one: the
        middleware's delivery threads (Fast DDS shared-memory listeners, event thread) carry each
        message to the waiting node; left at normal priority they were starved by the real-time
        threads (measured: loop latency p99 25 ms instead of 2.7 ms). They run one priority level
        below the node's own thread, and every thread under SCHED_RR, not SCHED_FIFO: a middleware
        thread that busy-waits for another of its priority (Fast DDS's asynchronous writer does) must
        neither starve the node's loop nor spin for ever (:mod:`vscl_rig.rig.core.scheduling`).
        Called once the node exists and again by :func:`run_node` before the loop (threads started since).
        """
        try:
            ctypes.CDLL(None, use_errno=True).prctl(29, ctypes.c_ulong(1), 0, 0, 0)  # PR_SET_TIMERSLACK
        except (OSError, AttributeError):
            pass
        priority = int(self.params.get("real_time_priority", 0))
        cpus = parse_cpu_list(self.params.get("cpu_affinity", ""))
        if priority <= 0 and not cpus:
            return
        tids = scheduling.process_threads() or [0]
        problem = scheduling.set_real_time(tids, scheduling.thread_levels(tids, threading.get_native_id(), priority),
                                           cpus)
        if problem and not getattr(self, "_scheduling_warned", False):
            self._scheduling_warned = True
            self.get_logger().warning(
                f"real_time_priority={priority}, cpu_affinity={self.params.get('cpu_affinity', '')!r}: "
                f"not permitted here ({problem}); running with normal scheduling")

    def use_fast_subscriptions(self, subscriptions: list) -> None:
        """Take these (high-rate) subscriptions with :class:`FastSubscriptions` in :meth:`spin_some`."""
        try:
            self._fast = FastSubscriptions(self, subscriptions)
        except (ImportError, AttributeError, TypeError) as exc:
            self.get_logger().warning(f"fast wait set unavailable ({exc}); using the executor")
            self._fast = None

    def spin_some(self, timeout_s: float, slow_period_s: float = 0.1) -> None:
        """Wait for and handle messages: the hot ones directly, the rest every ``slow_period_s``."""
        if self._fast is None:
            self.executor_.spin_once(timeout_sec=timeout_s)
            return
        self._fast.poll(timeout_s)
        self.spin_slow(slow_period_s)

    def poll_hot(self, timeout_s: float) -> None:
        """Wait up to ``timeout_s`` for the hot subscriptions only and handle what came."""
        if self._fast is None:
            self.executor_.spin_once(timeout_sec=timeout_s)
        else:
            self._fast.poll(timeout_s)

    def spin_all(self, timeout_s: float, slow_callbacks: int = 5) -> None:
        """Wait up to ``timeout_s`` for the hot subscriptions, then up to ``slow_callbacks`` executor
        callbacks (for nodes off the control loop that take ``/diagnostics`` and commands: the live view)."""
        if self._fast is not None:
            self._fast.poll(timeout_s)
        else:
            self.executor_.spin_once(timeout_sec=timeout_s)
        for _ in range(slow_callbacks):
            self.executor_.spin_once(timeout_sec=0)

    def spin_slow(self, slow_period_s: float = 0.1) -> None:
        """Every ``slow_period_s``: parameters, services, set-points (a few per period; an executor pass
        costs about 0.13 ms even when idle, so not every step)."""
        if self._fast is None:
            return
        now = time.perf_counter()
        if now >= self._next_slow_spin:
            self._next_slow_spin = now + slow_period_s
            for _ in range(3):
                self.executor_.spin_once(timeout_sec=0)

    def _on_set_parameters(self, parameters) -> SetParametersResult:
        try:
            typed = {p.name: check_runtime_change(self.specs, p.name, p.value, self.get_name())
                     for p in parameters}
            self.check_parameter_change(typed)
        except ConfigError as exc:
            self.get_logger().warning(f"rejected: {exc}")
            return SetParametersResult(successful=False, reason=str(exc))
        for name, value in typed.items():
            if name in self.params:
                self.params[name] = value
                self.on_parameter_change(name, value)
        return SetParametersResult(successful=True)

    def check_parameter_change(self, typed: dict[str, Any]) -> None:
        """Refuse a run-time change (each value already of its type and within its own range) that does
        not fit the node's other parameters: raise :class:`ConfigError` naming the parameter and value
        (override in the node; nothing is applied when it raises)."""

    def on_parameter_change(self, name: str, value: Any) -> None:
        """Apply an accepted run-time change (override in the node)."""

    def subscribers_matched(self, *publishers) -> bool:
        """Whether each publisher has ``start_min_subscribers`` subscribers, the nodes named in
        ``start_required_subscribers`` among them (the start-up gate: a node answers its first message
        only once every subscriber that must not miss it has matched; a count alone can be met by a
        bridge or a monitor before the recorder)."""
        return not self.missing_subscribers(*publishers)

    def missing_subscribers(self, *publishers, need: int | None = None) -> list[str]:
        """What :meth:`subscribers_matched` still waits for, one entry per publisher short of it, e.g.
        ``/plant/state: 1 of 2 subscribers, recorder not among them`` (empty: every one matched).
        ``need``: the count (default ``start_min_subscribers``)."""
        need = self.params["start_min_subscribers"] if need is None else need
        entries = [n.strip() for n in self.params.get("start_required_subscribers", "").split(",") if n.strip()]
        out = []
        for pub in publishers:
            count = pub.get_subscription_count()
            required = required_subscribers(entries, pub.topic_name)
            absent = sorted(required - {info.node_name for info in self.get_subscriptions_info_by_topic(pub.topic_name)}
                            ) if required else []
            if count < need or absent:
                out.append(f"{pub.topic_name}: {count} of {need} subscriber{'s' if need != 1 else ''}"
                           + (f", {', '.join(absent)} not among them" if absent else ""))
        return out

    def decoded(self, decode: Callable, data: bytes, what: str):
        """``decode(data)`` of a raw message, or None after a (throttled) warning naming ``what``."""
        try:
            return decode(data)
        except WireError as exc:
            self.get_logger().warning(f"{what} ignored: {exc}", throttle_duration_sec=1.0)
            return None

    def spin_until(self, condition: Callable[[], bool], timeout_s: float, step_s: float = 0.01) -> bool:
        """Spin until ``condition()`` or the timeout; return the condition."""
        end = time.perf_counter() + timeout_s
        while not condition():
            if not self.ok() or time.perf_counter() > end:
                return condition()
            self.spin_some(step_s)
        return True

    def ok(self) -> bool:
        """The node runs on: rclpy is up and no stop was asked for (SIGINT/SIGTERM)."""
        return rclpy.ok() and not STOP.is_set()

    def publish_counted(self, publisher, topic: str, message) -> None:
        """Publish and count one message (the counts go into the node's status, ``published``)."""
        publisher.publish(message)
        self.published.count(topic)

    def status_gate_open(self) -> bool:
        """/diagnostics and /rig/events go out once /diagnostics has ``diagnostics_min_subscribers``."""
        need = self.params.get("diagnostics_min_subscribers", 0)
        if not need or self.diagnostics_pub is None:
            return True
        if not getattr(self, "_status_gate", False):  # at most 10 s: a missing subscriber must not mute it
            # /rig/events has the same subscribers (launcher, tunnel, recorder): matched too, or the
            # first events (a restarted node's) could miss the recorder
            events_ok = self.events_pub is None or self.events_pub.get_subscription_count() >= need
            self._status_gate = ((self.diagnostics_pub.get_subscription_count() >= need and events_ok)
                                 or time.perf_counter() - self._wall_start > 10.0)
        return self._status_gate

    def emit_event(self, event: dict) -> None:
        """Publish one JSON event on /rig/events (faults, refusals, outcomes) and log it."""
        self.get_logger().info(f"event: {json.dumps(event, sort_keys=True)}")
        if self.events_pub is None:
            return
        self._pending_events = getattr(self, "_pending_events", [])
        self._pending_events.append(json.dumps(event, sort_keys=True))
        self._flush_events()

    def _flush_events(self) -> None:
        """Publish the events held back while the status gate was closed (see :meth:`status_gate_open`)."""
        pending = getattr(self, "_pending_events", None)
        if not pending or self.events_pub is None or not self.status_gate_open():
            return
        event_class = topics.message_class(topics.RIG_EVENTS)
        for text in pending:
            self.publish_counted(self.events_pub, topics.RIG_EVENTS, event_class(data=text))
        self._pending_events = []

    def refuse(self, topic: str, reason: str, **extra) -> None:
        """A command message refused: never applied; warned (throttled), counted, reported as an event."""
        self.get_logger().warning(f"{topic}: refused: {reason}", throttle_duration_sec=1.0)
        if self.refusals.refuse(topic, reason, time.monotonic()):
            self.emit_event({"t_s": self.sim_time_s(), "node": self.get_name(), "event": "refused",
                             "topic": topic, "reason": reason, **extra})

    def sim_time_s(self) -> float:
        """The node's simulation time (override)."""
        return 0.0

    def publish_status(self, level: int, message: str, values: dict[str, Any], stamp_ns: int,
                       final: bool = False) -> None:
        """Publish one ``DiagnosticStatus`` named ``vscl_rig/<node>`` on /diagnostics, with the
        node's published counts (this message included) and its refused-message count."""
        if self.diagnostics_pub is None or not self.status_gate_open():
            return
        self._flush_events()
        self._last_status = (level, message, dict(values), stamp_ns)
        self.published.count(topics.DIAGNOSTICS)
        values = dict(values)
        values["published"] = self.published.encoded()
        values["refused_messages"] = self.refusals.total
        values["final"] = final
        status = DiagnosticStatus(level=bytes([level]), name=status_name(self.get_name()),
                                  message=message, hardware_id="vscl_rig")
        status.values = [KeyValue(key=k, value=text) for k, text in encode_values(values)]
        array = DiagnosticArray()
        set_stamp(array.header.stamp, stamp_ns)
        array.status = [status]
        self.diagnostics_pub.publish(array)

    def finish(self) -> None:
        """After the loop (a stop was asked for): the data messages acknowledged by every reliable
        subscriber (at most ``FLUSH_BOUND_S``), then the last events and a final status with the complete
        published counts, waited for until every subscriber has it (reliable) or 1 s."""
        if not rclpy.ok():
            return
        self.on_finish()
        # the data published so far reaches its reliable subscribers (the recorder) before the node goes:
        # a stopping node's middleware may still hold its last messages (a busy host delays delivery)
        deadline = time.monotonic() + FLUSH_BOUND_S
        for pub in list(self.publishers):
            if pub in (self.events_pub, self.diagnostics_pub):
                continue
            try:
                pub.wait_for_all_acked(Duration(seconds=max(0.0, deadline - time.monotonic())))
            except Exception:  # noqa: BLE001 - best effort on the way out
                pass
        if self._last_status is not None:
            level, message, values, stamp_ns = self._last_status
            self.publish_status(level, message, values, stamp_ns, final=True)
        for status_pub in (self.events_pub, self.diagnostics_pub):
            if status_pub is not None:
                try:
                    status_pub.wait_for_all_acked(Duration(seconds=1.0))
                except Exception:  # noqa: BLE001 - best effort on the way out
                    pass

    def run(self) -> None:
        """The node's loop until shutdown (every node defines it; :func:`run_node` calls it)."""
        raise NotImplementedError

    def on_finish(self) -> None:
        """Hook before the final status (override: refresh the values, last events)."""

    def close(self) -> None:
        """Stop threads and release the node (override to stop threads first)."""
        if self._fast is not None:
            self._fast.close()
        try:
            self.executor_.remove_node(self)
            self.executor_.shutdown(timeout_sec=0.5)
        except Exception:  # noqa: BLE001 - shutting down anyway
            pass
        self.destroy_node()


__all__ = ["ERROR", "OK", "WARN", "FastSubscriptions", "RigNode", "declare_params", "run_node", "set_stamp",
           "stamp_to_ns"]


#: a stopping node ends within this long whatever happens (its final status takes about 2 s)
EXIT_BOUND_S = 15.0
#: a stopping node waits at most this long for its data messages to be acknowledged (reliable subscribers)
FLUSH_BOUND_S = 3.0


def _exit_if_stuck(seconds: float) -> None:
    """From now on the process ends within ``seconds`` whatever happens: a middleware call that never
    returns must not leave a node behind after a stop. A thread prints and exits after ``seconds``;
    if the interpreter cannot run it (a call that holds the interpreter lock and never returns), the
    kernel ends the process 2 s later (SIGALRM, :func:`~vscl_rig.rig.core.scheduling.arm_exit_alarm`)."""
    scheduling.arm_exit_alarm(seconds + 2.0)

    def watchdog():
        time.sleep(seconds)
        print("node: shutdown took too long; exiting", file=sys.stderr, flush=True)
        os._exit(0)

    threading.Thread(target=watchdog, name="exit-watchdog", daemon=True).start()


def run_node(node_factory: Callable[[], RigNode], prog: str, args: list[str] | None = None) -> int:
    """Create the node, run its loop, and shut down cleanly; return the process exit code.

    User errors (invalid parameters, bad model file) print one line and give exit code 2.
    Discovery is restricted to the local host unless ``ROS_AUTOMATIC_DISCOVERY_RANGE`` says
    otherwise. The first SIGINT/SIGTERM ends the loop and the node reports its final counts
    (:meth:`RigNode.finish`); a second one interrupts at once.
    """
    from rclpy.signals import SignalHandlerOptions

    restrict_discovery()
    use_rig_profiles()
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)

    def on_signal(signum, frame):
        if STOP.is_set():
            raise KeyboardInterrupt
        STOP.set()
        # a stopping node needs no real-time priority; at normal priority nothing it waits for in its
        # teardown can be starved by one of its own threads, nor can it starve the host
        scheduling.demote_process()
        _exit_if_stuck(EXIT_BOUND_S)

    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, on_signal)
    node = None
    try:
        node = node_factory()
        node._set_scheduling()  # threads started since
        gc.collect()
        gc.freeze()  # the start-up objects (rclpy, numpy, the model) stay out of the loop's collections
        node.run()
        node.finish()
        return 0
    except (KeyboardInterrupt, ExternalShutdownException):
        return 0
    except StartError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr, flush=True)
        return 5
    except VsclError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr, flush=True)
        return 2
    except Exception:
        # rclpy's signal thread shuts the context down while this thread may be inside a take or a
        # wait, which then raises (e.g. "Unable to convert call argument"): that is a clean stop
        end = time.monotonic() + 1.0
        while rclpy.ok() and time.monotonic() < end:
            time.sleep(0.01)
        if not rclpy.ok():
            return 0
        raise
    finally:
        if node is not None:
            try:
                node.close()
            except Exception as exc:  # noqa: BLE001 - report, still shut down
                print(f"{prog}: error while closing: {exc}", file=sys.stderr)
        rclpy.try_shutdown()
