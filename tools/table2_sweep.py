#!/usr/bin/env python3
"""Table II (plugins/visual/README.md, plugins/lidar/README.md): scenarios x seeds x configs, one
process at a time.

Per scenario and seed: `superodom simulate` (no GNSS, no wheel) into OUT/b.bag, then
`superodom run configs/C.json` and `superodom eval --align se3` for each config; the bag is
deleted after its runs (a 20 s camera bag is ~300 MB). Every ATE trans rmse [m] is appended to
OUT/table2.csv; rows already there are skipped, so an interrupted sweep resumes.
Usage: [REPO=<checkout>] [BIN=<superodom>] [SEEDS=1,2,3,4,5] [SCEN=corridor,...] [CFGS=sim_lio,...]
       [DUR=20] python3 tools/table2_sweep.py OUT
REPO defaults to the checkout this script is in, BIN to REPO/build/bin/superodom, SCEN to the six
scenarios, CFGS to sim_lio,sim_vio,sim_full.
"""
import csv, os, re, subprocess, sys, time
REPO = os.environ.get("REPO", os.path.abspath(os.path.join(os.path.dirname(__file__), "..")))
BIN = os.environ.get("BIN", REPO + "/build/bin/superodom")
if len(sys.argv) > 2 or (len(sys.argv) == 2 and sys.argv[1].startswith("-")):
    sys.exit("usage: REPO=... BIN=... SEEDS=1,2 SCEN=a,b CFGS=c,d DUR=20 table2_sweep.py [OUT]"
             " (settings are environment variables, not options)")
OUT = os.path.abspath(sys.argv[1] if len(sys.argv) > 1 else "table2_out")
SCEN = os.environ.get("SCEN", "corridor,courtyard,stairwell,dust,dark_room,white_wall").split(",")
SEEDS = [int(s) for s in os.environ.get("SEEDS", "1,2,3,4,5").split(",")]
CFGS = os.environ.get("CFGS", "sim_lio,sim_vio,sim_full").split(",")
DUR = os.environ.get("DUR", "20")
os.makedirs(OUT, exist_ok=True)
csv_path = os.path.join(OUT, "table2.csv")
done = set()
if os.path.exists(csv_path):
    for r in csv.DictReader(open(csv_path)):
        done.add((r["scenario"], r["seed"], r["config"]))
new = not os.path.exists(csv_path)
f = open(csv_path, "a", newline="")
w = csv.writer(f)
if new:
    w.writerow(["scenario", "seed", "config", "ate_rmse_m", "run_s"]); f.flush()
def sh(cmd):
    p = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True)
    if p.returncode != 0:
        raise RuntimeError(" ".join(cmd) + "\n" + p.stdout[-2000:] + p.stderr[-2000:])
    return p.stdout + p.stderr
for n in SEEDS:
    for s in SCEN:
        todo = [c for c in CFGS if (s, str(n), c) not in done]
        if not todo: continue
        bag = os.path.join(OUT, "b.bag"); gt = os.path.join(OUT, f"{s}_{n}_gt.tum")
        sh([BIN, "simulate", "--scenario", s, "--duration", DUR, "--seed", str(n), "--no-gnss",
            "--no-wheel", "--out", bag, "--gt", gt])
        try:
            for c in todo:
                od = os.path.join(OUT, f"{s}_{n}_{c}")
                t0 = time.time()
                log = sh([BIN, "run", f"configs/{c}.json", "--input", bag, "--out", od])
                dt = time.time() - t0
                open(os.path.join(od, "run.log"), "w").write(log)
                ev = sh([BIN, "eval", "--est", os.path.join(od, "trajectory.tum"), "--gt", gt,
                         "--align", "se3"])
                open(os.path.join(od, "eval.txt"), "w").write(ev)
                m = re.search(r"ATE trans \[m\]\s+([0-9.eE+-]+)", ev)
                w.writerow([s, n, c, m.group(1) if m else "NA", f"{dt:.1f}"]); f.flush()
                print(s, n, c, m.group(1) if m else ev, f"{dt:.0f}s", flush=True)
        finally:
            os.remove(bag)
