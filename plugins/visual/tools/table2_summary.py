"""Medians (min-max) per scenario and config of table2_sweep.py's CSV, and per-seed wins."""
import csv, statistics as st, sys
rows = list(csv.DictReader(open(sys.argv[1])))
S = ["corridor","courtyard","stairwell","dust","dark_room","white_wall"]
C = ["sim_vio","sim_full","sim_lio"]
v = {}
for r in rows: v.setdefault((r["scenario"], r["config"]), {})[int(r["seed"])] = float(r["ate_rmse_m"])
print("| scenario | seeds | " + " | ".join(f"{c} median (min-max)" for c in C) + " | full vs best(lio,vio) median | full<=lio wins | full<=1.1*best wins |")
print("|---|---|" + "---|"*len(C) + "---|---|---|")
for s in S:
    if (s,"sim_full") not in v: continue
    seeds = sorted(set.intersection(*[set(v.get((s,c),{})) for c in C]))
    if not seeds: continue
    med = {c: st.median([v[(s,c)][n] for n in seeds]) for c in C}
    cells = [f"{med[c]:.4f} ({min(v[(s,c)][n] for n in seeds):.4f}-{max(v[(s,c)][n] for n in seeds):.4f})" for c in C]
    best = min(med["sim_lio"], med["sim_vio"])
    wl = sum(v[(s,"sim_full")][n] <= v[(s,"sim_lio")][n] for n in seeds)
    wb = sum(v[(s,"sim_full")][n] <= 1.1*min(v[(s,"sim_lio")][n], v[(s,"sim_vio")][n]) for n in seeds)
    print(f"| {s} | {len(seeds)} | " + " | ".join(cells) + f" | {100*(med['sim_full']/best-1):+.1f}% | {wl}/{len(seeds)} | {wb}/{len(seeds)} |")
