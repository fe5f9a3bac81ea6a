#!/usr/bin/env python3
"""The VIO's factors as submitted to the core, against the ground truth.

Input: the log of `superodom run CONFIG --verbose ...` (the plugin prints every submitted factor,
and the image-time factor before it is moved onto the LiDAR stamps, see visual_odometry.cpp
factorLine) and the simulator's ground truth (TUM, T_W_B). Optionally the trajectories of two
runs A and B of the same bag (e.g. sim_lio and sim_full), to see whether the factors pull B's
relative motion away from A's.

Per factor: error e = [t - t_gt (in B0) [m], Log(R_gt^T R) [rad]], NEES e^T C^-1 e, along-motion
error and sigma. Summary: mean NEES after and before retiming, per component the mean/sd of
e_k/sigma_k, the lag-1 correlation of consecutive factors, the conditional sigma 1/sqrt(L_kk)
(L = C^-1: the information on component k when the others are known) with the rms of the
information-weighted error (L e)_k / L_kk over it, and the scale error (sum of along-motion
errors / distance) per half of the run. With A and B: per component the slope and correlation
of (B's relative-motion error - A's) against the factor's error over the same interval, and the
rms of A's and B's relative-motion errors.
Usage: tools/factor_errors.py RUN.log GT.tum [A.tum B.tum] [--list] [--max-sigma M (0.5)]"""
import bisect, math, sys


def load(p):
    return [list(map(float, l.split())) for l in open(p) if l.strip() and not l.startswith('#')]


def qmul(a, b):
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return [aw * bx + ax * bw + ay * bz - az * by, aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw, aw * bw - ax * bx - ay * by - az * bz]


def qconj(q):
    return [-q[0], -q[1], -q[2], q[3]]


def qrot(q, v):
    return qmul(qmul(q, [v[0], v[1], v[2], 0.0]), qconj(q))[:3]


def qlog(q):
    if q[3] < 0:
        q = [-c for c in q]
    s = math.sqrt(q[0] ** 2 + q[1] ** 2 + q[2] ** 2)
    if s < 1e-12:
        return [2 * c for c in q[:3]]
    a = 2 * math.atan2(s, q[3])
    return [a * c / s for c in q[:3]]


def inverse(A):
    n = len(A)
    M = [A[i][:] + [float(i == j) for j in range(n)] for i in range(n)]
    for c in range(n):
        p = max(range(c, n), key=lambda r: abs(M[r][c]))
        M[c], M[p] = M[p], M[c]
        pv = M[c][c]
        M[c] = [v / pv for v in M[c]]
        for r in range(n):
            if r != c:
                f = M[r][c]
                M[r] = [M[r][k] - f * M[c][k] for k in range(2 * n)]
    return [row[n:] for row in M]


class Trajectory:
    def __init__(self, path):
        self.rows = load(path)
        self.t = [r[0] for r in self.rows]

    def pose(self, t):
        j = min(bisect.bisect_left(self.t, t - 1e-7), len(self.rows) - 1)
        if j > 0 and abs(self.t[j - 1] - t) < abs(self.t[j] - t):
            j -= 1
        return self.rows[j][1:4], self.rows[j][4:8]

    def relative(self, ta, tb):
        """T_Ba_Bb: translation in Ba [m], rotation (x, y, z, w)."""
        pa, qa = self.pose(ta)
        pb, qb = self.pose(tb)
        return qrot(qconj(qa), [pb[i] - pa[i] for i in range(3)]), qmul(qconj(qa), qb)

    def error(self, G, ta, tb):
        t, q = self.relative(ta, tb)
        tg, qg = G.relative(ta, tb)
        return [t[i] - tg[i] for i in range(3)] + qlog(qmul(qconj(qg), q))


def parse(path):
    """[(before retiming or None, factor)] with factor = (t0 [s], t1 [s], t, q, C)."""
    out, pre = [], None
    for line in open(path):
        k = line.find('visual: factor ')
        if k < 0:
            continue
        rest = line[k + len('visual: factor '):].split()
        before = rest[:2] == ['before', 'retiming']
        v = rest[2:] if before else rest
        x = list(map(float, v[2:]))
        f = (int(v[0]) * 1e-9, int(v[1]) * 1e-9, x[0:3], x[3:7],
             [x[7 + 6 * i:13 + 6 * i] for i in range(6)])
        if before:
            pre = f
        else:
            out.append((pre, f))
            pre = None
    return out


def factor_error(G, f):
    ta, tb, t, q, C = f
    tg, qg = G.relative(ta, tb)
    e = [t[i] - tg[i] for i in range(3)] + qlog(qmul(qconj(qg), q))
    L = inverse(C)
    nees = sum(e[i] * L[i][j] * e[j] for i in range(6) for j in range(6))
    d = math.sqrt(sum(c * c for c in tg))
    u = [c / d for c in tg] if d > 1e-3 else [1.0, 0.0, 0.0]
    along = sum(e[i] * u[i] for i in range(3))
    sigma_along = math.sqrt(max(1e-30, sum(u[i] * C[i][j] * u[j] for i in range(3) for j in range(3))))
    cond_sigma = [1 / math.sqrt(L[k][k]) for k in range(6)]
    cond_err = [sum(L[k][j] * e[j] for j in range(6)) / L[k][k] for k in range(6)]
    return dict(e=e, nees=nees, moved=d, along=along, sigma_along=sigma_along,
                z=[e[k] / math.sqrt(C[k][k]) for k in range(6)],
                zc=[cond_err[k] / cond_sigma[k] for k in range(6)], cond_sigma=cond_sigma)


