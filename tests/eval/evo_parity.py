#!/usr/bin/env python3
"""`superodom eval` RPE against tools/evo_rpe_reference.py (evo's RPE reimplemented in numpy and
scipy) on evo's own test trajectories, for every pairing evo_rpe offers: the pair count must be
equal and every statistic (rmse, mean, median, std, min, max of the translation and rotation
errors) equal to 1e-6 relative.

Usage: evo_parity.py SUPERODOM REPO_ROOT DATA_DIR
"""

import json
import subprocess
import sys

REL = 1e-6


def run_json(cmd):
    p = subprocess.run(cmd, capture_output=True, text=True)
    if p.returncode != 0:
        sys.exit(f"failed ({p.returncode}): {' '.join(cmd)}\n{p.stderr}")
    return json.loads(p.stdout)


def main():
    superodom, repo, data = sys.argv[1:4]
    evo = f"{data}/evo_test_data"
    kitti = ("kitti", f"{evo}/KITTI_00_gt.txt", f"{evo}/KITTI_00_ORB.txt")
    tum = ("tum", f"{evo}/fr2_desk_groundtruth.txt", f"{evo}/fr2_desk_ORB.txt")
    # (files, align, delta, unit, extra evo_rpe options)
    cases = [
        (kitti, "none", 10, "m", []),
        (kitti, "none", 10, "m", ["--pairs-from-reference"]),
        (kitti, "none", 10, "m", ["--all-pairs"]),
        (kitti, "none", 10, "m", ["--all-pairs", "--delta-tol", "0.01"]),
        (kitti, "none", 100, "f", []),
        (kitti, "none", 100, "f", ["--all-pairs"]),
        (kitti, "sim3", 10, "m", []),
        (kitti, "se3", 1, "m", []),
        (tum, "se3", 0.5, "m", []),
        (tum, "se3", 0.5, "m", ["--all-pairs", "--pairs-from-reference"]),
        (tum, "sim3", 0.5, "m", []),
        (tum, "none", 20, "f", []),
    ]
    failures = 0
    for (fmt, ref, est), align, delta, unit, extra in cases:
        name = f"{fmt} align {align} delta {delta} {unit} {' '.join(extra)}".strip()
        # Stamps compared as integer nanoseconds like superodom (evo's float seconds break one
        # exact tie of fr2_desk the other way; see tools/evo_rpe_reference.py).
        want = run_json(["/usr/bin/python3", f"{repo}/tools/evo_rpe_reference.py", "--format", fmt,
                         ref, est, "--delta", str(delta), "--unit", unit, "--align", align,
                         "--stamps", "ns"] + extra)
        # The flags are named alike, except the tolerance.
        so_extra = ["--rpe-delta-tol" if x == "--delta-tol" else x for x in extra]
        got = run_json([superodom, "eval", "--format", fmt, "--gt", ref, "--est", est, "--align",
                        align, "--rpe-delta", str(delta), "--rpe-unit", unit, "--json"] + so_extra)
        rpe = got["rpe"]
        bad = []
        if rpe["pairs"] != want["pairs"]:
            bad.append(f"pairs {rpe['pairs']} vs {want['pairs']}")
        worst = 0.0
        for part in ("translation_m", "rotation_deg"):
            for k in ("rmse", "mean", "median", "std", "min", "max"):
                g, w = rpe[part][k], want[part][k]
                rel = abs(g - w) / max(abs(w), 1e-300)
                worst = max(worst, rel)
                if rel > REL:
                    bad.append(f"{part}.{k} {g!r} vs {w!r} (rel {rel:.2e})")
        status = "FAIL" if bad else "ok"
        print(f"{status:4} {name}: {rpe['pairs']} pairs, trans rmse {rpe['translation_m']['rmse']:.12g}"
              f" (reference {want['translation_m']['rmse']:.12g}), rot rmse "
              f"{rpe['rotation_deg']['rmse']:.12g} deg, worst relative difference {worst:.1e}")
        for b in bad:
            print("     " + b)
        failures += bool(bad)
    print(f"{len(cases) - failures} passed, {failures} failed")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
