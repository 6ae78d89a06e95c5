"""The 1 kHz messages straight from and to their serialized (CDR) bytes.

At 1 kHz the Python side of rclpy's message objects (``__init__``, field setters, the conversions
to and from C) costs about as much as the DDS write itself; with five hot messages per step and
four Python nodes on two cores it decides how fast the lockstep graph runs. The rig's nodes
therefore take their hot subscriptions raw (``raw=True``: the serialized bytes) and publish
serialized bytes (``Publisher.publish`` accepts them). The wire format does not change: it is the
standard ROS 2 CDR encoding, so every other subscriber (recorder, third-party clients, ``ros2 topic
echo``) sees ordinary messages.

The layouts are not written down here by hand: each encoder serializes a template message with
rclpy, finds its fields with the reader below, and checks itself once against
``rclpy.serialization.deserialize_message`` (:class:`WireError` if this middleware encodes
differently; the test suite exercises every type). Supported: ``sensor_msgs/JointState``
(stamp, position, velocity), ``geometry_msgs/Vector3Stamped`` and ``geometry_msgs/PointStamped``
(stamp and the three doubles). Both XCDR1 (8-byte alignment of doubles) and XCDR2 (4-byte) little-
and big-endian encapsulations are read.
"""

from __future__ import annotations

import struct

import numpy as np

from vscl_rig.errors import VsclError

NS_PER_S = 1_000_000_000

# encapsulation identifier (first two bytes, big-endian) -> (byte order, max alignment)
_ENCAPSULATIONS = {0x0000: (">", 8), 0x0001: ("<", 8), 0x0006: (">", 4), 0x0007: ("<", 4),
                   0x000A: (">", 4), 0x000B: ("<", 4)}


class WireError(VsclError):
    """Bytes that are not the expected message (or a middleware encoding this module does not read)."""


class _Reader:
    """Sequential CDR reader over a message's bytes (alignment relative to the payload start)."""

    __slots__ = ("buf", "pos", "order", "max_align", "padding")

    def __init__(self, buf: bytes):
        if len(buf) < 4:
            raise WireError(f"{len(buf)} bytes: too short for a CDR message")
        kind = (buf[0] << 8) | buf[1]
        if kind not in _ENCAPSULATIONS:
            raise WireError(f"unknown CDR encapsulation 0x{kind:04x}")
        self.buf = buf
        self.order, self.max_align = _ENCAPSULATIONS[kind]
        self.pos = 4
        self.padding: list[tuple[int, int]] | None = None  # (start, end) of alignment bytes, if tracked

    def align(self, n: int) -> None:
        n = min(n, self.max_align)
        pad = (4 - self.pos) % n
        if pad and self.padding is not None:
            self.padding.append((self.pos, self.pos + pad))
        self.pos += pad

    def u32(self) -> int:
        self.align(4)
        (value,) = struct.unpack_from(self.order + "I", self.buf, self.pos)
        self.pos += 4
        return value

    def i32(self) -> int:
        self.align(4)
        (value,) = struct.unpack_from(self.order + "i", self.buf, self.pos)
        self.pos += 4
        return value

    def skip_string(self) -> None:
        n = self.u32()
        self.pos += n

    def float64s(self, count: int) -> tuple[int, np.ndarray]:
        """(offset, array) of ``count`` doubles (the array is a copy)."""
        if count:
            self.align(8)
        start = self.pos
        end = start + 8 * count
        if end > len(self.buf):
            raise WireError(f"message truncated: {count} doubles at byte {start} of {len(self.buf)}")
        self.pos = end
        return start, np.frombuffer(self.buf, self.order + "f8", count, start).astype(float)

    def stamp_ns(self) -> int:
        sec = self.i32()
        nanosec = self.u32()
        return sec * NS_PER_S + nanosec

    def header(self) -> int:
        stamp = self.stamp_ns()
        self.skip_string()  # frame_id
        return stamp


def decode_joint_state(buf: bytes) -> tuple[int, np.ndarray, np.ndarray]:
    """``sensor_msgs/JointState`` bytes -> (stamp ns, position, velocity)."""
    try:
        r = _Reader(buf)
        stamp = r.header()
        for _ in range(r.u32()):  # names
            r.skip_string()
        _, position = r.float64s(r.u32())
        _, velocity = r.float64s(r.u32())
    except struct.error as exc:
        raise WireError(f"not a JointState: {exc}") from exc
    return stamp, position, velocity


def decode_stamped_xyz(buf: bytes) -> tuple[int, float, float, float]:
    """``geometry_msgs/Vector3Stamped`` or ``PointStamped`` bytes -> (stamp ns, x, y, z)."""
    try:
        r = _Reader(buf)
        stamp = r.header()
        _, xyz = r.float64s(3)
    except struct.error as exc:
        raise WireError(f"not a stamped vector/point: {exc}") from exc
    return stamp, float(xyz[0]), float(xyz[1]), float(xyz[2])


