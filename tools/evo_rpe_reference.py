#!/usr/bin/env python3
"""Reference RPE numbers with evo's semantics, independent of superodom's C++ code.

evo (github.com/MichaelGrupp/evo) is not packaged for Debian, so `superodom eval`'s parity with
`evo_rpe` is checked against this reimplementation of what evo's documentation and source
(evo/core/metrics.py RPE, evo/core/filters.py, evo/core/sync.py, evo/core/geometry.py) define.
It is written from those definitions, not copied, and uses numpy and scipy (Debian
python3-numpy, python3-scipy).

What it does, in evo's order:
1. Reads both trajectories. KITTI: 3x4 [R|t] rows used as given, *without* projecting R onto
   SO(3) (evo keeps the file's 7-digit, slightly non-orthonormal matrices and inverts a pose as
   [R^T, -R^T t]). TUM: t x y z qx qy qz qw, the quaternion normalised.
2. TUM only: association: each stamp of the shorter trajectory is matched to the nearest stamp
   of the longer one (first minimum on a tie) if |dt| <= max_diff (evo's default 0.01 s). evo
   compares float seconds; --stamps ns compares the stamps as integer nanoseconds, as superodom
   does. The two differ only where a stamp lies (nearly) midway between two others and float
   rounding breaks the tie: 1 of the 2174 matches of fr2_desk ORB.
3. Optional Umeyama alignment of the estimate's positions onto the reference's (--align se3 is
   evo's -a, sim3 is -as): p' = s R p + t, R' = R R_est.
4. Pairs (i, j), computed on the estimate's poses (evo's default) or on the reference's
   (--pairs-from-reference, evo's --pairs_from_reference):
   - frames, consecutive: i = 0, d, 2d, ... and j the next of those;
   - frames, all pairs: (i, i + d) for every i;
   - metres, consecutive: walking from index 0, the path length sum |p_k - p_{k-1}| is
     accumulated; the first index where it reaches delta (>=) is kept and the sum restarts
     there (0 at that index); the kept indices are paired consecutively, so the first pair does
     not start at index 0;
   - metres, all pairs: with D_k the accumulated distance from index 0, for each i the j > i whose
     D_j - D_i is nearest to delta (first such j), kept if |D_j - D_i - delta| <= delta * tol
     (evo's --delta_tol, default 0.1).
5. E_ij = (Q_i^-1 Q_j)^-1 (P_i^-1 P_j) with Q the reference and P the estimate;
   translation error |t(E)| [m] (evo's default trans_part), rotation error the angle of R(E)
   [deg] (evo's angle_deg: the norm of scipy's Rotation.from_matrix(R(E)).as_rotvec(), the
   library call evo makes).
6. Statistics rmse, mean, median, std (population), min, max.

Usage:
  tools/evo_rpe_reference.py --format kitti REF EST --delta 10 --unit m [--all-pairs]
      [--pairs-from-reference] [--delta-tol 0.1] [--align none|se3|sim3] [--max-diff 0.01]
      [--stamps float|ns]
Prints one JSON object: the pair count, the first pairs, translation_m and rotation_deg stats.
"""

import argparse
import json
import sys
from decimal import Decimal

import numpy as np
from scipy.spatial.transform import Rotation


def read_kitti(path):
    rows = np.loadtxt(path, comments="#", ndmin=2)
    if rows.shape[1] != 12:
        sys.exit(f"{path}: expected 12 values per line")
    poses = []
    for r in rows:
        m = np.eye(4)
        m[:3, :4] = r.reshape(3, 4)
        poses.append(m)
    return None, poses


def quat_to_matrix(qx, qy, qz, qw):
    q = np.array([qw, qx, qy, qz], dtype=float)
    q /= np.linalg.norm(q)
    w, x, y, z = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def read_tum(path, ns_stamps=False):
    rows = np.loadtxt(path, comments="#", ndmin=2)
    if rows.shape[1] != 8:
        sys.exit(f"{path}: expected 8 values per line")
    stamps = rows[:, 0]
    if ns_stamps:
        with open(path) as f:
            text = [ln.split()[0] for ln in f if ln.strip() and not ln.startswith("#")]
        stamps = np.array([int(Decimal(t) * 10**9) for t in text], dtype=np.int64)
    poses = []
    for r in rows:
        m = np.eye(4)
        m[:3, :3] = quat_to_matrix(*r[4:8])
        m[:3, 3] = r[1:4]
        poses.append(m)
    return stamps, poses


def associate(t_ref, ref, t_est, est, max_diff):
    """Nearest stamp of the longer trajectory for each stamp of the shorter one."""
    est_longer = len(t_est) > len(t_ref)
    t_short, t_long = (t_ref, t_est) if est_longer else (t_est, t_ref)
    ids_short, ids_long = [], []
    for k, t in enumerate(t_short):
        d = np.abs(t_long - t)
        m = int(np.argmin(d))
        if d[m] <= max_diff:
            ids_short.append(k)
            ids_long.append(m)
    ids_ref, ids_est = (ids_short, ids_long) if est_longer else (ids_long, ids_short)
    return [ref[i] for i in ids_ref], [est[i] for i in ids_est]


