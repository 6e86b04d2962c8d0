"""``deconav ros-node`` and ``deconav ros-sim`` over a real roscore (started and stopped here, on
a free port): episodes driven only through the topics, and the stop on a stale scan."""

from __future__ import annotations

import json
import math
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from deconav.deploy.ros import import_rospy
from deconav.evaluation.evaluate import evaluate

pytestmark = pytest.mark.skipif(shutil.which("roscore") is None, reason="ROS 1 not installed")

MODEL = "models/env1-static/ppo-s"
EPISODES = 20


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def roscore(tmp_path_factory):
    port = _free_port()
    home = tmp_path_factory.mktemp("ros")
    env = {**os.environ, "ROS_MASTER_URI": f"http://127.0.0.1:{port}", "ROS_IP": "127.0.0.1",
           "ROS_HOME": str(home), "ROS_LOG_DIR": str(home / "log")}  # fmt: skip
    core = subprocess.Popen(
        ["roscore", "-p", str(port)], env=env, stdout=subprocess.DEVNULL,
        stderr=subprocess.STDOUT, start_new_session=True,
    )  # fmt: skip
    old = {k: os.environ.get(k) for k in env}
    os.environ.update(env)
    rospy = import_rospy()
    import rosgraph

    end = time.monotonic() + 60
    while not rosgraph.is_master_online():
        assert time.monotonic() < end and core.poll() is None, "roscore did not start"
        time.sleep(0.2)
    yield env, rospy
    os.killpg(core.pid, signal.SIGINT)
    try:
        core.wait(30)
    except subprocess.TimeoutExpired:
        os.killpg(core.pid, signal.SIGKILL)
        core.wait()
    for k, v in old.items():
        if v is None:
            os.environ.pop(k, None)
        else:
            os.environ[k] = v


def _deconav(env, *args) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "deconav.cli", *args], env=env, stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT, text=True, start_new_session=True,
    )  # fmt: skip


def _stop(proc: subprocess.Popen) -> str:
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGINT)
        try:
            proc.wait(30)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
    return proc.communicate()[0]


def test_node_publishes_zero_within_one_period_of_a_stale_scan(roscore):
    env, rospy = roscore
    rospy.set_param("/use_sim_time", False)
    from geometry_msgs.msg import PoseStamped, Twist
    from nav_msgs.msg import Odometry
    from sensor_msgs.msg import LaserScan

    node = _deconav(env, "ros-node", MODEL)
    try:
        rospy.init_node("deconav_test", anonymous=True, disable_signals=True)
        cmds: list[tuple[float, float, float]] = []
        rospy.Subscriber("/cmd_vel", Twist,
                         lambda m: cmds.append((time.monotonic(), m.linear.x, m.angular.z)))  # fmt: skip
        scan_pub = rospy.Publisher("/scan", LaserScan, queue_size=1)
        odom_pub = rospy.Publisher("/odom", Odometry, queue_size=1)
        goal_pub = rospy.Publisher("/move_base_simple/goal", PoseStamped, queue_size=1, latch=True)
        end = time.monotonic() + 120
        while scan_pub.get_num_connections() == 0 or goal_pub.get_num_connections() == 0:
            assert time.monotonic() < end and node.poll() is None, "ros-node did not subscribe"
            time.sleep(0.1)
        goal = PoseStamped()
        goal.pose.position.x, goal.pose.orientation.w = 1.5, 1.0
        goal_pub.publish(goal)
        time.sleep(0.5)
        period, max_age = 0.2, 0.5  # the model's period; the node's default max_age, 2.5 periods

        def publish(with_scan: bool) -> None:
            now = rospy.Time.now()
            o = Odometry()
            o.header.stamp = now
            o.pose.pose.orientation.w = 1.0
            odom_pub.publish(o)
            if with_scan:
                s = LaserScan()
                s.header.stamp = now
                s.angle_increment, s.range_min, s.range_max = 2 * math.pi / 24, 0.12, 3.5
                s.ranges = [math.inf] * 24
                scan_pub.publish(s)

        end = time.monotonic() + 60
        while not any(v > 0 for _, v, _ in cmds):  # until the node drives (connections made)
            assert time.monotonic() < end, cmds
            publish(True)
            time.sleep(period)
        for _ in range(10):  # 2 s of driving in free space towards the goal
            publish(True)
            last_scan = time.monotonic()
            time.sleep(period)
        for _ in range(10):  # odometry goes on, the scans stop
            publish(False)
            time.sleep(period)
        driving = [c for c in cmds if c[0] <= last_scan]
        assert sum(v > 0 for _, v, _ in driving) >= 8, driving
        zero = [c for c in cmds if c[0] > last_scan and c[1] == 0.0 and c[2] == 0.0]
        assert zero, cmds[-5:]
        stale_at = last_scan + max_age
        # Within one control period of the scan's going stale (plus 0.1 s of scheduling on a
        # shared machine); never before it is stale (minus the same).
        assert -0.1 <= zero[0][0] - stale_at <= period + 0.1, zero[0][0] - stale_at
    finally:
        out = _stop(node)
    assert "Traceback" not in out, out


def test_episodes_over_ros_match_eval(roscore, tmp_path):
    env, rospy = roscore
    rospy.set_param("/use_sim_time", True)  # as ros-sim sets it, before the node starts
    results = tmp_path / "episodes.json"
    sim = _deconav(env, "ros-sim", "env1-static", "--episodes", str(EPISODES),
                   "--out", str(results))  # fmt: skip
    node = _deconav(env, "ros-node", MODEL)
    try:
        sim.wait(600)
    finally:
        node_out = _stop(node)
        sim_out = _stop(sim)
    assert sim.returncode == 0, sim_out
    assert "Traceback" not in node_out, node_out
    rows = json.loads(Path(results).read_text())["episodes"]
    ros_success = sum(r["outcome"] == "success" for r in rows)
    ev = evaluate("env1-static", MODEL, episodes=EPISODES)
    assert len(rows) == EPISODES, rows
    assert abs(ros_success - int(np.sum(ev.episodes.outcome == 1))) <= 1, rows
    # The lockstep makes the loop exact: the same episode lengths as eval's.
    assert [r["steps"] for r in rows] == ev.episodes.steps.tolist()
