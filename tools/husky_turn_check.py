#!/usr/bin/env python3
"""Heading change between straights of the Husky drive: gyro and wheels against the GPS course.

For every pair of consecutive straight stretches (wheel speed > 0.5 m/s and |yaw rate| < 0.04
rad/s for at least 8 s), compares
  - the GPS course change: the direction of a least-squares line through the fixes of each
    straight (ENU, from `superodom gnss-track`), with its standard deviation from the line fit;
  - the gyro's heading change: the yaw-axis rate (IMU y = base z) minus the bias measured at the
    stop at 236.6-246.8 s (-0.27 mrad/s), integrated, averaged over each straight;
  - the wheels' heading change: the odometry twist's yaw rate (0.3 s late, docs/husky.md),
    integrated the same way;
  - the IMU's own attitude output (the quaternion of /imu/data, magnetometer-aided): the yaw of
    base_link through the launch file's mounting (base_link to imu_link: yaw -pi/2, roll +pi/2),
    unwrapped and averaged the same way. It is an absolute heading, not an integrated rate.
A skid-steer base does not crab on a straight, so its course there is its heading: the three
changes should agree within the course fit's standard deviation. The script prints them per turn,
the rms residuals, and the method-of-moments angle random walk per turned angle that the
residuals imply, E[r^2] = q^2 |turned| + sd_a^2 + sd_b^2.

Usage: tools/husky_turn_check.py DATA_DIR GPS_TUM
  DATA_DIR  ../shared/data/robot_localization_husky_test1 (imu.csv, wheel_odom.csv)
  GPS_TUM   superodom gnss-track DATA_DIR/test1.bag --topic /fix --out GPS_TUM
"""
import bisect
import math
import os
import sys

WHEEL_LAG_S = 0.3
GYRO_BIAS = -0.27e-3  # [rad/s], yaw axis, at the stop


def read_csv(path, cols):
    rows = []
    with open(path) as f:
        for line in f:
            if line.startswith('#'):
                continue
            v = line.split(',')
            rows.append(tuple(float(v[c]) for c in cols))
    return rows


def integrate(samples, bias):
    """Cumulative heading [rad] and cumulative |turned| [rad] at the sample times."""
    t = [s[0] for s in samples]
    h = [0.0]
    a = [0.0]
    for k in range(1, len(samples)):
        dt = samples[k][0] - samples[k - 1][0]
        w = 0.5 * (samples[k][1] + samples[k - 1][1]) - bias
        h.append(h[-1] + w * dt)
        a.append(a[-1] + abs(w) * dt)
    return t, h, a


def matmul(a, b):
    return [[sum(a[i][k] * b[k][j] for k in range(3)) for j in range(3)] for i in range(3)]


