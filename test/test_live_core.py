"""The live view's ROS-free rules (vscl_rig/rig/core/live.py): bounded hand-offs, decimation, access,
validation of every client message, the console's view of the rig, and the shipped Foxglove layout."""

from __future__ import annotations

import json
import math
import re
import threading
from pathlib import Path

import pytest

from vscl_rig.rig.core import live
from vscl_rig.rig.topics import TOPICS

REPO = Path(__file__).resolve().parents[1]


def test_drop_oldest_queue_never_blocks_and_keeps_the_newest():
    q = live.DropOldestQueue(3)
    for i in range(10):
        q.put(i)
    assert q.drain() == [7, 8, 9]
    assert q.dropped == 7
    assert q.drain() == []
    # producers on several threads: bounded, nothing blocks
    def produce() -> None:
        for j in range(10000):
            q.put(j)

    threads = [threading.Thread(target=produce) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(10)
    assert len(q.drain()) == 3


def test_decimator_and_decimation_spec():
    d = live.Decimator(3)
    assert [d.keep() for _ in range(7)] == [True, False, False, True, False, False, True]
    spec = live.parse_decimation("/plant/state=10, /sensor/voltage=2", TOPICS)
    assert spec == {"/plant/state": 10, "/sensor/voltage": 2}
    assert live.parse_decimation("", TOPICS) == {}
    for bad, word in (("/plant/state", "TOPIC=N"), ("/nope=2", "unknown topic"), ("/plant/state=0", ">= 1"),
                      ("/plant/state=x", ">= 1")):
        with pytest.raises(live.LiveInputError, match=word):
            live.parse_decimation(bad, TOPICS)


def test_access_and_loopback():
    assert live.is_loopback("127.0.0.1") and live.is_loopback("::1") and live.is_loopback("localhost")
    assert not live.is_loopback("0.0.0.0") and not live.is_loopback("192.0.2.7")
    open_ = live.Access(True)
    open_.check(None)
    with pytest.raises(live.AccessDenied, match="disabled"):
        live.Access(False).check("anything")
    guarded = live.Access(True, token="s3cret")
    for wrong in (None, "", "s3cre", "s3cret2", 5):
        assert not guarded.may_control(wrong)
    assert guarded.may_control("s3cret")


def test_console_commands_are_parsed_or_refused_with_the_field():
    cmd, token, confirmed = live.parse_console_command(
        json.dumps({"type": "command", "command": "setpoint", "value": 190, "token": "t"}))
    assert cmd == live.Command("/tunnel/airspeed_setpoint", 190.0) and token == "t" and confirmed is False
    assert live.parse_console_command('{"type":"command","command":"hold","value":true}')[0] == \
        live.Command("/tunnel/hold", True)
    assert live.parse_console_command('{"type":"command","command":"reset_trip"}')[0] == \
        live.Command("/tunnel/reset_trip", None)
    assert live.parse_console_command(
        '{"type":"command","command":"controller_enable","value":false,"confirmed":true}')[0:3:2] == \
        (live.Command("/controller/enable", False), True)
    bad = [
        ("x" * (live.MAX_CLIENT_MESSAGE_BYTES + 1), "bytes refused"),
        ("not json", "not JSON"),
        ("[1, 2]", "JSON object"),
        ('{"type":"command","command":"launch"}', "command='launch'"),
        ('{"type":"subscribe"}', "type='subscribe'"),
        ('{"type":"command","command":"setpoint","value":"fast"}', "must be a number"),
        ('{"type":"command","command":"setpoint","value":NaN}', "finite"),
        ('{"type":"command","command":"setpoint","value":-5}', "finite airspeed >= 0"),
        ('{"type":"command","command":"setpoint","value":true}', "must be a number"),
        ('{"type":"command","command":"hold","value":1}', "true or false"),
        ('{"type":"command","command":"reset_trip","value":1}', "takes no value"),
        ('{"type":"command","command":"hold","value":true,"extra":1}', "unknown"),
        ('{"type":"command","command":"hold","value":true,"confirmed":"yes"}', "confirmed"),
    ]
    for text, word in bad:
        with pytest.raises(live.LiveInputError, match=re.escape(word)):
            live.parse_console_command(text)


def test_confirmation_above_the_verified_range():
    sp = live.Command("/tunnel/airspeed_setpoint", 250.0)
    hold = live.Command("/tunnel/hold", True)
    assert live.needs_confirmation(sp, 200.0, 240.0)  # the set-point would leave the range
    assert not live.needs_confirmation(live.Command("/tunnel/airspeed_setpoint", 230.0), 200.0, 240.0)
    assert live.needs_confirmation(hold, 241.0, 240.0)  # every control while above it
    assert not live.needs_confirmation(hold, 239.0, 240.0)
    assert not live.needs_confirmation(sp, 260.0, None)  # a model without a verified range


def test_client_channels_and_messages_foxglove():
    from vscl_rig.analysis.bagio import typestore

    store = typestore()

    def deserialize(data, msgtype):
        return store.deserialize_cdr(data, msgtype)

    def cdr(msgtype, **fields):
        cls = store.types[msgtype]
        return bytes(store.serialize_cdr(cls(**fields), msgtype))

    assert live.check_client_channel("/tunnel/airspeed_setpoint", "cdr", "std_msgs/msg/Float64") == \
        "std_msgs/msg/Float64"
    assert live.check_client_channel("/controller/enable", "json", "std_msgs/Bool") == "std_msgs/msg/Bool"
    for args, word in ((("/plant/state", "cdr", "sensor_msgs/msg/JointState"), "may publish only"),
                       (("/tunnel/airspeed_setpoint", "cdr", "std_msgs/msg/String"), "schema"),
                       (("/tunnel/airspeed_setpoint", "protobuf", "std_msgs/msg/Float64"), "encoding")):
        with pytest.raises(live.LiveInputError, match=word):
            live.check_client_channel(*args)
    sp = cdr("std_msgs/msg/Float64", data=185.5)
    assert live.decode_client_command("/tunnel/airspeed_setpoint", "cdr", sp, deserialize).value == 185.5
    on = cdr("std_msgs/msg/Bool", data=True)
    assert live.decode_client_command("/controller/enable", "cdr", on, deserialize).value is True
    assert live.decode_client_command("/tunnel/hold", "json", b'{"data": false}', deserialize).value is False
    assert live.decode_client_command("/tunnel/reset_trip", "json", b"{}", deserialize).value is None
    bad = [("/tunnel/airspeed_setpoint", "cdr", b"\x00\x01\x00\x00\x01", "malformed"),
           ("/tunnel/airspeed_setpoint", "cdr", b"garbage!", "malformed"),
           ("/tunnel/airspeed_setpoint", "cdr", cdr("std_msgs/msg/Float64", data=math.inf), "finite"),
           ("/tunnel/airspeed_setpoint", "json", b'{"data": "x"}', "number"),
           ("/tunnel/airspeed_setpoint", "json", b'{"data": 1, "x": 2}', "unknown"),
           ("/tunnel/hold", "json", b"[]", "JSON object"),
           ("/tunnel/hold", "json", b"{", "not JSON"),
           ("/tunnel/hold", "cdr", b"\x00" * (live.MAX_CLIENT_MESSAGE_BYTES + 1), "bytes refused")]
    for topic, enc, data, word in bad:
        with pytest.raises(live.LiveInputError, match=word):
            live.decode_client_command(topic, enc, data, deserialize)


def test_console_state_frames_estimates_predictions_and_rig_state():
    state = live.ConsoleState(chart_rate_hz=100.0)
    for i in range(1000):  # 1 kHz for 1 s -> 100 samples at 100 Hz
        state.add_sample("tip", i * 1e-3, 1e-4 * i)
    state.add_sample("tip", 2.0, math.nan)  # never sent
    rows = live.parse_estimates([1.0, 180.0, 1, 20.5, -0.02, 0.1, 0.004, 3, 1.0, 180.0, 2, 50.1, -0.01, 0.2, 0.003, 5],
                                [("estimate", 2), ("time_s airspeed_m_s mode frequency_hz damping_g frequency_std_hz "
                                                   "damping_g_std track", 8)])
    assert [r["mode"] for r in rows] == [1, 2] and rows[1]["frequency_hz"] == 50.1
    assert [r["track"] for r in rows] == [3, 5]
    legacy = live.parse_estimates([1.0, 180.0, 2, 50.1, -0.01, 0.2, 0.003], [("estimate", 1), ("x", 7)])
    assert legacy[0]["track"] == 2  # a publisher without the track column: the per-update index
    with pytest.raises(live.LiveInputError, match="rows x 8"):
        live.parse_estimates([1.0] * 6, [("estimate", 1), ("x", 6)])
    with pytest.raises(live.LiveInputError, match="values for"):
        live.parse_estimates([1.0] * 6, [("estimate", 1), ("x", 8)])
    state.add_estimates(rows)
    state.add_diagnostics([
        ("vscl_rig/tunnel", "hold", {"tripped": "false", "held": "true", "hold_reason": "operator",
                                     "state": "profile", "airspeed_m_s": "181.5", "setpoint_m_s": "nan"}),
        ("vscl_rig/controller", "closed loop", {"enabled": "true"}),
        ("vscl_rig/plant", "ok", {"overruns": "3", "steps": "1000", "sim_time_s": "1.0"}),
        ("monitor/prediction/damping_extrapolation", "", {
            "airspeed_m_s": "181.5", "predicted_flutter_m_s": "197.2", "low_m_s": "193.0", "high_m_s": "202.5",
            "kind": "flutter", "based_on_m_s": "160,170,180"}),
    ], now_s=10.0)
    frame = state.frame(now_s=10.5)
    assert len(frame["series"]["tip"]) == 100
    assert frame["series"]["tip"][1] == [0.01, pytest.approx(1e-3)]
    assert frame["estimates"] == rows
    s = frame["state"]
    assert s["running"] and s["held"] and not s["tripped"] and s["controller_enabled"] and s["overruns"] == 3
    assert s["setpoint_m_s"] is None  # NaN is not sent
    (p,) = frame["predictions"]
    assert p["method"] == "damping_extrapolation" and p["predicted_flutter_m_s"] == 197.2
    assert p["based_on_m_s"] == [160.0, 170.0, 180.0]
    json.dumps(frame, allow_nan=False)  # the page gets strict JSON
    again = state.frame(now_s=13.0)
    assert again["series"]["tip"] == [] and again["estimates"] == [] and not again["state"]["running"]
    assert state.snapshot()["estimates"] == rows  # a page that connects later gets them all


def test_model_summary_of_a_model_file_has_pk_curves(tmp_path):
    import sys

    sys.path.insert(0, str(REPO / "test"))
    from rig_fixtures import build_synthetic_model

    model = build_synthetic_model()
    info = live.model_summary(model)
    assert info["pk_curves"] == [] and info["flutter_speed_m_s"] == pytest.approx(model.flutter_speed_m_s)
    assert info["n_actuators"] == model.n_actuators and info["open_loop_only"] == model.open_loop_only
    json.dumps(info, allow_nan=False)


def _message_fields(msgtype: str, path: list[str]) -> bool:
    """Whether a field path (``["vector", "x"]``) exists in a ROS type (rosbags' Jazzy definitions)."""
    from vscl_rig.analysis.bagio import typestore

    store = typestore()
    current: str | None = msgtype  # None past a field of a primitive type
    for name in path:
        if current is None:  # a primitive has no fields
            return False
        fields = dict((f[0], f[1]) for f in store.fielddefs[current][1])
        if name not in fields:
            return False
        kind, detail = fields[name]
        if int(kind) == 2:  # a nested message: its type name
            current = detail
        elif int(kind) in (3, 4) and int(detail[0][0]) == 2:  # array / sequence of messages
            current = detail[0][1]
        else:
            current = None
    return True


def test_foxglove_layout_names_only_documented_topics_and_fields():
    """config/foxglove/flutter_test.json: every message path starts at a rig topic (or a monitor topic
    as documented) and every field on it exists in that topic's message type."""
    text = (REPO / "config" / "foxglove" / "flutter_test.json").read_text()
    layout = json.loads(text)
    assert {"configById", "layout"} <= set(layout)
    known = {name: t.msg_type for name, t in TOPICS.items()}
    known.setdefault("/monitor/estimates", "std_msgs/msg/Float64MultiArray")
    known.setdefault("/monitor/predictions", "diagnostic_msgs/msg/DiagnosticArray")
    for topic, msgtype in live.COMMAND_TOPICS.items():  # /tunnel/hold: the tunnel's hold command
        known.setdefault(topic, msgtype)
    paths = re.findall(r'"(/[a-z_/]+(?:\.[^"]*)?)"', text)
    assert len(paths) >= 8
    seen_topics = set()
    for path in paths:
        topic, _, rest = path.partition(".")
        assert topic in known, f"{path}: unknown topic {topic}"
        seen_topics.add(topic)
        fields = [re.sub(r"\[.*?\]|\{.*?\}", "", f) for f in re.split(r"\.(?![^{]*\})", rest) if f]
        assert _message_fields(known[topic], [f for f in fields if f]), f"{path}: no such field in {known[topic]}"
    for needed in ("/tunnel/airspeed", "/plant/tip_displacement", "/controller/actuator_voltage", "/diagnostics",
                   "/monitor/estimates"):
        assert needed in seen_topics, needed