def main():
    args = sys.argv[1:]
    listing = '--list' in args
    args = [a for a in args if a != '--list']
    max_sigma = 0.5
    if '--max-sigma' in args:
        k = args.index('--max-sigma')
        max_sigma = float(args[k + 1])
        del args[k:k + 2]
    if len(args) not in (2, 4):
        sys.exit(__doc__)
    G = Trajectory(args[1])
    facs = parse(args[0])
    if not facs:
        sys.exit('no "visual: factor" lines in ' + args[0] + ' (run with --verbose)')
    A = Trajectory(args[2]) if len(args) == 4 else None
    B = Trajectory(args[3]) if len(args) == 4 else None
    t00 = G.t[0]
    rows = []
    for pre, f in facs:
        r = factor_error(G, f)
        r['t0'], r['t1'] = f[0] - t00, f[1] - t00
        r['pre'] = factor_error(G, pre) if pre else None
        if A:
            r['eA'], r['eB'] = A.error(G, f[0], f[1]), B.error(G, f[0], f[1])
        rows.append(r)
        if listing:
            print(f"{r['t0']:6.2f}-{r['t1']:6.2f} s moved {r['moved']:.3f} m NEES {r['nees']:6.2f} "
                  f"along-motion err {r['along'] * 1e3:+7.2f} mm sigma {r['sigma_along'] * 1e3:8.2f} mm"
                  + (f" | before retiming NEES {r['pre']['nees']:6.2f}" if r['pre'] else ''))
    n = len(rows)
    P = [r for r in rows if r['pre']]
    print(f"{n} factors, mean NEES {sum(r['nees'] for r in rows) / n:.3f} (6 dof); {len(P)} retimed: "
          f"mean NEES before {sum(r['pre']['nees'] for r in P) / max(1, len(P)):.3f} after "
          f"{sum(r['nees'] for r in P) / max(1, len(P)):.3f}")
    S = [r for r in rows if r['sigma_along'] < max_sigma]  # along-motion observed
    names = ['x', 'y', 'z', 'rx', 'ry', 'rz']
    for k in range(6):
        z = [r['z'][k] for r in rows]
        m = sum(z) / n
        sd = math.sqrt(sum((a - m) ** 2 for a in z) / n)
        lag = sum(z[i] * z[i + 1] for i in range(n - 1)) / max(1e-12, sum(a * a for a in z))
        unit, sc = ('mm', 1e3) if k < 3 else ('mdeg', math.degrees(1) * 1e3)
        line = f"  {names[k]:>2}: e/sigma mean {m:+.3f} sd {sd:.3f} lag-1 {lag:+.2f}"
        if S:
            cs = sorted(r['cond_sigma'][k] for r in S)[len(S) // 2] * sc
            zc = math.sqrt(sum(r['zc'][k] ** 2 for r in S) / len(S))
            line += f" | conditional sigma median {cs:8.2f} {unit}, weighted error/sigma rms {zc:.2f}"
        print(line)
    if S:
        h = len(S) // 2
        sc = [sum(r['along'] for r in part) / sum(r['moved'] for r in part) * 100 for part in (S[:h], S[h:])]
        print(f"  {len(S)} factors with along-motion sigma < {max_sigma} m: scale error "
              f"{sum(r['along'] for r in S) / sum(r['moved'] for r in S) * 100:+.2f} % "
              f"(first half {sc[0]:+.2f} %, second half {sc[1]:+.2f} %)")
    if A:
        print(f"  pull of the factors on B relative to A over the factors' intervals ({len(S)} factors):")
        for k in range(6):
            xs = [r['e'][k] for r in S]
            ys = [r['eB'][k] - r['eA'][k] for r in S]
            mx, my = sum(xs) / len(xs), sum(ys) / len(ys)
            sxx = sum((x - mx) ** 2 for x in xs)
            syy = sum((y - my) ** 2 for y in ys)
            b = sum((x - mx) * (y - my) for x, y in zip(xs, ys)) / sxx
            unit, sc = ('mm', 1e3) if k < 3 else ('mdeg', math.degrees(1) * 1e3)
            rms = lambda key: math.sqrt(sum(r[key][k] ** 2 for r in S) / len(S)) * sc
            print(f"  {names[k]:>2}: slope {b:+.4f} corr {b * math.sqrt(sxx / max(syy, 1e-30)):+.2f}; "
                  f"rms error factor {math.sqrt(sum(x * x for x in xs) / len(xs)) * sc:7.2f}, "
                  f"A {rms('eA'):6.2f}, B {rms('eB'):6.2f} {unit}")


if __name__ == '__main__':
    main()