def ahrs_heading(samples):
    """Yaw of base_link [rad], unwrapped, and cumulative |change| from (t, qx, qy, qz, qw)."""
    # R_base_imu = Rz(-pi/2) Rx(+pi/2) (ROS rpy order); R_W_base = R_W_imu R_base_imu^T.
    r_imu_base = [[0.0, -1.0, 0.0], [0.0, 0.0, 1.0], [-1.0, 0.0, 0.0]]
    t, h, a = [], [], []
    for ts, x, y, z, w in samples:
        r_w_imu = [[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                   [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                   [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]]
        r = matmul(r_w_imu, r_imu_base)
        yaw = math.atan2(r[1][0], r[0][0])
        if h:
            yaw = h[-1] + wrap(yaw - h[-1])
            a.append(a[-1] + abs(yaw - h[-1]))
        else:
            a.append(0.0)
        t.append(ts)
        h.append(yaw)
    return t, h, a


def interp(t, y, x):
    j = min(max(1, bisect.bisect_left(t, x)), len(t) - 1)
    u = (x - t[j - 1]) / (t[j] - t[j - 1])
    return y[j - 1] + u * (y[j] - y[j - 1])


def wrap(a):
    return (a + math.pi) % (2 * math.pi) - math.pi


def main():
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    data, gps_tum = sys.argv[1], sys.argv[2]
    gps = []
    with open(gps_tum) as f:
        for line in f:
            if line.startswith('#'):
                continue
            v = line.split()
            gps.append((float(v[0]), float(v[1]), float(v[2])))
    t0 = gps[0][0]
    # wheel_odom.csv: t_header, t_bag, x, y, z, qx, qy, qz, qw, vx, vy, vz, wx, wy, wz
    wheel = [(t - WHEEL_LAG_S, v, w)
             for t, v, w in read_csv(os.path.join(data, 'wheel_odom.csv'), (0, 9, 14))]
    # imu.csv: t_header, t_bag, qx, qy, qz, qw, wx, wy, wz, ax, ay, az
    gyro = read_csv(os.path.join(data, 'imu.csv'), (0, 7))
    sensors = {
        'gyro': integrate(gyro, GYRO_BIAS),
        'wheel': integrate([(t, w) for t, _, w in wheel], 0.0),
        'ahrs': ahrs_heading(read_csv(os.path.join(data, 'imu.csv'), (0, 2, 3, 4, 5))),
    }

    straights, run = [], []
    for t, v, w in wheel:
        if abs(w) < 0.04 and v > 0.5:
            run.append(t)
            continue
        if run and run[-1] - run[0] >= 8.0:
            straights.append((run[0] + 1.0, run[-1] - 1.0))
        run = []

    stretches = []  # (start, end, course, course sd, {sensor: (heading, turned)})
    for a, b in straights:
        pts = [g for g in gps if a <= g[0] <= b]
        n = len(pts)
        if n < 8:
            continue
        mt = sum(p[0] for p in pts) / n
        stt = sum((p[0] - mt) ** 2 for p in pts)
        ve = sum((p[0] - mt) * p[1] for p in pts) / stt
        vn = sum((p[0] - mt) * p[2] for p in pts) / stt
        course = math.atan2(vn, ve)
        me = sum(p[1] for p in pts) / n
        mn = sum(p[2] for p in pts) / n
        cross = [-(p[1] - me) * math.sin(course) + (p[2] - mn) * math.cos(course) for p in pts]
        rms = math.sqrt(sum(c * c for c in cross) / (n - 2))
        length = math.hypot(ve, vn) * (pts[-1][0] - pts[0][0])
        course_sd = rms * math.sqrt(12.0 / n) / length
        ts = [a + (b - a) * k / 50.0 for k in range(51)]
        means = {}
        for name, (t, h, turned) in sensors.items():
            means[name] = (sum(interp(t, h, x) for x in ts) / 51.0,
                           sum(interp(t, turned, x) for x in ts) / 51.0)
        stretches.append((a - t0, b - t0, course, course_sd, means))

    print('between straights [s]  GPS dpsi | gyro dpsi  r_gyro | wheel dpsi  r_wheel | '
          'ahrs dpsi  r_ahrs | turned [rad]  course sd a/b')
    res = {name: [] for name in sensors}
    moments = {name: [0.0, 0.0] for name in sensors}
    for s1, s2 in zip(stretches, stretches[1:]):
        row = []
        for name in sensors:
            d_sensor = s2[4][name][0] - s1[4][name][0]
            d_gps = d_sensor + wrap((s2[2] - s1[2]) - d_sensor)  # the GPS branch nearest
            r = d_sensor - d_gps
            turned = s2[4][name][1] - s1[4][name][1]
            res[name].append(r)
            moments[name][0] += r * r - s1[3] ** 2 - s2[3] ** 2
            moments[name][1] += turned
            row.append((d_gps, d_sensor, r, turned))
        print('%7.1f - %7.1f     %8.3f | %9.3f %7.3f | %10.3f %8.3f | %9.3f %7.3f | %8.2f  '
              '%10.3f %.3f' % (s1[1], s2[0], row[0][0], row[0][1], row[0][2], row[1][1],
                               row[1][2], row[2][1], row[2][2], row[0][3], s1[3], s2[3]))
    g, w = res['gyro'], res['wheel']
    n = len(g)
    mg, mw = sum(g) / n, sum(w) / n
    corr = sum((a - mg) * (b - mw) for a, b in zip(g, w)) / math.sqrt(
        sum((a - mg) ** 2 for a in g) * sum((b - mw) ** 2 for b in w))
    rms = lambda v: math.sqrt(sum(x * x for x in v) / len(v))
    print('turns %d: rms r_gyro %.3f rad, rms r_wheel %.3f rad, rms gyro - wheel %.3f rad, '
          'correlation of r_gyro and r_wheel %.2f' %
          (n, rms(g), rms(w), rms([a - b for a, b in zip(g, w)]), corr))
    print('rms r_ahrs %.3f rad (the IMU\'s magnetometer-aided attitude output)' % rms(res['ahrs']))
    for name in ('gyro', 'wheel'):
        num, den = moments[name]
        print('%s: implied angle random walk per turned angle q = %.3f rad/sqrt(rad)' %
              (name, math.sqrt(max(num, 0.0) / den)))


if __name__ == '__main__':
    main()
