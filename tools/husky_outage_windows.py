#!/usr/bin/env python3
"""GPS outages placed at several points of the Husky drive (docs/husky.md, "Figures").

For each start s the deployment runs with the gps plugin's fixes withheld on [s, s + length] s
after the first fix, and the error at the end of the outage is the horizontal distance of
trajectory_enu.tum from the GPS track (interpolated) at s + length. One run without an outage
gives the ATE rmse of the same measure over the whole drive.

    tools/husky_outage_windows.py --superodom build/bin/superodom --gt gps.tum \
        [--config configs/husky_gps.json] [--starts 60,110,167.6,230,290] [--length 60]

gps.tum comes from `superodom gnss-track BAG --topic /fix --out gps.tum`; SUPERODOM_DATA must
point at the shared data folder.
"""
import argparse
import bisect
import json
import math
import os
import statistics
import subprocess
import sys
import tempfile


def read_tum_xy(path):
    rows = []
    with open(path) as f:
        for line in f:
            if line.startswith('#') or not line.strip():
                continue
            v = line.split()
            rows.append((float(v[0]), float(v[1]), float(v[2])))
    return rows


def horizontal_errors(est, gt):
    """(t - t_first_fix, |p_est - p_gps|) for every estimate inside the GPS track's span."""
    times = [g[0] for g in gt]
    out = []
    for t, x, y in est:
        if t < times[0] or t > times[-1]:
            continue
        j = max(1, bisect.bisect_left(times, t))
        a, b = gt[j - 1], gt[j]
        u = (t - a[0]) / (b[0] - a[0]) if b[0] > a[0] else 0.0
        out.append((t - times[0], math.hypot(x - (a[1] + u * (b[1] - a[1])),
                                             y - (a[2] + u * (b[2] - a[2])))))
    return out


def run(superodom, config, outage, workdir, name):
    cfg = json.loads(json.dumps(config))
    gps = [p for p in cfg['plugins'] if p['library'] == 'gps']
    if len(gps) != 1:
        sys.exit('husky_outage_windows: the deployment must have exactly one gps plugin')
    if outage:
        gps[0].setdefault('params', {})
        gps[0]['params']['outage_start_s'], gps[0]['params']['outage_end_s'] = outage
    path = os.path.join(workdir, name + '.json')
    with open(path, 'w') as f:
        json.dump(cfg, f)
    out = os.path.join(workdir, name)
    r = subprocess.run([superodom, 'run', path, '--quiet', '--out', out],
                       stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    if r.returncode != 0:
        sys.exit('husky_outage_windows: superodom run failed (%s):\n%s' % (name, r.stderr[-2000:]))
    return read_tum_xy(os.path.join(out, 'trajectory_enu.tum'))


def main():
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--superodom', required=True)
    ap.add_argument('--gt', required=True, help='GPS track (TUM, local ENU)')
    ap.add_argument('--config', default='configs/husky_gps.json')
    ap.add_argument('--starts', default='60,110,167.6,230,290')
    ap.add_argument('--length', type=float, default=60.0)
    a = ap.parse_args()
    with open(a.config) as f:
        config = json.load(f)
    gt = read_tum_xy(a.gt)
    starts = [float(s) for s in a.starts.split(',')]
    with tempfile.TemporaryDirectory() as tmp:
        e = horizontal_errors(run(a.superodom, config, None, tmp, 'no_outage'), gt)
        print('no outage: rmse %.3f m over %d poses' %
              (math.sqrt(sum(x * x for _, x in e) / len(e)), len(e)))
        ends = []
        for s in starts:
            end = s + a.length
            e = horizontal_errors(run(a.superodom, config, (s, end), tmp, 'outage_%g' % s), gt)
            at_end = min(e, key=lambda p: abs(p[0] - end))[1]
            ends.append(at_end)
            print('outage [%.1f, %.1f] s: error at its end %.2f m' % (s, end, at_end))
        print('median error at the outage end: %.2f m' % statistics.median(ends))


if __name__ == '__main__':
    main()
