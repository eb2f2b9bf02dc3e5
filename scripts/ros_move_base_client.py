#!/usr/bin/env python3
"""Sends one move_base goal with actionlib's SimpleActionClient and prints
the result: a ROS client that nobody in this project wrote, used by
crates/cli/tests/ros.rs against `gpomcp sim-ros`.

    ros_move_base_client.py X Y YAW [--frame map] [--timeout 30]

Prints `result: <STATE> <text>` and exits 0 when the goal SUCCEEDED, 2 when
it ended otherwise, 3 when no server answered in time.
"""
import argparse
import math
import sys

import actionlib
import rospy
from actionlib_msgs.msg import GoalStatus
from move_base_msgs.msg import MoveBaseAction, MoveBaseGoal

NAMES = {getattr(GoalStatus, n): n for n in dir(GoalStatus) if n.isupper()}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("x", type=float)
    ap.add_argument("y", type=float)
    ap.add_argument("yaw", type=float)
    ap.add_argument("--frame", default="map")
    ap.add_argument("--timeout", type=float, default=30.0)
    a = ap.parse_args(rospy.myargv()[1:])
    rospy.init_node("gpomcp_move_base_client", anonymous=True, disable_signals=True)
    client = actionlib.SimpleActionClient("move_base", MoveBaseAction)
    if not client.wait_for_server(rospy.Duration(a.timeout)):
        print("result: NO_SERVER within %.1f s" % a.timeout)
        return 3
    goal = MoveBaseGoal()
    goal.target_pose.header.frame_id = a.frame
    goal.target_pose.header.stamp = rospy.Time.now()
    goal.target_pose.pose.position.x = a.x
    goal.target_pose.pose.position.y = a.y
    goal.target_pose.pose.orientation.z = math.sin(a.yaw / 2.0)
    goal.target_pose.pose.orientation.w = math.cos(a.yaw / 2.0)
    client.send_goal(goal)
    if not client.wait_for_result(rospy.Duration(a.timeout)):
        print("result: NO_RESULT within %.1f s" % a.timeout)
        return 3
    state = client.get_state()
    print("result: %s %s" % (NAMES.get(state, state), client.get_goal_status_text()))
    return 0 if state == GoalStatus.SUCCEEDED else 2


if __name__ == "__main__":
    sys.exit(main())
