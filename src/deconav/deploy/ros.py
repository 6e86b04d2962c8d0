"""ROS 1 (rospy) adapters: ``deconav ros-node MODEL`` and ``deconav ros-sim SCENARIO``.

The node is a thin adapter over :class:`~deconav.deploy.loop.NavigatorLoop`: ROS messages in,
``geometry_msgs/Twist`` out. ROS parameters (private, ``~name``):

============== ========================== ==================================================
parameter      default                    meaning
============== ========================== ==================================================
scan_topic     ``/scan``                  ``sensor_msgs/LaserScan`` in
odom_topic     ``/odom``                  ``nav_msgs/Odometry`` in (pose in the goal's frame)
goal_topic     ``/move_base_simple/goal`` ``geometry_msgs/PoseStamped`` in
cmd_topic      ``/cmd_vel``               ``geometry_msgs/Twist`` out
control_rate   1 / the model's period     Hz of the watchdog (and the most commands per second)
max_age        2.5 periods                s: an older scan or odometry stops the robot
laser_x/y/yaw  0                          the scanner's pose in the base frame (m, rad)
============== ========================== ==================================================

``ros-sim`` runs deconav's simulator as a robot: it publishes ``/clock`` (sets ``/use_sim_time``),
``/odom``, ``/tf`` (``odom -> base_link``), ``/scan`` (frame ``base_link``) and, at the start of
each episode of a seeded suite, the goal; it follows ``/cmd_vel``. It steps in lockstep: after
each scan it waits for the answering command (up to ``--cmd-timeout`` s of wall time, else it
steps with zero), so the episodes are those of ``deconav eval`` whatever the machine's load.

rospy comes from the system (Debian's ``python3-rospy``, or a ROS distribution), not from the
project's virtual environment: when ``import rospy`` fails, :func:`import_rospy` appends the
system's ``dist-packages`` (``DECONAV_ROS_PYTHONPATH``, default ``/usr/lib/python3/dist-packages``)
to the *end* of ``sys.path``, so the environment's own packages still win.
"""

from __future__ import annotations

import json
import math
import os
import sys
import threading
from pathlib import Path

import numpy as np

from deconav.errors import DecoNavError

ROS_PYTHONPATH = "/usr/lib/python3/dist-packages"


def import_rospy():
    """``rospy``, from the environment or else from the system's ROS packages."""
    try:
        import rospy
    except ImportError:
        extra = os.environ.get("DECONAV_ROS_PYTHONPATH", ROS_PYTHONPATH)
        for p in extra.split(os.pathsep):
            if p and p not in sys.path:
                sys.path.append(p)
        try:
            import rospy
        except ImportError as exc:
            raise DecoNavError(
                f"rospy: not importable ({exc}); install ROS 1 (Debian: apt-get install ros-core "
                "python3-rospy python3-sensor-msgs python3-nav-msgs python3-geometry-msgs "
                "python3-tf2-msgs python3-rosgraph-msgs, or scripts/setup.sh) or set "
                "DECONAV_ROS_PYTHONPATH"
            ) from None
    return rospy


