"""send_trajectory: send a reference to the impedance controller.

  send_trajectory 0.3,-0.2,0.25@3.0 [0,0,0@6.0 ...] [--namespace /shoulder] [--wait 10]

Each waypoint is theta_x,theta_y,theta_z [rad] @ time_from_start [s]. The message is latched
(reliable, transient local), stamped zero (the controller starts it at its current sample) and
the tool waits until a controller subscription is matched before publishing.
"""
from __future__ import annotations

import argparse
import math
import sys
import time

from shoulder_kinematics import contract
from shoulder_kinematics.rotation import AXES


def parse_waypoint(text: str):
    try:
        pos, t = text.split('@')
        vals = [float(x) for x in pos.split(',')]
        t = float(t)
    except ValueError:
        raise argparse.ArgumentTypeError(f'{text!r}: expected theta_x,theta_y,theta_z@time')
    if len(vals) != 3 or not all(math.isfinite(v) for v in vals + [t]) or t < 0.0:
        raise argparse.ArgumentTypeError(f'{text!r}: need three finite angles and a time >= 0')
    return vals, t


def build_message(waypoints):
    from builtin_interfaces.msg import Duration
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
    msg = JointTrajectory()
    msg.joint_names = list(AXES)
    for vals, t in waypoints:
        p = JointTrajectoryPoint()
        p.positions = vals
        ns = int(round(t * 1e9))
        p.time_from_start = Duration(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)
        msg.points.append(p)
    return msg


def main(argv=None):
    ap = argparse.ArgumentParser(prog='send_trajectory', description=__doc__.split('\n')[1],
                                 formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    ap.add_argument('waypoints', nargs='+', type=parse_waypoint,
                    help='theta_x,theta_y,theta_z@time_from_start (rad, s)')
    ap.add_argument('--namespace', default=contract.DEFAULT_NAMESPACE,
                    help='namespace of the controller (the nodes\' default namespace)')
    ap.add_argument('--wait', type=float, default=10.0,
                    help='seconds to wait for a controller')
    args, ros_args = ap.parse_known_args(argv if argv is not None else sys.argv[1:])
    times = [t for _, t in args.waypoints]
    if any(b <= a for a, b in zip(times, times[1:])):
        ap.error('waypoint times must increase')
    import rclpy
    from trajectory_msgs.msg import JointTrajectory

    from shoulder_kinematics import ros_interface as ri
    rclpy.init(args=['send_trajectory'] + ros_args)
    try:
        node = rclpy.create_node('send_trajectory', namespace=args.namespace)
        pub = node.create_publisher(JointTrajectory, contract.REFERENCE, ri.REFERENCE_QOS)
        deadline = time.monotonic() + args.wait
        while pub.get_subscription_count() == 0:
            if time.monotonic() > deadline:
                print(f'send_trajectory: no subscriber on {pub.topic_name} after {args.wait:g} s',
                      file=sys.stderr)
                return 1
            rclpy.spin_once(node, timeout_sec=0.05)
        pub.publish(build_message(args.waypoints))
        # give the reliable transport a moment to deliver before the process exits
        end = time.monotonic() + 0.5
        while time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.05)
        print(f'send_trajectory: sent {len(args.waypoints)} waypoint(s) on {pub.topic_name}')
        return 0
    finally:
        rclpy.shutdown()


if __name__ == '__main__':
    sys.exit(main())
