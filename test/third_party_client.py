#!/usr/bin/env python3
"""A third-party client of the rig, written from the topic table of docs/rig.md only.

It does not import vscl_rig: it publishes an airspeed set-point on ``/tunnel/airspeed_setpoint``
(std_msgs/Float64, reliable), reads ``/tunnel/airspeed`` (geometry_msgs/Vector3Stamped, vector.x in
m/s) and ``/plant/state`` (sensor_msgs/JointState, mode1..modeN) with the common sensor-data QoS
(best effort), and prints a JSON report. Exit code 0 when the tunnel reached the set-point and the
state arrived.
"""

import argparse
import json
import math
import sys
import time
from typing import Any

import rclpy
from geometry_msgs.msg import Vector3Stamped
from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--setpoint", type=float, required=True, help="airspeed set-point, m/s")
    parser.add_argument("--timeout", type=float, default=60.0, help="give up after this many seconds")
    args = parser.parse_args()

    rclpy.init()
    node = rclpy.create_node("third_party_client")
    state: dict[str, Any] = {"airspeed_m_s": None, "states_received": 0, "joint_names": None, "finite": True}

    def on_state(msg):
        state["states_received"] += 1
        state["joint_names"] = list(msg.name)
        state["finite"] = state["finite"] and all(math.isfinite(v) for v in list(msg.position) + list(msg.velocity))

    def on_airspeed(msg):
        state["airspeed_m_s"] = msg.vector.x

    node.create_subscription(JointState, "/plant/state", on_state, qos_profile_sensor_data)
    node.create_subscription(Vector3Stamped, "/tunnel/airspeed", on_airspeed, qos_profile_sensor_data)
    setpoint_pub = node.create_publisher(Float64, "/tunnel/airspeed_setpoint",
                                         QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
    end = time.monotonic() + args.timeout
    ok = False
    next_send = 0.0
    try:
        while time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.05)
            if time.monotonic() >= next_send:  # re-send until the tunnel follows (late matching)
                setpoint_pub.publish(Float64(data=args.setpoint))
                next_send = time.monotonic() + 0.5
            v = state["airspeed_m_s"]
            if v is not None and abs(v - args.setpoint) < 0.01 and state["states_received"] > 10:
                ok = True
                break
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    print(json.dumps(state))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
