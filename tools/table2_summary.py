#!/usr/bin/env python3
"""Summary of Table II rows (the CSV of tools/table2_sweep.py, or tools/results/table2.csv).

Usage: tools/table2_summary.py CSV [CSV ...]
Rows are (scenario, seed, config, ate_rmse_m, ...); a (scenario, seed, config) given twice is an
error. Prints, in mm:
  1. per scenario and config: the seeds measured, median (min-max);
  2. per scenario, sim_full against each baseline (sim_lio, sim_vio) over the seeds both have:
     the two medians, the change of the median, and the seeds where sim_full <= the baseline;
  3. per scenario, over the seeds where sim_lio, sim_vio and sim_full all exist: sim_full against
     min(sim_lio, sim_vio) median, and the seeds where sim_full <= 1.1 x the better baseline.
Other configs in the CSV appear in table 1 only."""
import csv
import statistics as st
import sys

SCEN = ["corridor", "courtyard", "stairwell", "dust", "dark_room", "white_wall"]


def seeds_text(seeds):
    seeds = sorted(seeds)
    if seeds == list(range(seeds[0], seeds[-1] + 1)):
        return f"{seeds[0]}-{seeds[-1]}" if len(seeds) > 1 else str(seeds[0])
    return ",".join(map(str, seeds))


def main(paths):
    if not paths:
        sys.exit(__doc__)
    v = {}
    for p in paths:
        with open(p, newline="") as f:
            for r in csv.DictReader(f):
                key = (r["scenario"], r["config"])
                seed = int(r["seed"])
                if seed in v.get(key, {}):
                    sys.exit(f"{p}: {r['scenario']} seed {seed} {r['config']} given twice")
                if r["ate_rmse_m"] in ("", "NA"):
                    continue
                v.setdefault(key, {})[seed] = 1000.0 * float(r["ate_rmse_m"])
    scen = [s for s in SCEN if any(k[0] == s for k in v)]
    scen += sorted({k[0] for k in v} - set(scen))
    cfgs = sorted({k[1] for k in v}, key=lambda c: (c != "sim_lio", c != "sim_vio", c != "sim_full", c))

    print("ATE trans rmse [mm], `superodom eval --align se3` of trajectory.tum\n")
    print("| scenario | config | seeds | median (min-max) |")
    print("|---|---|---|---|")
    for s in scen:
        for c in cfgs:
            d = v.get((s, c))
            if d:
                x = list(d.values())
                print(f"| {s} | {c} | {seeds_text(d)} | {st.median(x):.2f} ({min(x):.2f}-{max(x):.2f}) |")

    print("\n| scenario | sim_full vs | seeds | baseline median | sim_full median | change | sim_full <= baseline |")
    print("|---|---|---|---|---|---|---|")
    for s in scen:
        full = v.get((s, "sim_full"), {})
        for b in ("sim_lio", "sim_vio"):
            base = v.get((s, b), {})
            common = sorted(set(full) & set(base))
            if not common:
                continue
            mb = st.median(base[n] for n in common)
            mf = st.median(full[n] for n in common)
            wins = sum(full[n] <= base[n] for n in common)
            print(f"| {s} | {b} | {seeds_text(common)} | {mb:.2f} | {mf:.2f} | {100 * (mf / mb - 1):+.1f} % "
                  f"| {wins}/{len(common)} |")

    print("\n| scenario | seeds | best(lio, vio) median | sim_full median | change | sim_full <= 1.1 best |")
    print("|---|---|---|---|---|---|")
    for s in scen:
        d = [v.get((s, c), {}) for c in ("sim_lio", "sim_vio", "sim_full")]
        common = sorted(set(d[0]) & set(d[1]) & set(d[2]))
        if not common:
            continue
        best = min(st.median(d[0][n] for n in common), st.median(d[1][n] for n in common))
        mf = st.median(d[2][n] for n in common)
        wins = sum(d[2][n] <= 1.1 * min(d[0][n], d[1][n]) for n in common)
        print(f"| {s} | {seeds_text(common)} | {best:.2f} | {mf:.2f} | {100 * (mf / best - 1):+.1f} % "
              f"| {wins}/{len(common)} |")


if __name__ == "__main__":
    main(sys.argv[1:])
