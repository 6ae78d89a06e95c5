"""An independent client of the Foxglove WebSocket protocol (the published spec, foxglove/ws-protocol),
written with the ``websockets`` library: no Foxglove SDK code.

Server -> client: JSON text messages (``serverInfo``, ``advertise``, ``unadvertise``, ``status``,
``parameterValues``) and binary messages whose first byte is the opcode; opcode 1 is a message
data frame ``[1][subscription id u32 LE][log time ns u64 LE][payload]``. Client -> server: JSON
``subscribe`` / ``unsubscribe`` / ``advertise`` / ``setParameters`` and binary client message data
``[1][client channel id u32 LE][payload]``. Payloads are decoded with the advertised ``ros2msg``
schema by ``mcap_ros2`` (the MCAP project's ROS 2 decoder), not by the rig's own code.
"""

from __future__ import annotations

import asyncio
import json
import struct
import time

from websockets.asyncio.client import connect as ws_connect
from websockets.exceptions import ConnectionClosed, InvalidHandshake
from websockets.typing import Subprotocol

SUBPROTOCOLS = [Subprotocol("foxglove.sdk.v1"), Subprotocol("foxglove.websocket.v1")]


class FoxgloveClient:
    def __init__(self, ws):
        self.ws = ws
        self.server_info: dict | None = None
        self.channels: dict[int, dict] = {}  # channel id -> advertised channel
        self.subscriptions: dict[int, int] = {}  # subscription id -> channel id
        self.messages: dict[str, list[tuple[int, bytes]]] = {}
        self.text_messages: list[dict] = []
        self._decoders: dict[int, object] = {}
        self.closed = False

    @classmethod
    async def connect(cls, url: str, timeout_s: float = 30.0) -> FoxgloveClient:
        end = time.monotonic() + timeout_s
        while True:
            try:
                ws = await ws_connect(url, subprotocols=SUBPROTOCOLS, max_size=2**24, open_timeout=5)
                return cls(ws)
            except (OSError, InvalidHandshake):
                if time.monotonic() > end:
                    raise
                await asyncio.sleep(0.2)

    def channel_by_topic(self, topic: str) -> dict | None:
        return next((c for c in self.channels.values() if c["topic"] == topic), None)

    def decoder(self, channel_id: int):
        if channel_id not in self._decoders:
            from mcap_ros2._dynamic import generate_dynamic

            ch = self.channels[channel_id]
            assert ch["encoding"] == "cdr" and ch["schemaEncoding"] == "ros2msg", ch
            self._decoders[channel_id] = generate_dynamic(ch["schemaName"], ch["schema"])[ch["schemaName"]]
        return self._decoders[channel_id]

    def handle(self, raw) -> None:
        if isinstance(raw, str):
            msg = json.loads(raw)
            self.text_messages.append(msg)
            op = msg.get("op")
            if op == "serverInfo":
                self.server_info = msg
            elif op == "advertise":
                for ch in msg["channels"]:
                    self.channels[ch["id"]] = ch
            elif op == "unadvertise":
                for cid in msg["channelIds"]:
                    self.channels.pop(cid, None)
            return
        if raw[0] == 1:
            sub_id, log_time = struct.unpack_from("<IQ", raw, 1)
            channel = self.channels[self.subscriptions[sub_id]]
            self.messages.setdefault(channel["topic"], []).append((log_time, bytes(raw[13:])))

    async def pump(self, duration_s: float, until=None) -> None:
        """Receive for ``duration_s`` (or until ``until()``, or until the server closes)."""
        end = time.monotonic() + duration_s
        while time.monotonic() < end and not (until and until()) and not self.closed:
            try:
                raw = await asyncio.wait_for(self.ws.recv(), timeout=max(0.01, min(0.2, end - time.monotonic())))
            except TimeoutError:
                continue
            except ConnectionClosed:
                self.closed = True
                return
            self.handle(raw)

    async def subscribe(self, topics: list[str]) -> None:
        subs = []
        for topic in topics:
            ch = self.channel_by_topic(topic)
            assert ch is not None, f"{topic} not advertised: {[c['topic'] for c in self.channels.values()]}"
            sub_id = len(self.subscriptions) + 1
            self.subscriptions[sub_id] = ch["id"]
            subs.append({"id": sub_id, "channelId": ch["id"]})
        await self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))

    async def advertise(self, channel_id: int, topic: str, encoding: str, schema_name: str) -> None:
        await self.ws.send(json.dumps({"op": "advertise", "channels": [
            {"id": channel_id, "topic": topic, "encoding": encoding, "schemaName": schema_name}]}))

    async def publish(self, channel_id: int, payload: bytes) -> None:
        await self.ws.send(b"\x01" + struct.pack("<I", channel_id) + payload)

    async def set_parameter(self, name: str, value) -> None:
        await self.ws.send(json.dumps({"op": "setParameters", "parameters": [{"name": name, "value": value}],
                                       "id": "set1"}))

    def decoded(self, topic: str) -> list:
        ch = self.channel_by_topic(topic)
        assert ch is not None, f"{topic} not advertised: {[c['topic'] for c in self.channels.values()]}"
        dec = self.decoder(ch["id"])
        return [dec(payload) for _, payload in self.messages.get(topic, [])]

    async def close(self) -> None:
        await self.ws.close()


def cdr_float64(value: float) -> bytes:
    """``std_msgs/Float64`` in CDR (little-endian CDR header, then the double: offset 0 of the payload is aligned)."""
    return b"\x00\x01\x00\x00" + struct.pack("<d", value)


def cdr_bool(value: bool) -> bytes:
    return b"\x00\x01\x00\x00" + bytes([1 if value else 0])
