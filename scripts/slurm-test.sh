#!/usr/bin/env bash
# A real Slurm round trip on this machine: installs Debian's Slurm and MUNGE if missing, starts a
# one-node cluster on loopback (state, key and logs in a temporary directory), emits the smoke
# sweep (with short training) as a job array, submits it, waits, merges the results with
# `mirl report`, checks the tables against a local `mirl sweep` of the same scenario, and stops
# the daemons it started.
# Usage: scripts/slurm-test.sh [MIRL_BINARY]   (default: target/debug/mirl)
set -euo pipefail
cd "$(dirname "$0")/.."
mirl="$(realpath "${1:-target/debug/mirl}")"
[ -x "$mirl" ] || { echo "slurm-test: no mirl binary at $mirl (cargo build first)" >&2; exit 1; }

if ! command -v slurmctld >/dev/null || ! command -v munged >/dev/null || ! command -v sbatch >/dev/null; then
    echo "slurm-test: installing slurmctld slurmd slurm-client munge"
    if [ "$(id -u)" -eq 0 ]; then sudo=""; else sudo="sudo"; fi
    export DEBIAN_FRONTEND=noninteractive
    $sudo apt-get update -qq >/dev/null
    $sudo apt-get install -y -qq --no-install-recommends slurmctld slurmd slurm-client munge >/dev/null
fi

work="$(mktemp -d /tmp/mirl-slurm.XXXXXX)"
pids=()
cleanup() {
    for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done
    for p in "${pids[@]}"; do wait "$p" 2>/dev/null || true; done
    if [ "${MIRL_SLURM_KEEP:-0}" != 1 ]; then rm -rf "$work"; fi
}
trap cleanup EXIT

host="$(hostname -s)"
user="$(id -un)"
mkdir -p "$work"/{munge,state,spool,log}
chmod 700 "$work/munge"
head -c 1024 /dev/urandom > "$work/munge/munge.key"
chmod 400 "$work/munge/munge.key"
munged -F --force --key-file="$work/munge/munge.key" --socket="$work/munge/munge.socket" \
    --pid-file="$work/munge/munged.pid" --seed-file="$work/munge/munged.seed" \
    --log-file="$work/log/munged.log" 2>"$work/log/munged.err" &
pids+=($!)
for _ in $(seq 50); do [ -S "$work/munge/munge.socket" ] && break; sleep 0.1; done

cpus="$(nproc)"
mem="$(awk '/MemTotal/ {print int($2 / 1024 / 2)}' /proc/meminfo)"
cat > "$work/slurm.conf" <<EOF
ClusterName=mirl-test
SlurmctldHost=$host(127.0.0.1)
SlurmUser=$user
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$work/munge/munge.socket
SlurmctldPort=16817
SlurmdPort=16818
StateSaveLocation=$work/state
SlurmdSpoolDir=$work/spool
SlurmctldPidFile=$work/slurmctld.pid
SlurmdPidFile=$work/slurmd.pid
SlurmctldLogFile=$work/log/slurmctld.log
SlurmdLogFile=$work/log/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
MpiDefault=none
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
ReturnToService=2
MaxArraySize=1001
NodeName=$host NodeAddr=127.0.0.1 CPUs=$cpus RealMemory=$mem State=UNKNOWN
PartitionName=test Nodes=$host Default=YES MaxTime=INFINITE State=UP
EOF
export SLURM_CONF="$work/slurm.conf"
slurmctld -D -f "$SLURM_CONF" >"$work/log/slurmctld.out" 2>&1 &
pids+=($!)
slurmd -D -f "$SLURM_CONF" >"$work/log/slurmd.out" 2>&1 &
pids+=($!)
up=0
for _ in $(seq 120); do
    if sinfo -h -o '%T' 2>/dev/null | grep -qE '^(idle|mixed)'; then up=1; break; fi
    sleep 0.5
done
if [ "$up" != 1 ]; then
    echo "slurm-test: the one-node cluster did not come up" >&2
    tail -n 20 "$work"/log/* >&2 || true
    exit 1
fi
echo "slurm-test: cluster up ($(sinfo -h -o '%N %T %c CPUs'))"

# The smoke sweep, with short training so that the round trip takes a minute.
sed -e 's/^epochs = .*/epochs = 20/' -e 's/^finetune_epochs = .*/finetune_epochs = 5/' \
    scenarios/smoke.toml > "$work/smoke-short.toml"
"$mirl" sweep --scenario "$work/smoke-short.toml" --out "$work/results" --emit-slurm "$work/slurm" \
    --max-parallel 2
tasks="$(wc -l < "$work/slurm/manifest.jsonl")"
echo "slurm-test: submitting $tasks tasks"
timeout 900 sbatch --wait "$work/slurm/sweep.sbatch"
report="$("$mirl" report "$work/results")"
echo "slurm-test: $report"
echo "$report" | grep -q "$tasks runs in the tables, 0 planned runs missing" || {
    echo "slurm-test: the array did not finish every run" >&2
    tail -n 20 "$work"/slurm/logs/* >&2 || true
    exit 1
}
# The cluster's results are the local sweep's.
"$mirl" sweep --scenario "$work/smoke-short.toml" --out "$work/local" >/dev/null
for t in tables/runs_long.csv tables/summary.csv; do
    cmp "$work/results/$t" "$work/local/$t" || {
        echo "slurm-test: $t of the Slurm sweep differs from the local sweep" >&2
        exit 1
    }
done
echo "slurm-test: passed ($tasks array tasks, tables identical to a local sweep)"
