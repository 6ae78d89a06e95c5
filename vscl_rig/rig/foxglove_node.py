"""Foxglove bridge (``vscl-rig-foxglove``, ``ros2 run vscl_rig foxglove``): every rig topic, live,
over the Foxglove WebSocket protocol, served by the Foxglove SDK (``foxglove-sdk``).

Each topic of :data:`vscl_rig.rig.topics.TOPICS` is a channel with message encoding ``cdr`` and a
``ros2msg`` schema: the full message definition that ``rosbags`` writes into the rig's MCAP bags,
so the Foxglove app (or Lichtblick) decodes the live stream exactly as it decodes a bag. The
payloads are the serialized CDR bytes taken raw from DDS: the same bytes the recorder writes.

Cost to the rig. A ROS topic is subscribed only while a client subscribes to its channel; data
topics through a best-effort reader (it never asks the publisher for a retransmission) taken on
one reused wait set, the other topics with their documented QoS. Each message goes to the SDK's
per-client queue (``message_backlog``: the oldest message is dropped for a slow client), so the
bridge never waits for a client and the rig never waits for the bridge. ``decimation`` forwards
every N-th message of a topic.

Control. With ``allow_control`` the server advertises client publish: a client may advertise a
channel on one of the operator command topics (``/tunnel/airspeed_setpoint``, ``/tunnel/hold``,
``/controller/enable``, ``/tunnel/reset_trip``; CDR or JSON encoding) and publish on it. Every
message is checked (size, schema, decoding, finite values) before it reaches a node; refused ones
are logged. On a non-loopback ``bind`` a client must first set the server parameter
``control_token`` to the token printed at start-up (environment variable ``VSCL_RIG_LIVE_TOKEN``,
else generated); without it the client is read-only.
"""

from __future__ import annotations

import os
import secrets
import threading
import time
from typing import cast

import rclpy
from rclpy.subscription import Subscription

from vscl_rig.errors import ConfigError
from vscl_rig.rig import topics
from vscl_rig.rig.core.live import (
    COMMAND_TOPICS,
    Access,
    AccessDenied,
    Command,
    Decimator,
    DropOldestQueue,
    LiveInputError,
    check_client_channel,
    decode_client_command,
    is_loopback,
    parse_decimation,
)
from vscl_rig.rig.core.params import FOXGLOVE_PARAMS
from vscl_rig.rig.node_common import OK, RigNode, run_node

TOKEN_ENV = "VSCL_RIG_LIVE_TOKEN"
TOKEN_PARAMETER = "control_token"


def ros2msg_schema(msgtype: str) -> str:
    """The ``ros2msg`` definition of a type with its dependencies, as the rig's bags carry it."""
    from vscl_rig.analysis.bagio import typestore

    text, _ = typestore().generate_msgdef(msgtype, ros_version=2)
    return text


def control_token(bind: str, allow_control: bool) -> str:
    """The token commands need: empty on loopback or without controls, else ``$VSCL_RIG_LIVE_TOKEN``
    or a new random one."""
    if not allow_control or is_loopback(bind):
        return ""
    return os.environ.get(TOKEN_ENV) or secrets.token_urlsafe(18)


def _deserialize_cdr(data: bytes, msgtype: str):
    from vscl_rig.analysis.bagio import typestore

    return typestore().deserialize_cdr(data, msgtype)


def command_message(command: Command):
    """The rclpy message of a validated command."""
    from std_msgs.msg import Bool, Empty, Float64

    msgtype = COMMAND_TOPICS[command.topic]
    if msgtype == "std_msgs/msg/Float64":
        return Float64(data=cast(float, command.value))  # a Float64 command's value is a checked float
    if msgtype == "std_msgs/msg/Bool":
        return Bool(data=bool(command.value))
    return Empty()


def create_command_publishers(node) -> dict:
    """A publisher per operator command topic (documented type, command QoS)."""
    from vscl_rig.rig.topics import TOPICS

    pubs = {}
    for topic, msgtype in COMMAND_TOPICS.items():
        if topic in TOPICS:
            pubs[topic] = topics.create_publisher(node, topic)
        else:  # a command topic of a node not in this build: same type and QoS as documented
            package, _, name = msgtype.split("/")
            import importlib

            cls = getattr(importlib.import_module(f"{package}.msg"), name)
            pubs[topic] = node.create_publisher(cls, topic, topics.qos_profile("command"))
    return pubs


