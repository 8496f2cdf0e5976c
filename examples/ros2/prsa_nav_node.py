"""A ROS 2 node that drives a robot with an exported prsa policy (``prsa export-policy``).

    ros2 run ... prsa_nav_node.py --ros-args -p policy_dir:=/path/to/exported -p goal_radius:=0.3

Subscribes to ``/scan`` (sensor_msgs/LaserScan), ``/odom`` (nav_msgs/Odometry) and
``/goal_pose`` (geometry_msgs/PoseStamped, in the odometry frame); publishes ``/cmd_vel``
(geometry_msgs/Twist) at every scan, and a zero twist once the goal is reached.

Everything between the messages and the command is prsa's own, tested code:
:class:`prsa_cli.deploy.runtime.PolicyRuntime` builds the observation exactly as in
training (tests/deploy/test_onnx_policy.py checks it against the env, and ONNX Runtime
against torch) and runs ``policy.onnx``. A LiDAR with another beam count than the
training one (the paper's robot: 731 beams over 190°) is pooled into the same sectors.

**Untested here**: this file needs ROS 2 (rclpy and the message packages), which the
project's CI does not install. Only :func:`scan_ranges` and :func:`yaw_of` below, which
convert the messages, are imported and tested without ROS (tests/deploy/test_ros2_example.py).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from prsa_cli.deploy.runtime import PolicyRuntime, Sensor


def scan_ranges(angle_min: float, angle_max: float, ranges: Any, fov_deg: float) -> tuple[np.ndarray, float]:
    """The ranges of a LaserScan cropped to the policy's field of view, centred on the robot's
    heading, ordered right to left (index 0 = rightmost, as in prsa); and their field of view [deg].

    A LaserScan runs counter-clockwise from ``angle_min``, i.e. right to left already.
    """
    values = np.asarray(ranges, dtype=np.float64)
    n = values.size
    angles = np.linspace(angle_min, angle_max, n)
    half = math.radians(fov_deg) / 2.0
    keep = np.abs(angles) <= half + 1e-9
    kept = values[keep]
    span = math.degrees(float(angles[keep][-1] - angles[keep][0])) if kept.size > 1 else 0.0
    return kept, span


def yaw_of(qx: float, qy: float, qz: float, qw: float) -> float:
    """Heading [rad] of a quaternion (rotation about z)."""
    return math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))


def main() -> None:  # pragma: no cover - needs ROS 2
    import rclpy
    from geometry_msgs.msg import PoseStamped, Twist
    from nav_msgs.msg import Odometry
    from rclpy.node import Node
    from sensor_msgs.msg import LaserScan

    class PrsaNav(Node):
        def __init__(self) -> None:
            super().__init__("prsa_nav")
            self.declare_parameter("policy_dir", "exported")
            self.declare_parameter("goal_radius", 0.3)
            self.declare_parameter("shield", "off")  # on: every command passes the safety shield
            self.policy_dir = str(self.get_parameter("policy_dir").value)
            self.goal_radius = float(self.get_parameter("goal_radius").value)
            self.shield = str(self.get_parameter("shield").value) == "on"
            self.runtime: PolicyRuntime | None = None
            self.odom: tuple[float, float, float, float, float] | None = None  # x, y, yaw, v, w
            self.goal: tuple[float, float] | None = None
            self.cmd = self.create_publisher(Twist, "/cmd_vel", 10)
            self.create_subscription(LaserScan, "/scan", self.on_scan, 10)
            self.create_subscription(Odometry, "/odom", self.on_odom, 10)
            self.create_subscription(PoseStamped, "/goal_pose", self.on_goal, 10)

        def on_odom(self, msg: Any) -> None:
            p, q, t = msg.pose.pose.position, msg.pose.pose.orientation, msg.twist.twist
            self.odom = (p.x, p.y, yaw_of(q.x, q.y, q.z, q.w), t.linear.x, t.angular.z)

        def on_goal(self, msg: Any) -> None:
            self.goal = (msg.pose.position.x, msg.pose.position.y)

        def on_scan(self, msg: Any) -> None:
            if self.odom is None or self.goal is None:
                return
            if self.runtime is None:  # the first scan tells the beam count over the training field of view
                doc_fov = PolicyRuntime.load(self.policy_dir).doc["sensor"]["fov_deg"]
                kept, _span = scan_ranges(msg.angle_min, msg.angle_max, msg.ranges, doc_fov)
                self.runtime = PolicyRuntime.load(
                    self.policy_dir,
                    Sensor(kept.size, doc_fov, msg.range_min, msg.range_max),
                    shield=self.shield,
                )
            runtime = self.runtime
            kept, _ = scan_ranges(msg.angle_min, msg.angle_max, msg.ranges, runtime.doc["sensor"]["fov_deg"])
            x, y, yaw, v, w = self.odom
            twist = Twist()
            if not runtime.reached(x, y, *self.goal, radius=self.goal_radius):
                twist.linear.x, twist.angular.z = runtime.act(kept, x, y, yaw, *self.goal, v, w)
            self.cmd.publish(twist)

    rclpy.init()
    rclpy.spin(PrsaNav())


if __name__ == "__main__":  # pragma: no cover
    main()
