#!/usr/bin/env python3
"""Writes the sections of docs/results.md from what scripts/reproduce.sh measured.

Usage: tools/results_page.py OUT PAGE SECTION [SECTION ...]

OUT is reproduce.sh's output folder (OUT/<section>/ holds what each step wrote); PAGE is the
results page. Each section of the page sits between `<!-- begin SECTION -->` and
`<!-- end SECTION -->`; only the sections named are rewritten, the others are kept as they are,
so `reproduce.sh husky` refreshes the Husky table alone. A section whose measurements are
missing or malformed is an error (exit 1, the page untouched). Standard library only.

Every number on the page is read from a file a superodom command wrote (results.csv of
`superodom sweep`, `superodom eval --json`, report.json, `superodom-lidar-align`'s output,
Google Benchmark's JSON); none is typed in. Timing columns (wall time, real-time factor,
benchmark times) are the ones expected to change between two runs of the same commit."""
import csv
import json
import math
import os
import re
import statistics as st
import sys

SCENARIOS = ["courtyard", "corridor", "stairwell", "dust", "dark_room", "white_wall"]
DEPLOYMENTS = ["sim_lio", "sim_lidar_only", "sim_vio", "sim_full"]


class Missing(Exception):
    pass


def load_json(path):
    try:
        with open(path) as f:
            return json.load(f)
    except (OSError, ValueError) as e:
        raise Missing(f"{path}: {e}")


def read_text(path):
    try:
        with open(path) as f:
            return f.read()
    except OSError as e:
        raise Missing(f"{path}: {e}")


def fmt(x, digits=3):
    """Shortest fixed-point text with `digits` significant digits (no exponent for the page)."""
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "–"
    if x == 0:
        return "0"
    decimals = max(0, digits - 1 - int(math.floor(math.log10(abs(x)))))
    return f"{x:.{decimals}f}"


def seeds_text(seeds):
    seeds = sorted(seeds)
    if len(seeds) > 1 and seeds == list(range(seeds[0], seeds[-1] + 1)):
        return f"{seeds[0]}-{seeds[-1]}"
    return ",".join(map(str, seeds))


def provenance(out, section):
    p = load_json(os.path.join(out, section, "provenance.json"))
    load = f" (load average {p['load']})" if p.get("load") else ""
    return (f"Measured at commit `{p['commit']}` on {p['machine']}{load}; "
            f"`{p.get('command', 'scripts/reproduce.sh ' + section)}` ({p['wall_s']:.0f} s wall).")


# --- Table II ----------------------------------------------------------------------------------
def section_table2(out):
    path = os.path.join(out, "table2", "results.csv")
    try:
        rows = list(csv.DictReader(open(path, newline="")))
    except OSError as e:
        raise Missing(f"{path}: {e}")
    ate, rtf, failed, job_wall = {}, {}, [], 0.0
    for r in rows:
        dep = os.path.splitext(os.path.basename(r["deployment"]))[0]
        if r["status"] != "ok":
            failed.append(f"{r['id']} ({r['status']}: {r['error']})")
            continue
        key = (r["input"], dep)
        ate.setdefault(key, {})[int(r["seed"])] = 1000.0 * float(r["ate_trans_rmse_m"])
        rtf.setdefault(dep, []).append(float(r["real_time_factor"]))
        job_wall += float(r["wall_time_s"])
    if not ate:
        raise Missing(f"{path}: no successful job")
    deps = [d for d in DEPLOYMENTS if any(k[1] == d for k in ate)]
    scen = [s for s in SCENARIOS if any(k[0] == s for k in ate)]
    seeds = sorted({n for d in ate.values() for n in d})
    lines = [
        "ATE translation rmse [mm] of `trajectory.tum` (the IMU-rate output) against the simulator's",
        ("ground truth after SE(3) alignment; "
         + (f"median (min-max) over seeds {seeds_text(seeds)}" if len(seeds) > 1 else f"seed {seeds[0]}")
         + ", 20 s"),
        "per run, LiDAR, camera and IMU in the bags (no GNSS, no wheel); `tools/table2.json` run by",
        "`superodom sweep`. The last column compares sim_full with the better of sim_lio and sim_vio",
        "per scenario (medians over the same seeds).",
        "",
        "| scenario | " + " | ".join(deps) + " | sim_full vs best(lio, vio) |",
        "|---|" + "---|" * len(deps) + "---|",
    ]
    for s in scen:
        cells = []
        for d in deps:
            x = list(ate.get((s, d), {}).values())
            if not x:
                cells.append("–")
            elif len(x) == 1:
                cells.append(fmt(x[0]))
            else:
                cells.append(f"{fmt(st.median(x))} ({fmt(min(x))}-{fmt(max(x))})")
        change = "–"
        parts = [ate.get((s, d), {}) for d in ("sim_lio", "sim_vio", "sim_full")]
        common = sorted(set(parts[0]) & set(parts[1]) & set(parts[2]))
        if common:
            best = min(st.median(parts[0][n] for n in common), st.median(parts[1][n] for n in common))
            full = st.median(parts[2][n] for n in common)
            change = f"{100.0 * (full / best - 1.0):+.1f} %"
        lines.append(f"| {s} | " + " | ".join(cells) + f" | {change} |")
    lines += ["", "Real-time factor (input time / wall time of `superodom run`, median over the jobs; timing):",
              "", "| deployment | jobs | real-time factor |", "|---|---|---|"]
    for d in deps:
        lines.append(f"| {d} | {len(rtf[d])} | {st.median(rtf[d]):.1f} |")
    lines += ["", f"Jobs that failed: {', '.join(failed) if failed else 'none'}. The {len(rows)} jobs took "
              f"{job_wall:.0f} s of wall time together (simulation included; timing).", "",
              provenance(out, "table2")]
    return lines


