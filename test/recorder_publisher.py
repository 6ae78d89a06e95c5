"""Test helper process: publishes rig topics (real names/types/QoS from vscl_rig.rig.topics).

    python recorder_publisher.py COUNT RATE_HZ [--forever] [--wait=/topic1,/topic2]

Publishes the latched /rig/config once, then waits until the recorder subscribes to every data topic
(or the ``--wait`` ones; prints ``READY``), then publishes COUNT messages on each of /plant/state
(JointState), /plant/tip_displacement (PointStamped) and /tunnel/airspeed (Vector3Stamped) at RATE_HZ,
the message index ``i`` in the payload (JointState position[0], point.z, vector.x) and the stamp.
Prints ``DONE <count>`` and
stays alive (so that reliable retransmissions can complete) until SIGINT. With ``--forever`` it keeps
publishing until killed and prints ``PUBLISHED <i>`` every 100 messages.
"""

from __future__ import annotations

import json
import sys
import time

import rclpy
from geometry_msgs.msg import PointStamped, Vector3Stamped
from rclpy.executors import ExternalShutdownException
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from vscl_rig.rig.topics import TOPICS, qos_profile

DATA_TOPICS = {"/plant/state": JointState, "/plant/tip_displacement": PointStamped,
               "/tunnel/airspeed": Vector3Stamped}


def main() -> int:
    count, rate_hz = int(sys.argv[1]), float(sys.argv[2])
    forever = "--forever" in sys.argv
    wait = [a.split("=", 1)[1].split(",") for a in sys.argv if a.startswith("--wait=")]
    wait_topics = wait[0] if wait else list(DATA_TOPICS)
    rclpy.init()
    node = rclpy.create_node("recorder_test_publisher")
    pubs = {name: node.create_publisher(cls, name, qos_profile(TOPICS[name].qos))
            for name, cls in DATA_TOPICS.items()}
    config_pub = node.create_publisher(String, "/rig/config", qos_profile(TOPICS["/rig/config"].qos))
    config_pub.publish(String(data=json.dumps({"model_sha256": "0" * 64, "test": True})))
    try:
        deadline = time.monotonic() + 30.0
        while any(pubs[name].get_subscription_count() < 1 for name in wait_topics):
            rclpy.spin_once(node, timeout_sec=0.05)
            if time.monotonic() > deadline:
                print("TIMEOUT waiting for the recorder", flush=True)
                return 1
        print("READY", flush=True)
        period_s = 1.0 / rate_hz
        t0 = time.perf_counter()
        i = 0
        while forever or i < count:
            sec, nanosec = divmod(i * 1_000_000, 1_000_000_000)
            state = JointState(name=["mode1", "mode2"], position=[float(i), 0.5], velocity=[0.0, 0.0])
            tip = PointStamped()
            tip.point.z = float(i)
            airspeed = Vector3Stamped()
            airspeed.vector.x = float(i)
            for msg in (state, tip, airspeed):
                msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
                msg.header.frame_id = "plate"
            pubs["/plant/state"].publish(state)
            pubs["/plant/tip_displacement"].publish(tip)
            pubs["/tunnel/airspeed"].publish(airspeed)
            i += 1
            if forever and i % 100 == 0:
                print(f"PUBLISHED {i}", flush=True)
            delay = t0 + i * period_s - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
        print(f"DONE {i}", flush=True)
        while True:
            rclpy.spin_once(node, timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
