#!/usr/bin/env bash
# A single-node Slurm cluster on this machine, started and stopped by this script: munged (own
# key and socket in a temporary directory), slurmctld and slurmd on free loopback ports, a
# minimal slurm.conf (no cgroups: proctrack/linuxproc, task/none, no accounting). A 12-job sweep
# (2 deployments x 2 scenarios x 3 seeds, 3 s simulated LiDAR + IMU runs) is submitted as a job
# array, collected, and compared job for job with the same sweep on the local backend.
# Usage: slurm_single_node.sh SUPERODOM_BINARY SOURCE_DIR
set -euo pipefail
BIN=$1
SRC=$2
export PATH=/usr/sbin:/usr/bin:/sbin:/bin:$PATH

fail() { echo "slurm_single_node: FAIL: $*" >&2; exit 1; }
for p in munged slurmctld slurmd sbatch squeue sinfo scancel python3; do
  command -v "$p" >/dev/null || fail "'$p' is not installed (scripts/install_deps.sh installs munge and slurm-wlm)"
done
# slurmd starts the tasks as the submitting user; as root it needs no further privileges.
[ "$(id -u)" = 0 ] || fail "needs root (slurmd runs the jobs; CI runs as root), id -u = $(id -u)"

T=$(mktemp -d /tmp/superodom_slurm.XXXXXX)
PIDS=()
cleanup() {
  local rc=$?
  for pid in "${PIDS[@]}"; do kill "$pid" 2>/dev/null || true; done
  for pid in "${PIDS[@]}"; do
    for _ in $(seq 50); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
    kill -9 "$pid" 2>/dev/null || true
  done
  if [ $rc -ne 0 ]; then
    for f in "$T"/*.log; do [ -f "$f" ] && { echo "== $f"; tail -n 30 "$f"; }; done >&2
  fi
  rm -rf "$T"
  exit $rc
}
trap cleanup EXIT
trap 'exit 130' INT TERM

free_port() { python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1",0)); print(s.getsockname()[1])'; }
wait_for() {  # wait_for SECONDS DESCRIPTION COMMAND...
  local n=$1 what=$2; shift 2
  for _ in $(seq $((n * 10))); do "$@" >/dev/null 2>&1 && return 0; sleep 0.1; done
  fail "timed out after ${n}s waiting for $what"
}

# munge: a key of our own and a socket in T (the system's munged, if any, is left alone).
mkdir -p "$T/munge"
chmod 700 "$T/munge"
dd if=/dev/urandom of="$T/munge/munge.key" bs=1024 count=1 status=none
chmod 400 "$T/munge/munge.key"
munged --foreground --force --key-file="$T/munge/munge.key" \
  --socket="$T/munge/munge.socket.2" --pid-file="$T/munge/munged.pid" \
  --seed-file="$T/munge/munge.seed" --log-file="$T/munged.log" 2>>"$T/munged.log" &
PIDS+=($!)
wait_for 10 "munged's socket" test -S "$T/munge/munge.socket.2"

CTLD_PORT=$(free_port)
SLURMD_PORT=$(free_port)
mkdir -p "$T/state" "$T/spool"
export SLURM_CONF=$T/slurm.conf
cat > "$SLURM_CONF" <<EOF
ClusterName=superodom-test
SlurmctldHost=localhost(127.0.0.1)
SlurmctldPort=$CTLD_PORT
SlurmdPort=$SLURMD_PORT
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
AuthInfo=socket=$T/munge/munge.socket.2
CredType=cred/munge
StateSaveLocation=$T/state
SlurmdSpoolDir=$T/spool
SlurmctldPidFile=$T/slurmctld.pid
SlurmdPidFile=$T/slurmd.pid
SlurmctldLogFile=$T/slurmctld.log
SlurmdLogFile=$T/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
SchedulerType=sched/builtin
ReturnToService=2
MpiDefault=none
MessageTimeout=5
SlurmdTimeout=30
NodeName=localhost NodeAddr=127.0.0.1 CPUs=2 State=UNKNOWN
PartitionName=debug Nodes=localhost Default=YES MaxTime=INFINITE State=UP
EOF
slurmctld -D -i 2>>"$T/slurmctld.log" &
PIDS+=($!)
wait_for 30 "slurmctld to answer" sinfo -h
slurmd -D -N localhost 2>>"$T/slurmd.log" &
PIDS+=($!)
node_idle() { [ "$(sinfo -h -n localhost -o %T)" = idle ]; }
wait_for 60 "the node to be idle" node_idle
echo "slurm_single_node: cluster up (slurmctld :$CTLD_PORT, slurmd :$SLURMD_PORT)"

cat > "$T/sweep.json" <<EOF
{
  "name": "slurm12",
  "deployments": ["$SRC/configs/sim_lio.json", "$SRC/configs/sim_lidar_only.json"],
  "inputs": [{"type": "simulate", "scenario": "courtyard"},
             {"type": "simulate", "scenario": "corridor"}],
  "seeds": [1, 2, 3],
  "duration_s": 3,
  "sensors": {"camera": false, "gnss": false, "wheel": false}
}
EOF

t0=$(date +%s)
"$BIN" sweep "$T/sweep.json" --out "$T/slurm" --backend slurm --partition debug \
  --cpus-per-job 1 --time 10 > "$T/slurm_sweep.log" 2>&1 || { cat "$T/slurm_sweep.log"; fail "slurm sweep"; }
t1=$(date +%s)
"$BIN" sweep "$T/sweep.json" --out "$T/local" -j 2 > "$T/local_sweep.log" 2>&1 || { cat "$T/local_sweep.log"; fail "local sweep"; }
t2=$(date +%s)
echo "slurm_single_node: slurm backend $((t1 - t0)) s, local backend -j 2 $((t2 - t1)) s"
grep -q "submitted Slurm job" "$T/slurm_sweep.log" || fail "no job submitted"
grep -q "array=0-11" "$T/slurm/slurm/array.sh" || fail "array.sh is not a 12-task array"
[ "$(ls "$T"/slurm/slurm/task_*.log | wc -l)" = 12 ] || fail "expected 12 task logs"

# --collect rebuilds the same table from what the tasks wrote.
cp "$T/slurm/results.csv" "$T/results_waited.csv"
"$BIN" sweep --collect "$T/slurm" > "$T/collect.log" 2>&1 || { cat "$T/collect.log"; fail "collect"; }
cmp "$T/slurm/results.csv" "$T/results_waited.csv" || fail "--collect gave another results.csv"

# A rerun submits nothing: every job is complete.
"$BIN" sweep "$T/sweep.json" --out "$T/slurm" --backend slurm > "$T/rerun.log" 2>&1 || fail "rerun"
grep -q "12 jobs, 12 complete" "$T/rerun.log" || { cat "$T/rerun.log"; fail "rerun did not skip"; }
! grep -q "submitted" "$T/rerun.log" || fail "rerun submitted jobs"

python3 - "$T/slurm/results.csv" "$T/local/results.csv" <<'EOF'
import csv, sys
# Columns that measure time or name the machine differ between runs by nature.
def timeish(c):
    return c in ("wall_time_s", "simulate_s", "host", "real_time_factor", "run_wall_time_s") or c.startswith("timing_")
def rows(p):
    with open(p) as f:
        return {r["id"]: {k: v for k, v in r.items() if not timeish(k)} for r in csv.DictReader(f)}
s, l = rows(sys.argv[1]), rows(sys.argv[2])
assert len(s) == 12, len(s)
assert set(s) == set(l), (set(s) ^ set(l))
bad = [i for i in s if s[i] != l[i]]
for i in bad:
    print("differs:", i, {k: (s[i][k], l[i].get(k)) for k in s[i] if s[i][k] != l[i].get(k)})
assert not bad, bad
assert all(r["status"] == "ok" for r in s.values()), [r["error"] for r in s.values()]
print("slurm_single_node: 12 jobs, slurm == local on every metric column")
EOF

# --no-wait returns at once; --collect of an unfinished array shows missing rows.
rm -rf "$T/slurm/jobs"
"$BIN" sweep "$T/sweep.json" --out "$T/slurm" --backend slurm --no-wait > "$T/nowait.log" 2>&1 || fail "--no-wait"
grep -q "superodom sweep --collect" "$T/nowait.log" || { cat "$T/nowait.log"; fail "--no-wait message"; }
job=$(cat "$T/slurm/slurm/job_id")
# Submitting again while the array is queued would run its jobs twice: refused.
if "$BIN" sweep "$T/sweep.json" --out "$T/slurm" --backend slurm > "$T/again.log" 2>&1; then
  fail "a second submission while job $job is queued was accepted"
fi
grep -q "Slurm job $job of '.*' is still queued or running" "$T/again.log" || { cat "$T/again.log"; fail "second submission message"; }
for _ in $(seq 1200); do [ -z "$(squeue -h -j "$job" 2>/dev/null)" ] && break; sleep 0.1; done
"$BIN" sweep --collect "$T/slurm" > "$T/collect2.log" 2>&1 || { cat "$T/collect2.log"; fail "collect after --no-wait"; }
python3 - "$T/slurm/results.csv" "$T/results_waited.csv" <<'EOF'
import csv, sys
skip = lambda c: c in ("wall_time_s", "simulate_s", "host", "real_time_factor", "run_wall_time_s") or c.startswith("timing_")
a, b = ([{k: v for k, v in r.items() if not skip(k)} for r in csv.DictReader(open(p))] for p in sys.argv[1:3])
assert a == b, "results after --no-wait + --collect differ"
print("slurm_single_node: --no-wait + --collect == waited run")
EOF
echo "slurm_single_node: PASS"
