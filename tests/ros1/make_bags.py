#!/usr/bin/python3
"""Bags for the live-node tests, cut from a recording with python3-rosbag (messages copied raw,
so nothing but the listed changes differs from the original).

  make_bags.py crop IN OUT SECONDS [--stop TOPIC AT_S]
      the first SECONDS of IN (record time); with --stop, TOPIC has no message after AT_S.
  make_bags.py imu-faults IN OUT SECONDS IMU_TOPIC DUPLICATES SWAPS
      the first SECONDS, with DUPLICATES IMU messages sent twice (the copy 1 us later, same
      stamp) and SWAPS pairs of consecutive IMU messages whose header stamps are exchanged (the
      second of each pair then arrives out of order). Spread evenly over the second half.
Prints a JSON line with what it wrote.
"""
import json
import sys

import rosbag
import rospy


def crop(inp, out, seconds, stop=None):
    n = 0
    with rosbag.Bag(inp) as b, rosbag.Bag(out, "w") as o:
        t0 = b.get_start_time()
        for topic, raw, t in b.read_messages(raw=True):
            rel = t.to_sec() - t0
            if rel >= seconds:
                break
            if stop and topic == stop[0] and rel >= stop[1]:
                continue
            o.write(topic, raw, t, raw=True)
            n += 1
    print(json.dumps({"messages": n}))


def imu_faults(inp, out, seconds, imu, duplicates, swaps):
    with rosbag.Bag(inp) as b:
        t0 = b.get_start_time()
        msgs = [(topic, m, t) for topic, m, t in b.read_messages()
                if t.to_sec() - t0 < seconds]
    imu_idx = [i for i, (topic, _, _) in enumerate(msgs) if topic == imu]
    half = imu_idx[len(imu_idx) // 2:]
    step = max(4, len(half) // (duplicates + swaps + 1))
    marks = half[::step][:duplicates + swaps]
    dup, swp = set(marks[:duplicates]), marks[duplicates:]
    # Swap the stamps of each marked IMU message and the next IMU message.
    for i in swp:
        j = imu_idx[imu_idx.index(i) + 1]
        a, c = msgs[i][1], msgs[j][1]
        a.header.stamp, c.header.stamp = c.header.stamp, a.header.stamp
    n = 0
    with rosbag.Bag(out, "w") as o:
        for i, (topic, m, t) in enumerate(msgs):
            o.write(topic, m, t)
            n += 1
            if i in dup:
                o.write(topic, m, t + rospy.Duration(0, 1000))
                n += 1
    print(json.dumps({"messages": n, "duplicates": len(dup), "swaps": len(swp)}))


def main():
    a = sys.argv[1:]
    if a and a[0] == "crop" and len(a) in (4, 7):
        stop = (a[5], float(a[6])) if len(a) == 7 and a[4] == "--stop" else None
        crop(a[1], a[2], float(a[3]), stop)
    elif a and a[0] == "imu-faults" and len(a) == 7:
        imu_faults(a[1], a[2], float(a[3]), a[4], int(a[5]), int(a[6]))
    else:
        sys.exit(__doc__)


if __name__ == "__main__":
    main()