# --- Husky ---------------------------------------------------------------------------------------
def section_husky(out):
    d = os.path.join(out, "husky")
    lines = [
        "The real Husky drive (`robot_localization_husky_test1`, 395 s, IMU + wheel + GPS). Horizontal",
        "ATE rmse [m] against the drive's GPS track (`superodom gnss-track`; the GPS's own sigma is",
        "about 0.9 m horizontally), as docs/husky.md explains.",
        "",
        "| deployment | trajectory | alignment | ATE rmse [m] | ATE max [m] | matched | real-time factor | wall [s] |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, traj, align in (("husky", "keyframes.tum", "posyaw"), ("husky_gps", "trajectory_enu.tum", "none")):
        ev = load_json(os.path.join(d, f"{name}_eval.json"))
        rep = load_json(os.path.join(d, name, "report.json"))
        t = ev["ate"]["translation_m"]
        lines.append(f"| `{name}.json` | `{traj}` | {align} | {t['rmse']:.3f} | {t['max']:.2f} | {ev['matched']} "
                     f"| {rep['real_time_factor']:.1f} | {rep['wall_time_s']:.1f} |")
    lines += ["", provenance(out, "husky")]
    return lines


# --- EuRoC ---------------------------------------------------------------------------------------
def section_euroc(out):
    d = os.path.join(out, "euroc")
    ev = load_json(os.path.join(d, "euroc_eval.json"))
    rep = load_json(os.path.join(d, "euroc", "report.json"))
    t = ev["ate"]["translation_m"]
    vio = rep["factors"].get("vio", {})
    return [
        "The EuRoC V1_01_easy slice (`euroc_v1_01_micro_kimera`, 1.95 s, 40 stereo pairs, real",
        "ADIS16448 IMU), `configs/euroc.json` (stereo visual-inertial), `trajectory.tum` against the",
        "OpenVINS vicon2gt ground truth after SE(3) alignment. (Over a path this short the alignment's",
        "rotation is barely determined by the positions, so no rotation error is quoted.)",
        "",
        "| ATE trans rmse [mm] | ATE trans max [mm] | path length [m] | matched poses | VIO factors accepted / submitted | real-time factor |",
        "|---|---|---|---|---|---|",
        f"| {1000.0 * t['rmse']:.2f} | {1000.0 * t['max']:.2f} | {ev['path_length_gt_m']:.3f} | {ev['matched']} "
        f"| {vio.get('accepted', 0)} / {vio.get('submitted', 0)} | {rep['real_time_factor']:.1f} |",
        "",
        provenance(out, "euroc"),
    ]


# --- LiDAR scan pair -----------------------------------------------------------------------------
def matrix_from(text, what):
    nums = [float(v) for v in re.findall(r"[-+0-9.eE]+", text)]
    if len(nums) < 16:
        raise Missing(f"{what}: expected a 4x4 matrix")
    return [nums[4 * i:4 * i + 4] for i in range(4)]


def section_scanpair(out):
    d = os.path.join(out, "scanpair")
    aligned = read_text(os.path.join(d, "align.txt")).splitlines()
    # superodom-lidar-align prints a comment line, then the 4x4 T_target_source.
    est = matrix_from("\n".join(aligned[1:5]), "align.txt")
    ref = matrix_from(read_text(os.path.join(d, "T_target_source.txt")), "T_target_source.txt")
    # Error transform E = T_ref^-1 T_est: rotation angle from its trace, translation norm.
    r_ref = [row[:3] for row in ref[:3]]
    r_est = [row[:3] for row in est[:3]]
    r_err = [[sum(r_ref[k][i] * r_est[k][j] for k in range(3)) for j in range(3)] for i in range(3)]
    cos_angle = max(-1.0, min(1.0, (r_err[0][0] + r_err[1][1] + r_err[2][2] - 1.0) / 2.0))
    dt = [est[i][3] - ref[i][3] for i in range(3)]
    t_err = math.sqrt(sum(sum(r_ref[k][i] * dt[k] for k in range(3)) ** 2 for i in range(3)))
    degenerate = next((l.split(":", 1)[1].strip() for l in aligned if l.startswith("# degenerate")), "?")
    return [
        "The real scan pair of small_gicp (`small_gicp_scan_pair`, ~70k points each) registered by",
        "`superodom-lidar-align` (the LiDAR plugin's multi-metric ICP, initial guess",
        "`0.4 0.1 0 0 0 0.01`) against the pair's reference `T_target_source` (small_gicp's own tests",
        "accept 2.5 deg and 0.2 m).",
        "",
        "| rotation error [deg] | translation error [cm] | degenerate directions |",
        "|---|---|---|",
        f"| {math.degrees(math.acos(cos_angle)):.3f} | {100.0 * t_err:.2f} | {degenerate} |",
        "",
        provenance(out, "scanpair"),
    ]


# --- Benchmarks ----------------------------------------------------------------------------------
def section_bench(out):
    d = os.path.join(out, "bench")
    b = load_json(os.path.join(d, "bench.json"))
    med = {}
    for r in b["benchmarks"]:
        if r.get("aggregate_name") == "median":
            med[r["run_name"]] = r
    if not med:
        raise Missing(f"{d}/bench.json: no median aggregate (run with --benchmark_repetitions)")
    ctx = b["context"]
    lines = [
        "Google Benchmark (`build/bin/superodom_bench`, Release), medians of "
        f"{b['benchmarks'][0].get('repetitions', '?')} repetitions; all columns are timing.",
        f"The machine: {ctx.get('num_cpus', '?')} CPUs at {ctx.get('mhz_per_cpu', '?')} MHz.",
        "",
        "| benchmark | real time | CPU time |",
        "|---|---|---|",
    ]
    for name, r in med.items():
        unit = r.get("time_unit", "ns")
        lines.append(f"| `{name}` | {fmt(r['real_time'])} {unit} | {fmt(r['cpu_time'])} {unit} |")
    lines += ["", provenance(out, "bench")]
    return lines


SECTIONS = {
    "table2": section_table2,
    "husky": section_husky,
    "euroc": section_euroc,
    "scanpair": section_scanpair,
    "bench": section_bench,
}


def main(argv):
    if len(argv) < 4 or any(s not in SECTIONS for s in argv[3:]):
        sys.exit(__doc__)
    out, page_path, names = argv[1], argv[2], argv[3:]
    page = read_text(page_path)
    for name in names:
        try:
            body = SECTIONS[name](out)
        except (Missing, KeyError, ValueError, ZeroDivisionError) as e:
            sys.exit(f"results_page: section {name}: {e}")
        begin, end = f"<!-- begin {name} -->", f"<!-- end {name} -->"
        if begin not in page or end not in page:
            sys.exit(f"results_page: {page_path} has no '{begin}' ... '{end}' block")
        head, rest = page.split(begin, 1)
        _, tail = rest.split(end, 1)
        page = head + begin + "\n" + "\n".join(body) + "\n" + end + tail
    tmp = page_path + ".tmp"
    with open(tmp, "w") as f:
        f.write(page)
    os.replace(tmp, page_path)


if __name__ == "__main__":
    main(sys.argv)