class _Encoder:
    """A serialized template message whose stamp and doubles are overwritten in place."""

    def __init__(self, template_msg):
        from rclpy.serialization import serialize_message

        self._msg_type = type(template_msg)
        self._template = bytearray(serialize_message(template_msg))
        r = _Reader(bytes(self._template))
        self._padding: list[tuple[int, int]] = []  # filled as the reader passes alignment bytes
        r.padding = self._padding
        self._order = r.order
        r.align(4)
        self._stamp_at = r.pos
        r.stamp_ns()
        self._stamp = struct.Struct(self._order + "iI")
        self._reader = r  # positioned at header.frame_id

    def _trim(self, end: int) -> None:
        """Drop what rclpy's serializer appends after the last field (it aligns an empty trailing
        double sequence to 8 bytes; the middleware's own writer does not, and strict readers such as
        rosbags refuse the extra bytes) and zero the alignment bytes: the result is byte for byte
        what Fast DDS writes for the same message (test_rig_wire)."""
        del self._template[end:]
        for start, stop in self._padding:  # rclpy leaves whatever was in memory there
            self._template[start:stop] = bytes(stop - start)

    def _put_stamp(self, buf: bytearray, stamp_ns: int) -> None:
        sec, nanosec = divmod(int(stamp_ns), NS_PER_S)
        self._stamp.pack_into(buf, self._stamp_at, sec, nanosec)

    def _check(self, encoded: bytes, expected) -> None:
        from rclpy.serialization import deserialize_message

        got = deserialize_message(encoded, self._msg_type)
        if got != expected:
            raise WireError(f"{self._msg_type.__name__}: this middleware's encoding is not the one expected "
                            f"({got!r} != {expected!r})")


class JointStateEncoder(_Encoder):
    """Bytes of a ``sensor_msgs/JointState`` with fixed names and array sizes.

    Parameters
    ----------
    names : list of str
    n_velocity : int
        Length of ``velocity`` (0: empty).
    """

    def __init__(self, names: list[str], n_velocity: int = 0):
        from sensor_msgs.msg import JointState

        n = len(names)
        msg = JointState(name=list(names), position=[0.0] * n, velocity=[0.0] * n_velocity)
        super().__init__(msg)
        r = self._reader
        r.skip_string()
        for _ in range(r.u32()):
            r.skip_string()
        self._pos_at, _ = r.float64s(r.u32())
        self._vel_at, _ = r.float64s(r.u32())
        r.float64s(r.u32())  # effort (empty)
        self._trim(r.pos)
        self._n, self._nv = n, n_velocity
        self._doubles = struct.Struct(self._order + "d" * n)
        self._vdoubles = struct.Struct(self._order + "d" * n_velocity)
        test_p = [1.5 + i for i in range(n)]
        test_v = [-2.25 - i for i in range(n_velocity)]
        msg.header.stamp.sec, msg.header.stamp.nanosec = 12, 345
        msg.position, msg.velocity = test_p, test_v
        self._check(self.encode(12 * NS_PER_S + 345, test_p, test_v), msg)

    def encode(self, stamp_ns: int, position, velocity=()) -> bytes:
        buf = self._template[:]
        self._put_stamp(buf, stamp_ns)
        self._doubles.pack_into(buf, self._pos_at, *position)
        if self._nv:
            self._vdoubles.pack_into(buf, self._vel_at, *velocity)
        return bytes(buf)


class StampedXyzEncoder(_Encoder):
    """Bytes of a ``geometry_msgs/Vector3Stamped`` or ``PointStamped`` (empty frame_id).

    Parameters
    ----------
    msg_class : type
        ``Vector3Stamped`` or ``PointStamped``.
    """

    def __init__(self, msg_class):
        msg = msg_class()
        super().__init__(msg)
        r = self._reader
        r.skip_string()
        self._xyz_at, _ = r.float64s(3)
        self._trim(r.pos)
        self._xyz = struct.Struct(self._order + "ddd")
        field = msg.vector if hasattr(msg, "vector") else msg.point
        field.x, field.y, field.z = 1.25, -3.5, 7.0
        msg.header.stamp.sec, msg.header.stamp.nanosec = 3, 999_999_999
        self._check(self.encode(4 * NS_PER_S - 1, 1.25, -3.5, 7.0), msg)

    def encode(self, stamp_ns: int, x: float, y: float = 0.0, z: float = 0.0) -> bytes:
        buf = self._template[:]
        self._put_stamp(buf, stamp_ns)
        self._xyz.pack_into(buf, self._xyz_at, x, y, z)
        return bytes(buf)
