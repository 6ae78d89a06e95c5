"""The rig's raw (CDR) fast path: the bytes it writes are the messages everyone else reads.

Independent references: rclpy's own deserializer, the rosbags CDR deserializer (a separate
implementation, strict about the message length), and the bytes Fast DDS itself puts on the wire
when the same message object is published the ordinary way.
"""

from __future__ import annotations

import time

import numpy as np
import pytest
from conftest import held_ros_domain
from geometry_msgs.msg import PointStamped, Vector3Stamped
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.typesys import Stores, get_typestore
from rosbags.typesys.stores.ros2_jazzy import sensor_msgs__msg__JointState as RosbagsJointState
from sensor_msgs.msg import JointState

from vscl_rig.rig.wire import (
    JointStateEncoder,
    StampedXyzEncoder,
    WireError,
    decode_joint_state,
    decode_stamped_xyz,
)

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)


@pytest.mark.parametrize("names, n_velocity", [(["mode1", "mode2", "mode3", "mode4"], 4), (["afc_actuator1"], 0),
                                               (["s"], 1), ([f"afc_sensor{j}" for j in range(1, 12)], 0)])
def test_joint_state_encoder_is_read_back_by_rclpy_and_rosbags(names, n_velocity):
    enc = JointStateEncoder(names, n_velocity)
    rng = np.random.default_rng(len(names))
    position, velocity = rng.standard_normal(len(names)), rng.standard_normal(n_velocity)
    stamp_ns = 1_797_000_123_456_789
    data = enc.encode(stamp_ns, position, velocity)
    msg = deserialize_message(data, JointState)
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == divmod(stamp_ns, 10**9)
    assert list(msg.name) == names and list(msg.effort) == []
    np.testing.assert_array_equal(msg.position, position)  # bit-exact: the doubles are copied
    np.testing.assert_array_equal(msg.velocity, velocity)
    other = TYPESTORE.deserialize_cdr(data, "sensor_msgs/msg/JointState")  # refuses extra bytes
    assert isinstance(other, RosbagsJointState), type(other)
    np.testing.assert_array_equal(other.position, position)
    t, p, v = decode_joint_state(data)
    assert t == stamp_ns
    np.testing.assert_array_equal(p, position)
    np.testing.assert_array_equal(v, velocity)


def test_decoder_reads_any_joint_state():
    """Messages from other writers (names of any length, effort filled, a frame id) decode too."""
    msg = JointState(name=["x", "longer_name_here", "yy"], position=[1.0, -2.0, 3.5], velocity=[], effort=[9.0])
    msg.header.frame_id = "tip frame"
    msg.header.stamp.sec, msg.header.stamp.nanosec = 7, 5
    t, p, v = decode_joint_state(serialize_message(msg))
    assert t == 7 * 10**9 + 5 and p.tolist() == [1.0, -2.0, 3.5] and v.size == 0


@pytest.mark.parametrize("cls, field", [(Vector3Stamped, "vector"), (PointStamped, "point")])
def test_stamped_xyz_encoder(cls, field):
    enc = StampedXyzEncoder(cls)
    data = enc.encode(-3, 198.53, 0.25, -1e-3)  # a negative stamp survives too
    msg = deserialize_message(data, cls)
    xyz = getattr(msg, field)
    assert (xyz.x, xyz.y, xyz.z) == (198.53, 0.25, -1e-3)
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (-1, 999_999_997)
    TYPESTORE.deserialize_cdr(data, cls.__module__.split(".")[0] + "/msg/" + cls.__name__)
    assert decode_stamped_xyz(data) == (-3, 198.53, 0.25, -1e-3)
    other = cls()
    other.header.frame_id = "map"
    getattr(other, field).z = 4.0
    assert decode_stamped_xyz(serialize_message(other))[3] == 4.0


def test_bad_bytes_are_refused_with_a_reason():
    good = JointStateEncoder(["a", "b"]).encode(0, [1.0, 2.0])
    with pytest.raises(WireError, match="too short"):
        decode_joint_state(b"\x00")
    with pytest.raises(WireError, match="encapsulation"):
        decode_joint_state(b"\x12\x34\x00\x00" + good[4:])
    with pytest.raises(WireError):
        decode_joint_state(good[:30])
    with pytest.raises(WireError):
        decode_stamped_xyz(good[:20])


def test_encoder_bytes_equal_what_fast_dds_writes(monkeypatch):
    """Publish the same message as an object and capture the middleware's bytes: identical."""
    import rclpy

    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    with held_ros_domain() as domain_id:
        context = rclpy.Context()
        rclpy.init(context=context, domain_id=domain_id)
        try:
            node = rclpy.create_node("wire_capture", context=context)
            got: list[bytes] = []  # raw=True: the serialized messages
            node.create_subscription(JointState, "wire", got.append, 10, raw=True)
            pub = node.create_publisher(JointState, "wire", 10)
            from rclpy.executors import SingleThreadedExecutor

            executor = SingleThreadedExecutor(context=context)
            executor.add_node(node)
            msg = JointState(name=["mode1", "mode2", "mode3"], position=[0.5, -1.5, 2.5], velocity=[1.0, 2.0, 3.0])
            msg.header.stamp.sec, msg.header.stamp.nanosec = 2, 1000
            end = time.monotonic() + 20
            while not got and time.monotonic() < end:
                pub.publish(msg)
                executor.spin_once(timeout_sec=0.1)
            executor.shutdown()
            node.destroy_node()
        finally:
            rclpy.try_shutdown(context=context)
    assert got, "no message came back"
    ours = JointStateEncoder(["mode1", "mode2", "mode3"], 3).encode(2 * 10**9 + 1000, [0.5, -1.5, 2.5],
                                                                     [1.0, 2.0, 3.0])
    assert bytes(got[0]) == ours