def _yaw(q) -> float:
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def run_node(model: str, scenario: str | None = None, backend: str = "auto") -> int:
    """``deconav ros-node``: drive the robot until shutdown."""
    rospy = import_rospy()
    from geometry_msgs.msg import PoseStamped, Twist
    from nav_msgs.msg import Odometry as OdometryMsg
    from sensor_msgs.msg import LaserScan as LaserScanMsg

    from deconav.deploy.loop import NavigatorLoop
    from deconav.deploy.navigator import Navigator, Odometry
    from deconav.deploy.scan import LaserScan

    rospy.init_node("deconav_navigator", disable_signals=False)
    laser = tuple(float(rospy.get_param(f"~laser_{k}", 0.0)) for k in ("x", "y", "yaw"))
    nav = Navigator(model, scenario, backend=backend, laser_pose=laser)
    nav.warm_up()
    rate = float(rospy.get_param("~control_rate", 1.0 / nav.period))
    nav.max_age = float(rospy.get_param("~max_age", 2.5 * nav.period))
    loop = NavigatorLoop(nav)
    pub = rospy.Publisher(rospy.get_param("~cmd_topic", "/cmd_vel"), Twist, queue_size=1)

    # The timer and the scan callback run on their own threads; after the final zero at
    # shutdown nothing else may be sent (rospy closes the topic under a late publish).
    sending, stopped = threading.Lock(), False

    def send(cmd, final: bool = False) -> None:
        nonlocal stopped
        with sending:
            if cmd is None or stopped:
                return
            stopped = final
            t = Twist()
            t.linear.x, t.angular.z = cmd
            try:
                pub.publish(t)
            except rospy.ROSException:  # closed by a shutdown that came from elsewhere
                stopped = True

    def on_scan(msg) -> None:
        scan = LaserScan(np.asarray(msg.ranges, dtype=np.float64), msg.angle_min,
                         msg.angle_increment, msg.range_min, msg.range_max,
                         msg.header.stamp.to_sec())  # fmt: skip
        send(loop.on_scan(scan, rospy.Time.now().to_sec()))
        if nav.status != "driving":
            rospy.logdebug_throttle(1.0, f"deconav: stopped: {nav.status} ({nav.reason})")

    def on_odom(msg) -> None:
        p, tw = msg.pose.pose, msg.twist.twist
        loop.on_odometry(Odometry(p.position.x, p.position.y, _yaw(p.orientation),
                                  tw.linear.x, tw.angular.z, msg.header.stamp.to_sec()))  # fmt: skip

    def on_goal(msg) -> None:
        loop.on_goal(msg.pose.position.x, msg.pose.position.y)

    rospy.Subscriber(rospy.get_param("~odom_topic", "/odom"), OdometryMsg, on_odom, queue_size=1)
    rospy.Subscriber(rospy.get_param("~goal_topic", "/move_base_simple/goal"), PoseStamped,
                     on_goal, queue_size=1)  # fmt: skip
    rospy.Subscriber(rospy.get_param("~scan_topic", "/scan"), LaserScanMsg, on_scan,
                     queue_size=1, buff_size=1 << 20)  # fmt: skip
    rospy.Timer(rospy.Duration(1.0 / rate), lambda _: send(loop.on_tick(rospy.Time.now().to_sec())))
    rospy.on_shutdown(lambda: send((0.0, 0.0), final=True))
    rospy.loginfo(f"deconav: {nav.policy.path} driving at {rate:g} Hz")
    rospy.spin()
    return 0


