#!/usr/bin/python3
"""Test subscriber for the live node: records /odometry (one CSV line per message: header stamp
[ns], position, orientation, the pose and twist covariance diagonals, the wall-clock receipt
[ns]) and every /diagnostics status that is not OK (one JSON object per line). Prints "ready"
once subscribed and writes everything out on SIGINT/SIGTERM.

usage: record_topics.py OUT_DIR [ODOMETRY_TOPIC]
"""
import json
import os
import signal
import sys
import time

import rospy
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry, Path
from sensor_msgs.msg import PointCloud2


def main():
    out_dir = sys.argv[1]
    topic = sys.argv[2] if len(sys.argv) > 2 else "/odometry"
    rospy.init_node("superodom_test_recorder", anonymous=True, disable_signals=True)
    odom = open(os.path.join(out_dir, "odometry.csv"), "w")
    diag = open(os.path.join(out_dir, "diagnostics.jsonl"), "w")
    counts = {"path": 0, "path_poses": 0, "diagnostics": 0, "registered_scan": 0,
              "registered_scan_points": 0, "local_map": 0}

    def on_odom(m):
        if odom.closed:
            return
        p, q = m.pose.pose.position, m.pose.pose.orientation
        pc, tc = m.pose.covariance, m.twist.covariance
        odom.write("%d,%.9f,%.9f,%.9f,%.9f,%.9f,%.9f,%.9f,%s,%s,%s,%s,%d\n" % (
            m.header.stamp.to_nsec(), p.x, p.y, p.z, q.x, q.y, q.z, q.w,
            ";".join("%.6g" % pc[7 * i] for i in range(6)),
            ";".join("%.6g" % tc[7 * i] for i in range(6)),
            m.header.frame_id, m.child_frame_id, time.time_ns()))

    def on_diag(m):
        if diag.closed:
            return
        counts["diagnostics"] += 1
        for s in m.status:
            if s.level != 0:
                diag.write(json.dumps({"name": s.name, "level": int(s.level), "message": s.message,
                                       "values": {kv.key: kv.value for kv in s.values}}) + "\n")

    def on_path(m):
        counts["path"] += 1
        counts["path_poses"] = len(m.poses)

    def on_cloud(name):
        def cb(m):
            counts[name] += 1
            if name == "registered_scan":
                counts["registered_scan_points"] += m.width * m.height
        return cb

    rospy.Subscriber(topic, Odometry, on_odom, queue_size=100000, tcp_nodelay=True)
    # The LiDAR plugin's products (instance "lio" in configs/sim_lio.json and sim_full.json).
    rospy.Subscriber("/superodom/lio/registered_scan", PointCloud2, on_cloud("registered_scan"),
                     queue_size=100)
    rospy.Subscriber("/superodom/lio/local_map", PointCloud2, on_cloud("local_map"), queue_size=10)
    rospy.Subscriber("/diagnostics", DiagnosticArray, on_diag, queue_size=1000)
    rospy.Subscriber("/superodom/path", Path, on_path, queue_size=10)
    stop = []
    signal.signal(signal.SIGINT, lambda *a: stop.append(1))
    signal.signal(signal.SIGTERM, lambda *a: stop.append(1))
    print("ready", flush=True)
    while not stop:
        time.sleep(0.05)
    rospy.signal_shutdown("done")
    odom.close()
    diag.close()
    with open(os.path.join(out_dir, "counts.json"), "w") as f:
        json.dump(counts, f)
    print("recorded", flush=True)


if __name__ == "__main__":
    main()
