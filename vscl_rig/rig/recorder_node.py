"""Recorder node: writes every rig topic to a rosbag2 bag (MCAP by default) with ``rosbags``.

Usage::

    vscl-rig-recorder --ros-args -p output:=runs/ramp1 [-p storage:=sqlite3] [-p topics:="[/plant/state]"]

Parameters: ``RECORDER_PARAMS`` of :mod:`vscl_rig.rig.core.params` (documented in
``config/nodes/recorder.yaml`` and docs/rig.md). With ``topics`` empty every topic in the graph
except ``/rosout`` and ``/parameter_events`` is recorded, discovered every ``discovery_period_s``
with ``get_topic_names_and_types``. Every ``flush_period_s`` the open MCAP chunk is closed and the
file flushed (sqlite3: committed), so a SIGKILL loses at most that much. On SIGINT/SIGTERM the node
keeps taking messages until none arrived for ``drain_quiet_s``, at most ``drain_max_s``, then closes
the bag: messages published before the signal and still in flight (DDS queues, a stalled machine)
are not lost. A second signal closes at once.

Lossless by design: the main thread only takes messages (raw, through one reused wait set, every
ready message of every topic per wake-up) and appends them to a bounded queue; a writer thread
drains it in batches into the bag and closes a chunk every ``flush_period_s``. The rig's topics are
subscribed at start (documented types and QoS), before the nodes publish; other topics are found by
discovery. A message whose bytes equal the previous one on the same data topic (the start-up
handshake re-sends the first sample until every subscriber matched) is not recorded. The nodes'
published counts (their ``/diagnostics`` status, key ``published``) and the recorded counts go into
``custom_data`` ``message_counts``: ``{"topics": {name: {"published", "recorded"}}, "lost_messages",
"queue_overflow", "duplicates_dropped", ...}``.

Subscriptions are raw (serialized CDR bytes written straight into the bag). QoS: for the topics of
:mod:`vscl_rig.rig.topics` the documented profile with a depth of ``RECORDER_DEPTH`` (10 s of a 1 kHz
stream: the take thread may be starved for seconds on an overloaded host); for other
topics one compatible with every publisher (reliable only if all publishers are reliable, transient
local only if all are). The publishers' QoS are stored as ``offered_qos_profiles`` (for
``ros2 bag play``). Log time stamps are the receive wall time (as ``ros2 bag record``); messages carry
the simulation time in their headers.

The recorder parameters and the latched ``/rig/config`` JSON (model file hash, node parameters) go
into ``metadata.yaml`` ``custom_data`` (keys ``recorder``, ``rig_config``); ``/rig/config`` is also
recorded as a topic.
"""

from __future__ import annotations

import functools
import importlib
import json
import os
import signal
import sys
import threading
import time
from dataclasses import dataclass

import rclpy
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.exceptions import ParameterException
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rclpy.signals import SignalHandlerOptions
from rclpy.subscription import Subscription
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

from vscl_rig.analysis.bagio import IncrementalBagWriter
from vscl_rig.errors import VsclError
from vscl_rig.rig import topics
from vscl_rig.rig.core import scheduling
from vscl_rig.rig.core.middleware import use_rig_profiles
from vscl_rig.rig.core.params import RECORDER_PARAMS
from vscl_rig.rig.core.recording import (
    DuplicateFilter,
    RecordQueue,
    WriterThread,
    decode_published,
    merge_published,
    message_accounting,
)
from vscl_rig.rig.core.safety import restrict_discovery
from vscl_rig.rig.node_common import FastSubscriptions, declare_params
from vscl_rig.rig.topics import DATA_DEPTH, TOPICS

EXCLUDED_TOPICS = ("/rosout", "/parameter_events")
#: the recorder's reader queue per topic (the publishers keep DATA_DEPTH for late acks)
RECORDER_DEPTH = max(DATA_DEPTH, 10_000)


def _rosbags_qos(profile):
    """rclpy QoSProfile -> rosbags Qos (for metadata.yaml offered_qos_profiles)."""

    def duration(d):
        ns = int(d.nanoseconds)
        return QosTime(ns // 1_000_000_000, ns % 1_000_000_000)

    return Qos(
        history=QosHistory(int(profile.history)),
        depth=int(profile.depth),
        reliability=QosReliability(int(profile.reliability)),
        durability=QosDurability(int(profile.durability)),
        deadline=duration(profile.deadline),
        lifespan=duration(profile.lifespan),
        liveliness=QosLiveliness(int(profile.liveliness)),
        liveliness_lease_duration=duration(profile.liveliness_lease_duration),
        avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions),
    )


