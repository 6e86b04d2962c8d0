"""The control loop of a robot node, free of any ROS version: what ``deconav ros-node`` (ROS 1,
:mod:`deconav.deploy.ros`) wraps, and what a ROS 2 (rclpy) node would wrap the same way.

Messages come in from the middleware's threads (:meth:`on_scan`, :meth:`on_odometry`,
:meth:`on_goal`); a command goes out for every scan that is at least one control period newer
than the last commanded one (a scanner faster than the control rate is thinned to it), and the
watchdog (:meth:`on_tick`, called once per control period) sends zero while the scan or the
odometry is older than ``max_age``. Reaching the goal sends zero once and drops the goal.
"""

from __future__ import annotations

import threading

from deconav.deploy.navigator import GOAL_REACHED, Navigator, Odometry
from deconav.deploy.scan import LaserScan


class NavigatorLoop:
    """Pairs scans with odometry and goals, rate-limits, and stops on stale data.

    Args:
        navigator: the navigator that turns messages into commands.
        sync_wait: how long (s, wall) a scan waits for an odometry message at least as new as
            itself (the two come on separate topics, in either order).
    """

    def __init__(self, navigator: Navigator, sync_wait: float = 0.05):
        self.nav = navigator
        self.period = navigator.period
        self.sync_wait = sync_wait
        self._lock = threading.Condition()
        self._odom: Odometry | None = None
        self._goal: tuple[float, float] | None = None
        self._scan: LaserScan | None = None
        self._last_commanded: float | None = None
        self.stopped = True  # the last command sent was zero (or none was sent)

    def on_goal(self, x: float, y: float) -> None:
        """A new goal: a new episode for the navigator."""
        with self._lock:
            self._goal = (float(x), float(y))
            self.nav.reset()
            self._last_commanded = None

    def on_odometry(self, odom: Odometry) -> None:
        with self._lock:
            self._odom = odom
            self._lock.notify_all()

    def on_scan(self, scan: LaserScan, now: float) -> tuple[float, float] | None:
        """The command to send for this scan, or None (no goal, or within the period)."""
        with self._lock:
            self._scan = scan
            if self._goal is None:
                return None
            last = self._last_commanded
            if (
                last is not None
                and scan.stamp is not None
                and scan.stamp - last < 0.9 * self.period
            ):
                return None
            if scan.stamp is not None:
                self._lock.wait_for(
                    lambda: self._odom is not None and (self._odom.stamp or 0.0) >= scan.stamp - 1e-6,
                    timeout=self.sync_wait,
                )  # fmt: skip
            if self._odom is None:
                return None
            cmd = self.nav.command(scan, self._odom, self._goal, now=now)
            self._last_commanded = scan.stamp
            if self.nav.status == GOAL_REACHED:
                self._goal = None
            self.stopped = cmd == (0.0, 0.0)
            return cmd

    def on_tick(self, now: float) -> tuple[float, float] | None:
        """Zero while the scan or odometry is stale (or missing) with a goal set; else None."""
        with self._lock:
            if self._goal is None:
                return None
            stamps = [m.stamp if m is not None else None for m in (self._scan, self._odom)]
            stale = any(s is None or now - s > self.nav.max_age for s in stamps)
            if not stale:
                return None
            self.stopped = True
            return 0.0, 0.0