def run_sim(
    scenario: str,
    episodes: int = 20,
    seed: int = 0,
    out: str | None = None,
    beams: int | None = None,
    cmd_timeout: float = 2.0,
) -> int:
    """``deconav ros-sim``: a seeded episode suite of ``scenario`` over ROS, then exit."""
    rospy = import_rospy()
    from geometry_msgs.msg import PoseStamped, TransformStamped, Twist
    from nav_msgs.msg import Odometry as OdometryMsg
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import LaserScan as LaserScanMsg
    from tf2_msgs.msg import TFMessage

    from deconav.envs.core import COLLISION, SUCCESS, TIMEOUT
    from deconav.envs.scenario import load_scenario
    from deconav.sim import BatchSim

    if episodes < 1:
        raise DecoNavError(f"--episodes {episodes}: must be at least 1")
    world = load_scenario(scenario).world
    if beams is not None:
        import dataclasses

        world = dataclasses.replace(world, lidar=dataclasses.replace(world.lidar, beams=beams))
    sim = BatchSim(world, 1, seed=seed)
    dt, lidar = world.episode.dt, world.lidar
    rospy.set_param("/use_sim_time", True)
    rospy.init_node("deconav_sim", disable_signals=False)
    clock = rospy.Publisher("/clock", Clock, queue_size=10)
    odom_pub = rospy.Publisher("/odom", OdometryMsg, queue_size=10)
    scan_pub = rospy.Publisher("/scan", LaserScanMsg, queue_size=10)
    tf_pub = rospy.Publisher("/tf", TFMessage, queue_size=10)
    goal_pub = rospy.Publisher("/move_base_simple/goal", PoseStamped, queue_size=1, latch=True)
    got = threading.Event()
    latest = [0.0, 0.0]

    def on_cmd(msg) -> None:
        latest[:] = msg.linear.x, msg.angular.z
        got.set()

    rospy.Subscriber("/cmd_vel", Twist, on_cmd, queue_size=10)
    t = [1.0]  # sim time (s), monotonic over the episodes

    def publish() -> None:
        stamp = rospy.Time.from_sec(t[0])
        clock.publish(Clock(clock=stamp))
        x, y, th = sim.pose[0]
        qz, qw = math.sin(th / 2), math.cos(th / 2)
        o = OdometryMsg()
        o.header.stamp, o.header.frame_id, o.child_frame_id = stamp, "odom", "base_link"
        o.pose.pose.position.x, o.pose.pose.position.y = x, y
        o.pose.pose.orientation.z, o.pose.pose.orientation.w = qz, qw
        o.twist.twist.linear.x, o.twist.twist.angular.z = sim.vel[0]
        tf = TransformStamped()
        tf.header.stamp, tf.header.frame_id, tf.child_frame_id = stamp, "odom", "base_link"
        tf.transform.translation.x, tf.transform.translation.y = x, y
        tf.transform.rotation.z, tf.transform.rotation.w = qz, qw
        s = LaserScanMsg()
        s.header.stamp, s.header.frame_id = stamp, "base_link"
        s.angle_min, s.angle_increment = 0.0, 2.0 * math.pi / lidar.beams
        s.angle_max = s.angle_increment * (lidar.beams - 1)
        s.scan_time, s.range_min, s.range_max = dt, lidar.range_min, lidar.range_max
        r = sim.ranges[0].astype(np.float64)
        r[r >= lidar.range_max] = math.inf
        s.ranges = r.tolist()
        got.clear()
        odom_pub.publish(o)
        tf_pub.publish(TFMessage(transforms=[tf]))
        scan_pub.publish(s)

    names = {SUCCESS: "success", COLLISION: "collision", TIMEOUT: "timeout"}
    rows = []
    _wait_for_subscribers(rospy, [scan_pub, odom_pub, goal_pub])
    for k in range(episodes):
        sim.seed_env(0, seed + k)
        sim.reset()
        g = PoseStamped()
        g.header.stamp, g.header.frame_id = rospy.Time.from_sec(t[0]), "odom"
        g.pose.position.x, g.pose.position.y = sim.goal[0]
        g.pose.orientation.w = 1.0
        goal_pub.publish(g)
        _wall_sleep(0.3)  # the goal before the first scan (separate connections)
        while not rospy.is_shutdown():
            publish()
            if not got.wait(cmd_timeout):
                latest[:] = 0.0, 0.0
            sim.step(np.array([latest]))
            t[0] += dt
            if sim.collided[0] or sim.reached[0] or sim.truncated[0]:
                break
        code = SUCCESS if sim.reached[0] else COLLISION if sim.collided[0] else TIMEOUT
        rows.append({"seed": seed + k, "outcome": names[code], "steps": int(sim.steps[0])})
        print(json.dumps(rows[-1]), flush=True)
    if out:
        Path(out).write_text(json.dumps({"scenario": scenario, "episodes": rows}, indent=1))
    rospy.signal_shutdown("suite done")
    return 0


def _wall_sleep(seconds: float) -> None:
    import time

    time.sleep(seconds)


def _wait_for_subscribers(rospy, pubs, timeout: float = 120.0) -> None:
    """Wait (wall time) until every publisher has a subscriber: the node is up."""
    import time

    end = time.monotonic() + timeout
    while time.monotonic() < end and not rospy.is_shutdown():
        if all(p.get_num_connections() > 0 for p in pubs):
            return
        time.sleep(0.05)
    raise DecoNavError(f"ros-sim: no subscriber to {pubs[0].name} after {timeout:g} s")