class _Listener:
    """Foxglove SDK server callbacks (run on the SDK's threads: they only record and queue)."""

    def __init__(self, bridge: FoxgloveNode):
        self.bridge = bridge
        self.lock = threading.Lock()
        self.subscribers: dict[str, set[int]] = {}
        self.client_channels: dict[tuple[int, int], tuple[str, str]] = {}
        self.client_tokens: dict[int, str] = {}

    def on_subscribe(self, client, channel) -> None:
        with self.lock:
            self.subscribers.setdefault(channel.topic, set()).add(client.id)
        self.bridge.subscriptions_changed.set()
        if channel.topic == topics.RIG_CONFIG:
            self.bridge.resend_config.set()

    def on_unsubscribe(self, client, channel) -> None:
        with self.lock:
            self.subscribers.get(channel.topic, set()).discard(client.id)
        self.bridge.subscriptions_changed.set()

    def wanted(self) -> set[str]:
        with self.lock:
            return {t for t, ids in self.subscribers.items() if ids}

    def on_client_advertise(self, client, channel) -> None:
        try:
            check_client_channel(channel.topic, channel.encoding, channel.schema_name)
        except LiveInputError as exc:
            self.bridge.refuse_client(f"client {client.id}: {exc}")
            return
        with self.lock:
            self.client_channels[(client.id, channel.id)] = (channel.topic, channel.encoding)

    def on_client_unadvertise(self, client, client_channel_id: int) -> None:
        with self.lock:
            self.client_channels.pop((client.id, client_channel_id), None)

    def on_message_data(self, client, client_channel_id: int, data: bytes) -> None:
        with self.lock:
            channel = self.client_channels.get((client.id, client_channel_id))
            token = self.client_tokens.get(client.id)
        if channel is None:
            self.bridge.refuse_client(f"client {client.id}: message on channel {client_channel_id} refused "
                               "(not an accepted command channel)")
            return
        try:
            self.bridge.access.check(token)
            command = decode_client_command(channel[0], channel[1], data, _deserialize_cdr)
        except (AccessDenied, LiveInputError) as exc:
            self.bridge.refuse_client(f"client {client.id}: {exc}")
            return
        self.bridge.commands.put(command)

    def on_get_parameters(self, client, param_names, request_id=None):
        return []

    def on_set_parameters(self, client, parameters, request_id=None):
        from foxglove.websocket import Parameter

        out = []
        for p in parameters:
            if p.name != TOKEN_PARAMETER:
                continue
            value = p.get_value()
            value = value if isinstance(value, str) else ""
            ok = self.bridge.access.may_control(value)
            with self.lock:
                self.client_tokens[client.id] = value
            if not ok:
                self.bridge.refuse_client(f"client {client.id}: control token refused")
            out.append(Parameter(TOKEN_PARAMETER, value="accepted" if ok else "refused"))
        return out