def subscription_qos(topic: str, publisher_qos: list):
    """QoS for the recorder's subscription: the documented profile, made compatible with the publishers.

    Parameters
    ----------
    topic : topic name
    publisher_qos : rclpy QoSProfile of every publisher currently on the topic
    """
    if topic in TOPICS:
        base = topics.publisher_qos(topic)  # durable topics: transient local, to get what came before the match
        reliability, durability = base.reliability, base.durability
        depth = 10 if TOPICS[topic].qos == "latched" else max(base.depth, RECORDER_DEPTH)
    else:
        reliability, durability = ReliabilityPolicy.RELIABLE, DurabilityPolicy.TRANSIENT_LOCAL
        depth = RECORDER_DEPTH
    # A reliable reader does not match a best-effort writer; a transient-local reader not a volatile one.
    if any(q.reliability == ReliabilityPolicy.BEST_EFFORT for q in publisher_qos):
        reliability = ReliabilityPolicy.BEST_EFFORT
    if any(q.durability != DurabilityPolicy.TRANSIENT_LOCAL for q in publisher_qos) or not publisher_qos:
        durability = DurabilityPolicy.VOLATILE
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=reliability,
                      durability=durability)


class RecorderNode:
    """The recorder: a thin rclpy shell around :class:`IncrementalBagWriter`."""

    def __init__(self) -> None:
        self.node = node = Node("recorder")
        p = declare_params(node, RECORDER_PARAMS)  # raises ConfigError
        p["output"] = p["output"] or time.strftime("bag_%Y%m%d_%H%M%S")
        p["topics"] = list(p["topics"])
        self.params = p
        self.writer = IncrementalBagWriter(p["output"], p["storage"])
        self.writer.set_custom_data("recorder", json.dumps(p))
        self.queue = RecordQueue(p["queue_capacity"])
        self._lock = threading.Lock()  # the bag writer: the writer thread writes, discovery adds topics
        # the stamped streams (events and statuses: two equal ones are two messages)
        self.duplicates = DuplicateFilter(t for t, spec in TOPICS.items()
                                          if spec.qos == "data" and t not in (topics.RIG_EVENTS, topics.DIAGNOSTICS))
        self.published_by: dict[str, dict[str, int]] = {}
        self.rig_config: str | None = None
        self._subscriptions: dict[str, Subscription] = {}
        self._fast: FastSubscriptions | None = None
        self._skipped: set[str] = set()
        self.unrecorded_publishers: list[str] = []
        self._durability: dict[str, object] = {}
        self.last_message_s = time.monotonic()
        self.received = 0
        self.middleware_lost: dict[str, int] = {}  # the readers' "message lost" events (DDS sample lost)
        self._subscribe_known()
        self.discover()
        self._set_priority()
        self.writer_thread = WriterThread(self.queue, self._write, self._flush, p["flush_period_s"],
                                          on_start=_writer_scheduling if p["real_time_priority"] else None)
        self.writer_thread.start()
        node.create_timer(p["discovery_period_s"], self.discover)
        node.get_logger().info(
            f"recording {'all topics' if not p['topics'] else p['topics']} to {p['output']} ({p['storage']})"
        )

    def _write(self, topic: str, data: bytes, stamp_ns: int) -> None:
        with self._lock:
            self.writer.write(topic, data, stamp_ns)

    def _flush(self) -> None:
        with self._lock:
            self.writer.flush()

    def _subscribe_known(self) -> None:
        """The rig's own topics, at once with their documented types and QoS (before any node runs)."""
        wanted = set(self.params["topics"])
        for topic, spec in TOPICS.items():
            if wanted and topic not in wanted:
                continue
            publisher_qos = topics.publisher_qos(topic)
            self.writer.add_topic(topic, spec.msg_type, [_rosbags_qos(publisher_qos)])
            self._subscribe(topic, spec.msg_type, subscription_qos(topic, [publisher_qos]))

    def _subscribe(self, topic: str, msgtype: str, qos) -> None:
        self._durability[topic] = qos.durability
        events = SubscriptionEventCallbacks(message_lost=functools.partial(self._on_lost, topic))
        self._subscriptions[topic] = self.node.create_subscription(
            _message_class(msgtype), topic, functools.partial(self.on_message, topic), qos, raw=True,
            event_callbacks=events)
        try:  # every subscription is taken through one wait set (rebuilt when one is added)
            self._fast = FastSubscriptions(self.node, list(self._subscriptions.values()))
        except (ImportError, AttributeError, TypeError):
            self._fast = None
        self.node.get_logger().info(f"recording {topic} [{msgtype}]")

    def _on_lost(self, topic: str, info) -> None:
        """The middleware gave up on messages of ``topic`` (a writer removed them from its history
        before this reader had them): counted per topic (``middleware_lost`` in the bag) and logged."""
        n = int(info.total_count_change)
        self.middleware_lost[topic] = self.middleware_lost.get(topic, 0) + n
        self.node.get_logger().warning(f"{topic}: {n} message(s) lost in the middleware "
                                       f"({self.middleware_lost[topic]} so far)", throttle_duration_sec=1.0)

    def _set_priority(self) -> None:
        """SCHED_RR for every thread of the process so far (the take thread and the middleware's, one
        level below it; see :mod:`vscl_rig.rig.core.scheduling`)."""
        priority = self.params["real_time_priority"]
        if not priority:
            return
        tids = scheduling.process_threads()
        problem = scheduling.set_real_time(tids, scheduling.thread_levels(tids, threading.get_native_id(), priority))
        if problem:
            self.node.get_logger().warning(f"real_time_priority={priority}: not permitted here ({problem})")

    def spin_once(self, executor, timeout_s: float) -> None:
        """Take every ready message (the hot path), then the timers and graph events."""
        if self._fast is not None:
            self._fast.poll(timeout_s)
            executor.spin_once(timeout_sec=0)
        else:
            executor.spin_once(timeout_sec=timeout_s)

    def discover(self) -> None:
        """Subscribe to every new topic that matches (called periodically)."""
        wanted = set(self.params["topics"])
        for topic, types in self.node.get_topic_names_and_types():
            if topic in self._subscriptions:
                self._check_durability(topic)
                continue
            if topic in self._skipped or topic in EXCLUDED_TOPICS:
                continue
            if wanted and topic not in wanted:
                continue
            msgtype = types[0]
            if not self.writer.has_type(msgtype):
                self._skipped.add(topic)
                self.node.get_logger().warning(f"not recording {topic}: type {msgtype} unknown to rosbags")
                continue
            publishers = [info.qos_profile for info in self.node.get_publishers_info_by_topic(topic)]
            if not publishers:
                continue  # only subscribers so far: wait until a publisher shows its QoS
            with self._lock:
                self.writer.add_topic(topic, msgtype, [_rosbags_qos(q) for q in publishers])
            self._subscribe(topic, msgtype, subscription_qos(topic, publishers))

    def _check_durability(self, topic: str) -> None:
        """A volatile publisher (another program's) on a topic subscribed transient local does not
        match: say so once per publisher, in the log and in the bag (``unrecorded_publishers``)."""
        if self._durability.get(topic) != DurabilityPolicy.TRANSIENT_LOCAL or topic == topics.RIG_CONFIG:
            return
        for info in self.node.get_publishers_info_by_topic(topic):
            if info.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL:
                continue
            key = f"{topic} {info.node_namespace.rstrip('/')}/{info.node_name}"
            if key not in self.unrecorded_publishers:
                self.unrecorded_publishers.append(key)
                self.node.get_logger().warning(
                    f"not recording {topic} from {key.split()[1]}: it publishes volatile, the recorder subscribes "
                    "transient local (the rig's statuses and events published before it matched)")

    def on_message(self, topic: str, data: bytes) -> None:
        now_ns = time.time_ns()
        self.received += 1
        self.last_message_s = time.monotonic()
        if self.duplicates.is_duplicate(topic, data):
            return
        self.queue.put(topic, data, now_ns)
        if topic == topics.DIAGNOSTICS:
            self._store_counts(data)
        elif topic == topics.RIG_CONFIG:
            self._store_config(data)

    def _store_counts(self, data: bytes) -> None:
        """The published counts of each node, from its newest status."""
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.serialization import deserialize_message

        for status in deserialize_message(data, DiagnosticArray).status:
            if status.name.startswith("vscl_rig/"):
                for kv in status.values:
                    if kv.key == "published":
                        self.published_by[status.name] = decode_published(kv.value)

    def _store_config(self, data: bytes) -> None:
        self.rig_config = deserialize_message(data, topics.message_class(topics.RIG_CONFIG)).data

    def accounting(self) -> dict:
        """``message_counts`` of the bag: published (by the nodes) and recorded per topic."""
        published: dict[str, int | None] = dict(merge_published(self.published_by.values()))
        recorded = dict(self.writer.counts)
        for topic in recorded:
            published.setdefault(topic, None)
        table, lost = message_accounting(published, recorded, topics=recorded, received=self.queue.received)
        error = self.writer_thread.error
        return {"topics": table, "lost_messages": lost, "queue_overflow": self.queue.dropped,
                "received": dict(self.queue.received), "unwritten": self.queue.put_count - self.writer_thread.written,
                "writer_error": None if error is None else repr(error),
                "unrecorded_publishers": list(self.unrecorded_publishers),
                "queue_overflow_by_topic": dict(self.queue.overflow),
                "middleware_lost": dict(self.middleware_lost),
                "duplicates_dropped": dict(self.duplicates.dropped), "queue_high_water": self.queue.high_water,
                "writer_batches": self.writer_thread.batches, "writer_max_batch": self.writer_thread.max_batch}

    def close(self) -> None:
        self.writer_thread.stop()
        if self.writer_thread.error is not None:
            self.node.get_logger().error(f"bag writer failed: {self.writer_thread.error!r}")
        if self.rig_config is not None:
            self.writer.set_custom_data("rig_config", self.rig_config)
        counts = self.accounting()
        self.writer.set_custom_data("message_counts", json.dumps(counts, sort_keys=True))
        self.writer.close()
        self.node.get_logger().info(f"bag {self.params['output']} closed: lost {counts['lost_messages']}, "
                                    f"queue overflow {counts['queue_overflow']}; "
                                    + ", ".join(f"{t}: {c['recorded']}/{c['published']}"
                                                for t, c in sorted(counts["topics"].items())))


