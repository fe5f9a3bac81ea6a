#!/usr/bin/python3
"""Independent check of `superodom simulate` output with Debian's python3-rosbag.

Usage: check_bag_with_python_rosbag.py SUPERODOM_BIN WORK_DIR
For every scenario, simulates a short run, opens the bag with python3-rosbag (not with our own
C++ reader) and checks the topics, message types and rates, and that the images carry the
scenario's character (dark room dark, white wall flat) and that dust leaves returns near the
sensor.
"""
import os
import struct
import subprocess
import sys

import rosbag

BIN, WORK = sys.argv[1], sys.argv[2]
DURATION = 2.5
EXPECTED = {  # topic: (type, rate Hz)
    "/imu/data": ("sensor_msgs/Imu", 400.0),
    "/velodyne_points": ("sensor_msgs/PointCloud2", 10.0),
    "/camera/image_raw": ("sensor_msgs/Image", 20.0),
    "/ground_truth": ("geometry_msgs/PoseStamped", 400.0),
}
failures = []
passed = [0]


def check(cond, what):
    passed[0] += 1 if cond else 0
    if not cond:
        failures.append(what)
        print("FAIL:", what)


def image_stats(msg):
    data = msg.data if isinstance(msg.data, (bytes, bytearray)) else bytes(msg.data)
    n = len(data)
    mean = sum(data) / n
    # Gradient energy of the 4x4 block means (block averaging keeps sensor noise from
    # counting as texture): mean |B(x+1) - B(x)| along block rows.
    w, b = msg.step, 4
    grad, count = 0.0, 0
    for r in range(0, msg.height - b + 1, b * 2):
        blocks = []
        for c in range(0, msg.width - b + 1, b):
            blocks.append(sum(data[(r + i) * w + c + j] for i in range(b) for j in range(b)) / 16.0)
        for k in range(len(blocks) - 1):
            grad += abs(blocks[k + 1] - blocks[k])
            count += 1
    return mean, grad / count


def near_returns(msg):
    fields = {f.name: f.offset for f in msg.fields}
    step = msg.point_step
    data = bytes(msg.data)
    near, total = 0, 0
    for i in range(0, len(data), step * 7):
        x, y, z = struct.unpack_from("<fff", data, i + fields["x"])
        r = (x * x + y * y + z * z) ** 0.5
        total += 1
        near += 1 if r < 1.0 else 0
    return near / max(total, 1)


scenarios = subprocess.run([BIN, "simulate", "--list"], capture_output=True, text=True,
                           check=True).stdout
names = [line.split(":")[0] for line in scenarios.splitlines() if line and not line[0].isspace()]
check(set(["corridor", "dark_room", "white_wall", "stairwell", "dust", "courtyard"]) <= set(names),
      "scenario list: %s" % names)

for name in names:
    bag_path = os.path.join(WORK, name + ".bag")
    subprocess.run([BIN, "simulate", "--scenario", name, "--duration", str(DURATION), "--seed",
                    "7", "--camera-size", "320", "--out", bag_path], check=True,
                   stdout=subprocess.DEVNULL)
    with rosbag.Bag(bag_path) as bag:
        info = bag.get_type_and_topic_info().topics
        for topic, (typ, rate) in EXPECTED.items():
            check(topic in info, "%s: topic %s missing (has %s)" % (name, topic, sorted(info)))
            if topic not in info:
                continue
            check(info[topic].msg_type == typ, "%s: %s is %s" % (name, topic, info[topic].msg_type))
            count = info[topic].message_count
            check(abs(count - rate * DURATION) <= 0.1 * rate * DURATION + 1,
                  "%s: %s has %d messages, expected about %.0f" % (name, topic, count,
                                                                    rate * DURATION))
        means, grads, near = [], [], []
        for topic, msg, _ in bag.read_messages(topics=["/camera/image_raw"]):
            m, g = image_stats(msg)
            means.append(m)
            grads.append(g)
        for topic, msg, _ in bag.read_messages(topics=["/velodyne_points"]):
            near.append(near_returns(msg))
    mean = sum(means) / len(means)
    grad = sum(grads) / len(grads)
    print("%-11s mean %.1f gradient %.2f near-returns %.3f" % (name, mean, grad,
                                                               sum(near) / len(near)))
    if name == "dark_room":
        check(mean < 15, "dark_room: mean intensity %.1f should be low" % mean)
    elif name == "white_wall":
        check(grad < 2.0, "white_wall: gradient energy %.2f should be low" % grad)
    elif name == "dust":
        check(sum(near) / len(near) > 0.01, "dust: no spurious returns within 1 m of the sensor")
    elif name == "courtyard":
        check(grad > 3.0 and 40 < mean < 220, "courtyard: texture (grad %.2f, mean %.1f)" %
              (grad, mean))

print("%d passed, %d failed" % (passed[0], len(failures)))
sys.exit(1 if failures else 0)
