#!/usr/bin/env python3
"""Position error of trajectories over time after the SE3 alignment of `superodom eval --align se3`
(Horn's closed form over the associated positions, no scale), to see *where* one run loses to
another. Prints per trajectory the rmse (equal to eval's ATE trans rmse), the rmse per axis of W,
and per time bin the rmse and mean error per axis [mm].
Usage: tools/ate_series.py GT.tum EST.tum [EST2.tum ...] [--bin SECONDS]"""
import bisect, math, sys


def load(p):
    return [list(map(float, l.split())) for l in open(p) if l.strip() and not l.startswith('#')]


def associate(G, E, tol=0.01):
    gt = [g[0] for g in G]
    out = []
    for e in E:
        j = bisect.bisect_left(gt, e[0])
        c = [k for k in (j - 1, j) if 0 <= k < len(G) and abs(G[k][0] - e[0]) <= tol]
        if c:
            k = min(c, key=lambda k: abs(G[k][0] - e[0]))
            out.append((e[0], G[k][1:4], e[1:4]))
    return out


def top_eigenvector(N):
    # Jacobi rotations on the symmetric 4x4 of Horn's method; eigenvector of the largest eigenvalue.
    A = [r[:] for r in N]
    V = [[float(i == j) for j in range(4)] for i in range(4)]
    for _ in range(60):
        if max(abs(A[i][j]) for i in range(4) for j in range(4) if i != j) < 1e-18:
            break
        for p in range(4):
            for q in range(p + 1, 4):
                th = 0.5 * math.atan2(2 * A[p][q], A[q][q] - A[p][p])
                c, s = math.cos(th), math.sin(th)
                for k in range(4):
                    A[k][p], A[k][q] = c * A[k][p] - s * A[k][q], s * A[k][p] + c * A[k][q]
                for k in range(4):
                    A[p][k], A[q][k] = c * A[p][k] - s * A[q][k], s * A[p][k] + c * A[q][k]
                for k in range(4):
                    V[k][p], V[k][q] = c * V[k][p] - s * V[k][q], s * V[k][p] + c * V[k][q]
    i = max(range(4), key=lambda i: A[i][i])
    return [V[k][i] for k in range(4)]


def align(P):
    """R, t minimising sum |g - (R e + t)|^2 (Horn 1987, unit quaternion)."""
    n = len(P)
    mg = [sum(p[1][i] for p in P) / n for i in range(3)]
    me = [sum(p[2][i] for p in P) / n for i in range(3)]
    S = [[sum((p[2][a] - me[a]) * (p[1][b] - mg[b]) for p in P) for b in range(3)] for a in range(3)]
    (xx, xy, xz), (yx, yy, yz), (zx, zy, zz) = S
    N = [[xx + yy + zz, yz - zy, zx - xz, xy - yx], [yz - zy, xx - yy - zz, xy + yx, zx + xz],
         [zx - xz, xy + yx, -xx + yy - zz, yz + zy], [xy - yx, zx + xz, yz + zy, -xx - yy + zz]]
    w, x, y, z = top_eigenvector(N)
    R = [[w * w + x * x - y * y - z * z, 2 * (x * y - w * z), 2 * (x * z + w * y)],
         [2 * (x * y + w * z), w * w - x * x + y * y - z * z, 2 * (y * z - w * x)],
         [2 * (x * z - w * y), 2 * (y * z + w * x), w * w - x * x - y * y + z * z]]
    t = [mg[i] - sum(R[i][k] * me[k] for k in range(3)) for i in range(3)]
    return R, t


def errors(G, E):
    """[(t - t_gt0 [s], [ex, ey, ez] [m] in W)] after the alignment."""
    P = associate(G, E)
    R, t = align(P)
    return [(tt - G[0][0], [sum(R[i][k] * e[k] for k in range(3)) + t[i] - g[i] for i in range(3)])
            for tt, g, e in P]


def main():
    args = sys.argv[1:]
    width = 2.0
    if '--bin' in args:
        k = args.index('--bin')
        width = float(args[k + 1])
        del args[k:k + 2]
    if len(args) < 2:
        sys.exit(__doc__)
    G = load(args[0])
    runs = [(p, errors(G, load(p))) for p in args[1:]]
    for p, r in runs:
        ax = [math.sqrt(sum(d[i] ** 2 for _, d in r) / len(r)) * 1e3 for i in range(3)]
        print(f"{p}: rmse {math.sqrt(sum(a * a for a in ax)) / 1e3:.6f} m; per axis x {ax[0]:.2f} "
              f"y {ax[1]:.2f} z {ax[2]:.2f} mm ({len(r)} poses)")
    end = max(t for _, r in runs for t, _ in r)
    print('bin [s] ' + ''.join(f" | {i}: rms    x     y     z [mm]" for i in range(len(runs))))
    b = 0.0
    while b <= end:
        row = f"{b:7.1f} "
        for _, r in runs:
            s = [d for t, d in r if b <= t < b + width]
            if not s:
                row += ' |' + ' ' * 28
                continue
            rms = math.sqrt(sum(sum(c * c for c in d) for d in s) / len(s)) * 1e3
            m = [sum(d[i] for d in s) / len(s) * 1e3 for i in range(3)]
            row += f" | {rms:7.2f} {m[0]:6.2f} {m[1]:6.2f} {m[2]:6.2f}"
        print(row)
        b += width


if __name__ == '__main__':
    main()
