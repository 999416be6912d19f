"""UNTESTED SKETCH: a ROS 2 node that drives a robot with MPPI served by `mppi-gym serve`.

rclpy cannot be installed on the machines this package is developed and tested on (no ROS apt
repository), so this file has never run: it shows how a ROS 2 node would use the bridge, and
nothing imports or tests it. It needs ROS 2 (rclpy, nav_msgs, geometry_msgs) and
`pip install pyzmq mppi_gym` in the node's Python.

The example is PointNav's holonomic base (observation [x, y, yaw, vx, vy, wz, goal x, goal y,
5 x (obstacle x, y, radius)], 3 velocity commands): odometry in, a Twist out.

    mppi-gym serve mppi_gym/PointNav-v0 --bind tcp://127.0.0.1:5555
    python3 scripts/ros2_bridge_node.py --ros-args -p address:=tcp://127.0.0.1:5555

Two threads, as in mppi_gym.realtime.RealtimeLoop: a control timer at the task's rate applies
``PlanFollower.command(now)`` (the newest plan's row for this time, or the brake: zero
velocity, when no plan came within ``timeout_s`` or the plan ran out), and a planner thread
sends the newest observation with its time stamp and hands each reply to the follower. A robot
whose observation is not the task's must build it the same way as the task's world does
(Task.make_obs: [qpos, qvel, goal, scene] in the model's joint order and units).
"""

from __future__ import annotations

import threading

import numpy as np
import rclpy  # ROS 2; not installable here: this sketch is untested
from geometry_msgs.msg import PoseStamped, Twist
from nav_msgs.msg import Odometry
from rclpy.node import Node

from mppi_gym.realtime.client import BridgeClient, BridgeTimeout
from mppi_gym.realtime.planners import PlanFollower
from mppi_gym.realtime.schema import BridgeError


def yaw_of(q) -> float:
    return float(np.arctan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y**2 + q.z**2)))


class MppiBridgeNode(Node):
    def __init__(self) -> None:
        super().__init__("mppi_bridge")
        address = self.declare_parameter("address", "tcp://127.0.0.1:5555").value
        self.client = BridgeClient(address, timeout_s=0.2)
        self.info = self.client.hello(timeout_s=30.0)
        self.follower = PlanFollower(self.info.brake, self.info.dt, timeout_s=0.2)
        # obstacles (x, y, radius) x 5 from a parameter; a perception node would publish them
        self.scene = np.asarray(self.declare_parameter("obstacles", [0.0] * 15).value, float)
        self.goal: np.ndarray | None = None
        self.obs: tuple[float, np.ndarray] | None = None  # (stamp [s], observation)
        self.new_obs = threading.Condition()
        self.cmd = self.create_publisher(Twist, "cmd_vel", 1)
        self.create_subscription(Odometry, "odom", self.on_odom, 1)
        self.create_subscription(PoseStamped, "goal_pose", self.on_goal, 1)
        self.create_timer(self.info.dt, self.on_control)  # one command per control step
        threading.Thread(target=self.plan_forever, daemon=True).start()

    def now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def on_goal(self, msg: PoseStamped) -> None:
        self.goal = np.array([msg.pose.position.x, msg.pose.position.y])

    def on_odom(self, msg: Odometry) -> None:
        if self.goal is None:
            return
        p, t = msg.pose.pose, msg.twist.twist  # PointNav's velocities are in the world frame
        obs = np.concatenate([[p.position.x, p.position.y, yaw_of(p.orientation)],
                              [t.linear.x, t.linear.y, t.angular.z], self.goal, self.scene])
        stamp = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
        with self.new_obs:
            self.obs = (stamp, obs)  # the newest observation wins
            self.new_obs.notify()

    def plan_forever(self) -> None:
        last = [-1.0]  # the stamp of the last observation planned on
        while rclpy.ok():
            with self.new_obs:
                self.new_obs.wait_for(lambda: self.obs is not None and self.obs[0] > last[0])
                assert self.obs is not None  # what wait_for waited for
                stamp, obs = self.obs
            last[0] = stamp
            try:
                plan = self.client.plan(obs, time_s=stamp)
            except BridgeTimeout:
                continue  # no new plan: the follower plays the last one, then brakes
            except BridgeError as err:
                self.get_logger().error(f"bridge: {err}")
                continue
            self.follower.update(plan.actions, obs_time=stamp, received=self.now(), seq=0)

    def on_control(self) -> None:
        command = self.follower.command(self.now())
        msg = Twist()
        msg.linear.x, msg.linear.y, msg.angular.z = (float(v) for v in command.action)
        self.cmd.publish(msg)


def main() -> None:
    rclpy.init()
    node = MppiBridgeNode()
    try:
        rclpy.spin(node)
    finally:
        node.cmd.publish(Twist())  # stop
        node.client.close()
        rclpy.shutdown()


if __name__ == "__main__":
    main()