def _writer_scheduling() -> None:
    """The writer thread of a real-time recorder: SCHED_RR 1, below every rig thread (it never delays
    the take thread or a node) but above the host's ordinary processes, which on a loaded machine would
    otherwise leave it so little CPU that its queue could not be drained before the bag is closed."""
    try:
        os.sched_setscheduler(0, scheduling.REAL_TIME_POLICY, os.sched_param(1))
    except (OSError, AttributeError):
        pass


#: a stopping recorder ends within this long whatever happens (the launcher waits up to 120 s for its
#: drain before it escalates; this bounds it when no launcher is there any more)
EXIT_BOUND_S = 180.0


def _message_class(msgtype: str):
    """``pkg/msg/Name`` -> the generated Python class (rosidl_runtime_py is not on PyPI)."""
    package, _, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{package}.msg"), name)


@dataclass
class _StopRequest:
    """The signals asking the recorder to stop: when the first came (monotonic s) and how many came."""

    requested_s: float | None = None
    count: int = 0


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv if argv is None else argv
    restrict_discovery()
    use_rig_profiles()
    # Own signal handling: a signal asks for a drain, not an immediate shutdown (see module docstring).
    rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    stop = _StopRequest()

    def request_stop(signum, frame):
        stop.count += 1
        if stop.requested_s is None:
            stop.requested_s = time.monotonic()
            scheduling.arm_exit_alarm(EXIT_BOUND_S)

    signal.signal(signal.SIGINT, request_stop)
    signal.signal(signal.SIGTERM, request_stop)
    try:
        recorder = RecorderNode()
    except (VsclError, ParameterException) as exc:
        print(f"vscl-rig-recorder: error: {exc}", file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    executor = SingleThreadedExecutor()
    executor.add_node(recorder.node)
    try:
        while stop.requested_s is None:
            recorder.spin_once(executor, 0.05)
        requested_s = stop.requested_s  # set once, by the first signal
        p = recorder.params
        while stop.count < 2:
            now = time.monotonic()
            quiet = now - max(recorder.last_message_s, requested_s) > p["drain_quiet_s"]
            if quiet or now - requested_s > p["drain_max_s"]:
                break
            recorder.spin_once(executor, 0.02)
    finally:
        recorder.close()
        executor.shutdown()
        recorder.node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