class FoxgloveNode(RigNode):
    def __init__(self):
        super().__init__("foxglove", FOXGLOVE_PARAMS)
        import foxglove
        from foxglove import Channel, Schema
        from foxglove.websocket import Capability

        p = self.params
        self.decimation = parse_decimation(p["decimation"], topics.TOPICS, "parameter foxglove.decimation")
        self.access = Access(p["allow_control"], control_token(p["bind"], p["allow_control"]))
        self.commands = DropOldestQueue(64)
        self.subscriptions_changed = threading.Event()
        self.resend_config = threading.Event()
        self.refused = 0
        self.forwarded = 0
        self._config_bytes: bytes | None = None
        self.channels = {}
        for name, topic in topics.TOPICS.items():
            schema = Schema(name=topic.msg_type, encoding="ros2msg", data=ros2msg_schema(topic.msg_type).encode())
            self.channels[name] = Channel(name, message_encoding="cdr", schema=schema)
        self.listener = _Listener(self)
        capabilities = [Capability.ClientPublish, Capability.Parameters] if p["allow_control"] else []
        try:
            self.server = foxglove.start_server(
                name="vscl_rig", host=p["bind"], port=p["port"], capabilities=capabilities,
                # the SDK's ServerListener protocol lists every callback; it calls those the listener defines
                server_listener=self.listener,  # type: ignore[arg-type]
                supported_encodings=["cdr", "json"],
                message_backlog_size=p["message_backlog"])
        except Exception as exc:  # the SDK raises its own error for a port in use
            raise ConfigError(f"parameter foxglove.port={p['port']}: cannot serve on {p['bind']} ({exc})") from None
        self.command_pubs = create_command_publishers(self) if p["allow_control"] else {}
        self.diagnostics_pub = topics.create_publisher(self, topics.DIAGNOSTICS)
        self.ros_subscriptions: dict[str, Subscription] = {}
        host = f"[{p['bind']}]" if ":" in p["bind"] else p["bind"]
        self.url = f"ws://{host}:{self.server.port}"
        print(f"foxglove: serving {len(self.channels)} topics at {self.url}"
              + (" (client publish allowed)" if p["allow_control"] else " (read-only)"), flush=True)
        if self.access.token:
            print(f"foxglove: control token {self.access.token} (set the server parameter "
                  f"{TOKEN_PARAMETER} to it before publishing)", flush=True)

    def refuse_client(self, text: str) -> None:
        """A client's message or channel refused (not a ROS topic's: no rig event); warned, counted."""
        self.refused += 1
        self.get_logger().warning(f"refused: {text}", throttle_duration_sec=0.5)

    # ------------------------------------------------------------------ ROS side
    def _forwarder(self, name: str):
        channel = self.channels[name]
        decimator = Decimator(self.decimation.get(name, self.params["default_decimation"]))
        latched = topics.TOPICS[name].qos == "latched"

        def forward(data: bytes) -> None:
            if latched:
                self._config_bytes = bytes(data)
            if decimator.keep():
                channel.log(bytes(data), log_time=time.time_ns())
                self.forwarded += 1

        return forward

    def _subscribe(self, name: str):
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

        topic = topics.TOPICS[name]
        if topic.qos == "data":  # never makes the publisher retransmit for the bridge
            qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=topics.DATA_DEPTH,
                             reliability=ReliabilityPolicy.BEST_EFFORT)
        else:
            qos = topics.qos_profile(topic.qos)
        return self.create_subscription(topics.message_class(name), name, self._forwarder(name), qos, raw=True)

    def reconcile(self) -> None:
        """Subscribe to the topics clients subscribe to, and only those."""
        self.subscriptions_changed.clear()
        wanted = self.listener.wanted() & set(self.channels)
        data_now = {n for n in self.ros_subscriptions if topics.TOPICS[n].qos == "data"}
        data_wanted = {n for n in wanted if topics.TOPICS[n].qos == "data"}
        for name in list(self.ros_subscriptions):
            if name not in wanted and topics.TOPICS[name].qos != "data":
                self.destroy_subscription(self.ros_subscriptions.pop(name))
        for name in wanted - set(self.ros_subscriptions):
            if topics.TOPICS[name].qos != "data":
                self.ros_subscriptions[name] = self._subscribe(name)
        if data_now != data_wanted:
            if self._fast is not None:
                self._fast.detached = []  # destroyed here, with their event handlers, by the node
                self._fast = None
            for name in data_now:
                sub = self.ros_subscriptions.pop(name)
                if sub not in self._subscriptions:
                    self._subscriptions.append(sub)  # taken out by FastSubscriptions
                self.destroy_subscription(sub)
            fast = []
            for name in sorted(data_wanted):
                self.ros_subscriptions[name] = self._subscribe(name)
                fast.append(self.ros_subscriptions[name])
            if fast:
                self.use_fast_subscriptions(fast)
        self.get_logger().info(f"forwarding {sorted(self.ros_subscriptions) or 'nothing (no client subscribed)'}")

    def run(self) -> None:
        next_diag = time.perf_counter()
        while rclpy.ok():
            if self.subscriptions_changed.is_set():
                self.reconcile()
            self.spin_all(0.02)
            if self.resend_config.is_set():
                self.resend_config.clear()
                if self._config_bytes is not None:
                    self.channels[topics.RIG_CONFIG].log(self._config_bytes, log_time=time.time_ns())
            for command in self.commands.drain():
                self.command_pubs[command.topic].publish(command_message(command))
                self.get_logger().info(f"client command: {command.topic} {command.value!r}")
            now = time.perf_counter()
            if now >= next_diag:
                next_diag = now + self.params["diagnostics_period_s"]
                self.publish_status(OK, f"serving {self.url}", {
                    "url": self.url, "forwarding": ",".join(sorted(self.ros_subscriptions)),
                    "messages_forwarded": self.forwarded, "client_messages_refused": self.refused,
                    "commands_dropped": self.commands.dropped, "allow_control": self.params["allow_control"]}, 0)

    def close(self) -> None:
        try:
            self.server.stop()
        except Exception:  # noqa: BLE001 - shutting down anyway
            pass
        super().close()


def main(args: list[str] | None = None) -> int:
    return run_node(FoxgloveNode, "vscl-rig-foxglove", args)


if __name__ == "__main__":
    raise SystemExit(main())