def umeyama(src, dst, with_scale):
    """R, t, s minimising sum |dst - (s R src + t)|^2 (Umeyama 1991, eqs. 34-43)."""
    mu_s, mu_d = src.mean(axis=0), dst.mean(axis=0)
    a, b = src - mu_s, dst - mu_d
    var_s = (a * a).sum() / len(src)
    cov = b.T @ a / len(src)
    u, d, vt = np.linalg.svd(cov)
    s_mat = np.eye(3)
    if np.linalg.det(u) * np.linalg.det(vt) < 0:
        s_mat[2, 2] = -1
    r = u @ s_mat @ vt
    s = np.trace(np.diag(d) @ s_mat) / var_s if with_scale else 1.0
    return r, mu_d - s * r @ mu_s, s


def se3_inv(m):
    out = np.eye(4)
    out[:3, :3] = m[:3, :3].T
    out[:3, 3] = -m[:3, :3].T @ m[:3, 3]
    return out


def pairs_by_frames(n, delta, all_pairs):
    if all_pairs:
        return [(i, i + delta) for i in range(n) if i + delta < n]
    ids = list(range(0, n, delta))
    return list(zip(ids, ids[1:]))


def pairs_by_path(positions, delta, tol, all_pairs):
    if all_pairs:
        steps = np.linalg.norm(positions[1:] - positions[:-1], axis=1)
        dist = np.concatenate(([0.0], np.cumsum(steps)))
        out = []
        for i in range(len(dist) - 1):
            ahead = dist[i + 1:] - dist[i]
            k = int(np.argmin(np.abs(ahead - delta)))
            if abs(ahead[k] - delta) <= tol:
                out.append((i, i + 1 + k))
        return out
    kept, path = [], 0.0
    for k in range(len(positions)):
        if k > 0:
            path += float(np.linalg.norm(positions[k] - positions[k - 1]))
        if path >= delta:
            kept.append(k)
            path = 0.0
    return list(zip(kept, kept[1:]))


def stats(e):
    e = np.asarray(e, dtype=float)
    if e.size == 0:
        return {"count": 0}
    return {"count": int(e.size), "rmse": float(np.sqrt(np.mean(e * e))),
            "mean": float(np.mean(e)), "median": float(np.median(e)),
            "std": float(np.std(e)), "min": float(np.min(e)), "max": float(np.max(e))}


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("ref")
    ap.add_argument("est")
    ap.add_argument("--format", choices=["kitti", "tum"], required=True)
    ap.add_argument("--delta", type=float, default=1.0)
    ap.add_argument("--unit", choices=["f", "m"], default="f")
    ap.add_argument("--all-pairs", action="store_true")
    ap.add_argument("--pairs-from-reference", action="store_true")
    ap.add_argument("--delta-tol", type=float, default=0.1)
    ap.add_argument("--align", choices=["none", "se3", "sim3"], default="none")
    ap.add_argument("--max-diff", type=float, default=0.01)
    ap.add_argument("--stamps", choices=["float", "ns"], default="float")
    a = ap.parse_args()

    if a.format == "kitti":
        t_ref, ref = read_kitti(a.ref)
        t_est, est = read_kitti(a.est)
        if len(ref) != len(est):
            sys.exit("kitti files differ in length")
    else:
        ns = a.stamps == "ns"
        t_ref, ref = read_tum(a.ref, ns)
        t_est, est = read_tum(a.est, ns)
        max_diff = int(round(a.max_diff * 1e9)) if ns else a.max_diff
        ref, est = associate(t_ref, ref, t_est, est, max_diff)

    if a.align != "none":
        r, t, s = umeyama(np.array([p[:3, 3] for p in est]),
                          np.array([p[:3, 3] for p in ref]), a.align == "sim3")
        moved = []
        for p in est:
            m = np.eye(4)
            m[:3, :3] = r @ p[:3, :3]
            m[:3, 3] = s * (r @ p[:3, 3]) + t
            moved.append(m)
        est = moved

    base = ref if a.pairs_from_reference else est
    if a.unit == "f":
        if a.delta != int(a.delta):
            sys.exit("delta in frames must be a whole number")
        pairs = pairs_by_frames(len(base), int(a.delta), a.all_pairs)
    else:
        pairs = pairs_by_path(np.array([p[:3, 3] for p in base]), a.delta,
                              a.delta * a.delta_tol, a.all_pairs)

    trans, rot = [], []
    for i, j in pairs:
        q_rel = se3_inv(ref[i]) @ ref[j]
        p_rel = se3_inv(est[i]) @ est[j]
        e = se3_inv(q_rel) @ p_rel
        trans.append(float(np.linalg.norm(e[:3, 3])))
        rot.append(float(np.degrees(np.linalg.norm(Rotation.from_matrix(e[:3, :3]).as_rotvec()))))
    print(json.dumps({"matched": len(ref), "pairs": len(pairs), "first_pairs": pairs[:3],
                      "translation_m": stats(trans), "rotation_deg": stats(rot)}, indent=2))


if __name__ == "__main__":
    main()
