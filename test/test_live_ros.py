"""The live view with real processes: the Foxglove bridge seen by an independent protocol client
(test/foxglove_client.py: the ``websockets`` library speaking the published protocol, payloads decoded
by ``mcap_ros2`` with the advertised schemas), and the console's server. Each test has its own
ROS_DOMAIN_ID and tears its processes down. Timing is measured by scripts/bench_live.py, not here."""

from __future__ import annotations

import asyncio
import json
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from foxglove_client import FoxgloveClient, cdr_float64
from rig_fixtures import REPO, Probe, stop_process, write_profile
from websockets.asyncio.client import connect as ws_connect
from websockets.exceptions import ConnectionClosed, InvalidStatus
from websockets.typing import Origin

pytestmark = pytest.mark.ros
VSCL_RIG = [sys.executable, "-m", "vscl_rig.cli"]
BIN = Path(sys.executable).parent


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _stamp_ns(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


@pytest.mark.timeout(1500)  # a lockstep run on a loaded 2-core machine: 0.1-2.5 x real time
def test_foxglove_client_gets_what_the_bag_records_lockstep(rig_model, domain, tmp_path):
    """`vscl-rig up --lockstep --record BAG --foxglove PORT`: a client subscribed to the tip displacement
    and the airspeed gets, for every message, the bag's bytes and values at the same stamp."""
    from mcap.reader import make_reader

    from vscl_rig.analysis.bagio import read_bag

    model_path, _ = rig_model
    port = free_port()
    profile = write_profile(tmp_path / "hold.yaml", 180.0, [{"hold": {"duration_s": 5.0}}])
    bag = tmp_path / "bag"
    up = subprocess.Popen([*VSCL_RIG, "up", "--model", str(model_path), "--lockstep", "--record", str(bag),
                           "--profile", str(profile), "--foxglove", str(port), "--json", "--quiet", "--timeout", "1200",
                           "--log-dir", str(tmp_path / "logs")], cwd=REPO, stdout=subprocess.PIPE,
                          stderr=subprocess.PIPE, text=True)
    wanted = ["/plant/tip_displacement", "/tunnel/airspeed"]
    try:
        async def watch():
            client = await FoxgloveClient.connect(f"ws://127.0.0.1:{port}", timeout_s=120)
            await client.pump(30, until=lambda: all(client.channel_by_topic(t) for t in wanted))
            assert client.ws.subprotocol in ("foxglove.sdk.v1", "foxglove.websocket.v1")
            await client.subscribe(wanted)
            end = time.monotonic() + 1300
            while up.poll() is None and time.monotonic() < end and not client.closed:
                await client.pump(0.5)
            await client.pump(1.0)
            await client.ws.close()
            return client

        client = asyncio.run(watch())
        out, err = up.communicate(timeout=60)
    finally:
        stop_process(up)
    assert up.returncode == 0, err[-3000:]
    result = json.loads(out)
    assert result["foxglove_url"] == f"ws://127.0.0.1:{port}"
    assert result["console_url"] is None
    # lockstep: the recorder loses nothing, also with the bridge subscribed before the start (the nodes'
    # start gate waits for the recorder by name; by count alone the bridge could stand in for it)
    assert result["lost_messages"] == 0, result.get("topics")

    recorded = read_bag(bag)
    with open(next(bag.glob("*.mcap")), "rb") as f:
        summary = make_reader(f).get_summary()
        assert summary is not None, "the bag's MCAP file has no summary section"
        bag_schemas = {s.name: s.data.decode() for s in summary.schemas.values()}
    rows = []
    for topic in wanted:
        channel = client.channel_by_topic(topic)
        assert channel["schema"] == bag_schemas[channel["schemaName"]], f"{topic}: schema differs from the bag's"
        by_stamp: dict[int, list[bytes]] = {}
        for (_, data), (_, msg) in zip(recorded.raw[topic], recorded.messages(topic), strict=True):
            by_stamp.setdefault(_stamp_ns(msg), []).append(bytes(data))
        decoded = client.decoded(topic)
        payloads = [p for _, p in client.messages.get(topic, [])]
        # a message the recorder lost (it is a subscriber like the bridge; on an overloaded machine
        # its queue can overflow) is counted, not compared; every message both have must be identical
        matched = not_in_bag = 0
        value = (lambda m: m.point.z) if topic == "/plant/tip_displacement" else (lambda m: m.vector.x)
        bag_values = {_stamp_ns(m): value(m) for _, m in recorded.messages(topic)}
        for msg, payload in zip(decoded, payloads, strict=True):
            stamp = _stamp_ns(msg)
            if stamp not in by_stamp:
                not_in_bag += 1
                continue
            assert payload in by_stamp[stamp], f"{topic}: bytes at stamp {stamp} differ from the bag's"
            assert value(msg) == bag_values[stamp]  # the decoded value, exactly
            matched += 1
        rows.append((topic, len(recorded.raw[topic]), len(payloads), matched, not_in_bag))
        assert matched >= 500, f"{topic}: only {matched} messages both through the bridge and in the bag"
        assert matched >= 0.9 * len(payloads), f"{topic}: {not_in_bag} of {len(payloads)} bridged, not in the bag"
    print("\n| topic | in the bag | through the bridge | both, identical | bridged, not in the bag |\n"
          "|---|---|---|---|---|")
    for row in rows:
        print("| " + " | ".join(str(c) for c in row) + " |")


def test_foxglove_client_publish_is_guarded(domain, tmp_path):
    """Read-only by default; with allow_control on a non-loopback bind a client needs the token; malformed,
    oversized and off-list messages are refused and logged and reach no node."""
    port = free_port()
    env = dict(os.environ, VSCL_RIG_LIVE_TOKEN="tok-123")
    log = open(tmp_path / "foxglove.log", "w")  # noqa: SIM115
    bridge = subprocess.Popen([str(BIN / "vscl-rig-foxglove"), "--ros-args", "-p", f"port:={port}",
                               "-p", "allow_control:=true", "-p", "bind:=0.0.0.0"], stdout=log,
                              stderr=subprocess.STDOUT, env=env)
    ro_port = free_port()
    readonly = subprocess.Popen([str(BIN / "vscl-rig-foxglove"), "--ros-args", "-p", f"port:={ro_port}",
                                 "-r", "__node:=foxglove_ro"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    probe = None
    try:
        probe = Probe(domain, ["/tunnel/airspeed_setpoint", "/controller/enable"])
        # the bridge publishes each accepted command once (volatile): the probe must have discovered its
        # command publishers first (a loaded machine's discovery takes seconds; the full suite once lost
        # both messages here)
        assert probe.wait_for(lambda: all(probe.node.count_publishers(t) > 0 for t in
                                          ("/tunnel/airspeed_setpoint", "/controller/enable")), 60,
                              {"bridge": bridge}), "the bridge's command publishers were not discovered"
        probe.spin(1.0)

        async def session():
            ro = await FoxgloveClient.connect(f"ws://127.0.0.1:{ro_port}", timeout_s=60)
            await ro.pump(2, until=lambda: ro.server_info is not None)
            await ro.ws.close()
            c = await FoxgloveClient.connect(f"ws://127.0.0.1:{port}", timeout_s=60)
            await c.pump(3, until=lambda: c.server_info is not None)
            await c.advertise(1, "/tunnel/airspeed_setpoint", "cdr", "std_msgs/msg/Float64")
            await c.advertise(2, "/plant/state", "cdr", "sensor_msgs/msg/JointState")  # not a command topic
            await c.advertise(3, "/controller/enable", "json", "std_msgs/msg/Bool")
            await c.pump(0.5)
            await c.publish(1, cdr_float64(170.0))  # no token yet: refused
            await c.set_parameter("control_token", "wrong")
            await c.pump(0.5)
            await c.publish(1, cdr_float64(170.5))  # wrong token: refused
            await c.set_parameter("control_token", "tok-123")
            await c.pump(0.5)
            await c.publish(1, b"\x00\x01\x00\x00\x01")  # malformed CDR
            await c.publish(1, cdr_float64(float("nan")))  # not finite
            await c.publish(1, b"\x00\x01\x00\x00" + b"\x00" * 8000)  # oversized
            await c.publish(2, b"\x00\x01\x00\x00")  # on a refused channel
            await c.publish(3, b'{"data": "yes"}')  # wrong type
            await c.publish(1, cdr_float64(171.25))  # accepted
            await c.publish(3, b'{"data": false}')  # accepted
            await c.pump(1.0)
            await c.ws.close()
            return ro, c

        ro, c = asyncio.run(session())
        assert "clientPublish" not in ro.server_info["capabilities"]
        assert "clientPublish" in c.server_info["capabilities"]
        probe.wait_for(lambda: probe.messages["/tunnel/airspeed_setpoint"] and probe.messages["/controller/enable"],
                       10.0, {"bridge": bridge})
        probe.spin(1.0)
    finally:
        if probe is not None:
            probe.close()
        stop_process(bridge)
        stop_process(readonly)
        log.close()
    assert [m.data for m in probe.messages["/tunnel/airspeed_setpoint"]] == [171.25]
    assert [m.data for m in probe.messages["/controller/enable"]] == [False]
    text = (tmp_path / "foxglove.log").read_text()
    assert "control token tok-123" in text
    assert text.count("refused:") >= 3, text  # (throttled: at most one line per 0.5 s)


def _console(port, model_path, extra=(), env=None, log=None):
    return subprocess.Popen([str(BIN / "vscl-rig-console"), "--ros-args", "-p", f"port:={port}",
                             "-p", f"model_file:={model_path}", *extra], stdout=log or subprocess.DEVNULL,
                            stderr=subprocess.STDOUT, env=env)


async def _wait_http(port: int, timeout_s: float = 60.0) -> None:
    end = time.monotonic() + timeout_s
    while True:
        try:
            _, writer = await asyncio.open_connection("127.0.0.1", port)
            writer.close()
            return
        except OSError:
            if time.monotonic() > end:
                raise
            await asyncio.sleep(0.2)


def test_console_server_files_origin_validation_and_token(rig_model, domain, tmp_path):
    import urllib.error
    import urllib.request

    model_path, model = rig_model
    port = free_port()
    env = dict(os.environ, VSCL_RIG_LIVE_TOKEN="page-tok")
    log = open(tmp_path / "console.log", "w")  # noqa: SIM115
    console = _console(port, model_path, ["-p", "bind:=0.0.0.0"], env=env, log=log)
    base = f"http://127.0.0.1:{port}"
    probe = None
    try:
        probe = Probe(domain, ["/tunnel/airspeed_setpoint", "/controller/enable"])
        asyncio.run(_wait_http(port))
        # the console publishes each command once (volatile): the probe must have discovered its publishers
        # first (on a loaded machine discovery takes seconds)
        assert probe.wait_for(lambda: all(probe.node.count_publishers(t) > 0 for t in
                                          ("/tunnel/airspeed_setpoint", "/controller/enable")), 60,
                              {"console": console}), "the console's command publishers were not discovered"
        probe.spin(1.0)
        with urllib.request.urlopen(base + "/") as r:
            page = r.read().decode()
            assert r.headers["Content-Type"].startswith("text/html")
            assert "default-src 'self'" in r.headers["Content-Security-Policy"]
        assert "vendor/uPlot.iife.min.js" in page and "http" not in page.replace("http-equiv", "")
        with urllib.request.urlopen(base + "/vendor/uPlot.iife.min.js") as r:
            assert len(r.read()) > 40000
        for path in ("/../setup.py", "/console_node.py", "/vendor/../../foxglove_node.py"):
            with pytest.raises(urllib.error.HTTPError) as info:
                urllib.request.urlopen(base + path)
            assert info.value.code == 404

        async def session():
            with pytest.raises(InvalidStatus):  # another site's page
                await ws_connect(f"ws://127.0.0.1:{port}/ws", origin=Origin("http://evil.example"))
            async with ws_connect(f"ws://127.0.0.1:{port}/ws") as ws:  # no token: read-only
                hello = json.loads(await ws.recv())
                assert hello["type"] == "hello" and hello["controls"] is False
                assert hello["model"]["flutter_speed_m_s"] == pytest.approx(model.flutter_speed_m_s)
                assert len(hello["model"]["pk_curves"]) == model.n_modes
                await ws.send(json.dumps({"type": "command", "command": "setpoint", "value": 150.0}))
                ack = await _ack(ws)
                assert ack["ok"] is False and "token" in ack["error"]
            async with ws_connect(f"ws://127.0.0.1:{port}/ws?token=page-tok") as ws:
                hello = json.loads(await ws.recv())
                assert hello["controls"] is True
                for bad in ("{", json.dumps({"type": "command", "command": "setpoint", "value": "x"}),
                            json.dumps({"type": "command", "command": "rm -rf"})):
                    await ws.send(bad)
                    assert (await _ack(ws))["ok"] is False
                vmax = model.closed_loop_verified_max_m_s
                await ws.send(json.dumps({"type": "command", "command": "setpoint", "value": vmax + 10}))
                ack = await _ack(ws)
                assert ack["ok"] is False and ack["needs_confirmation"] is True
                await ws.send(json.dumps({"type": "command", "command": "setpoint", "value": 155.5}))
                assert (await _ack(ws))["ok"] is True
                await ws.send(json.dumps({"type": "command", "command": "controller_enable", "value": False}))
                assert (await _ack(ws))["ok"] is True
                await ws.send("x" * 10000)  # oversized: the server closes this connection
                with pytest.raises(ConnectionClosed) as info:
                    for _ in range(100):
                        await ws.recv()
                assert info.value.rcvd is not None, "closed without a close frame"
                assert info.value.rcvd.code == 1009
            # a page that never reads: the server drops its oldest updates, others still get theirs
            slow = await ws_connect(f"ws://127.0.0.1:{port}/ws", max_queue=1)
            async with ws_connect(f"ws://127.0.0.1:{port}/ws") as ws:
                for _ in range(40):  # 2 s of updates at 20 per second
                    assert json.loads(await ws.recv())["type"] in ("hello", "frame")
            await slow.close()

        asyncio.run(session())
        probe.wait_for(lambda: probe.messages["/tunnel/airspeed_setpoint"] and probe.messages["/controller/enable"],
                       10.0, {"console": console})
        probe.spin(0.5)
        assert console.poll() is None
    finally:
        if probe is not None:
            probe.close()
        stop_process(console)
        log.close()
    assert [m.data for m in probe.messages["/tunnel/airspeed_setpoint"]] == [155.5]
    assert [m.data for m in probe.messages["/controller/enable"]] == [False]
    text = (tmp_path / "console.log").read_text()
    assert "control token page-tok" in text and "refused:" in text


async def _ack(ws) -> dict:
    while True:
        msg = json.loads(await ws.recv())
        if msg["type"] == "ack":
            return msg


def test_bad_live_arguments_are_one_line_errors(rig_model, domain, tmp_path):
    model_path, _ = rig_model
    for args, word in ((["--foxglove", "70000"], "--foxglove"), (["--console", "x"], "--console"),
                       (["--console", "0", "--bind", "not-an-address"], "--bind")):
        r = subprocess.run([*VSCL_RIG, "up", "--model", str(model_path), *args, "--quiet"], cwd=REPO,
                           capture_output=True, text=True, timeout=120)
        assert r.returncode == 2, r.stderr
        assert word in r.stderr and "Traceback" not in r.stderr
    r = subprocess.run([str(BIN / "vscl-rig-foxglove"), "--ros-args", "-p", "decimation:=/plant/state=0"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "decimation" in r.stderr and "Traceback" not in r.stderr
