#!/bin/bash
# End to end on a real single-node Slurm (Debian's slurm-wlm and munge), as
# root, without systemd: starts munged, slurmctld and slurmd on localhost,
# submits the shipped deploy/slurm scripts for a small campaign in 3 shards,
# waits with bounded loops, and checks the merged result against the
# unsharded run (runs.csv byte for byte, summary.json figures equal); then
# the same for a [rare] campaign (rare_runs.csv, the rare estimates).
# The daemons it started are stopped by their PIDs on exit.
#   tests/slurm/e2e.sh PATH/TO/platoon
set -euo pipefail
repo=$(cd "$(dirname "$0")/../.." && pwd)
platoon=$(cd "$(dirname "$1")" && pwd)/$(basename "$1")
for cmd in munged mungekey slurmctld slurmd sbatch squeue sinfo scontrol python3; do
  command -v "$cmd" >/dev/null || { echo "slurm e2e: $cmd not found (apt-get install -y slurm-wlm munge)" >&2; exit 1; }
done
work=$(mktemp -d /tmp/platoon-slurm.XXXXXX)
chmod 755 "$work"
pids=()
cleanup() {
  local rc=$?
  # let job steps finish briefly, then stop only what we started
  for _ in 1 2 3 4 5; do
    [ -z "$(SLURM_CONF=$work/slurm.conf squeue -h 2>/dev/null)" ] && break
    sleep 1
  done
  for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done
  for p in "${pids[@]}"; do wait "$p" 2>/dev/null || true; done
  if [ $rc -ne 0 ]; then
    echo "slurm e2e FAILED; logs:" >&2
    tail -n 30 "$work"/*.log "$work"/out/*.log 2>/dev/null >&2 || true
  fi
  rm -rf "$work"
  exit $rc
}
trap cleanup EXIT

host=$(hostname -s)
# munge with a private key and socket
mkdir -p "$work/munge"
mungekey --create --keyfile="$work/munge/munge.key" 2>/dev/null || mungekey -c -k "$work/munge/munge.key"
chown -R munge:munge "$work/munge"
chmod 711 "$work/munge"
chmod 400 "$work/munge/munge.key"
setpriv --reuid=munge --regid=munge --init-groups munged --foreground --force \
  --key-file="$work/munge/munge.key" --socket="$work/munge/munge.socket.2" \
  --pid-file="$work/munge/munged.pid" --log-file="$work/munge/munged.log" --seed-file="$work/munge/munged.seed" \
  > "$work/munged.log" 2>&1 &
pids+=($!)
for _ in $(seq 50); do [ -S "$work/munge/munge.socket.2" ] && break; sleep 0.1; done
[ -S "$work/munge/munge.socket.2" ] || { echo "munged did not start" >&2; exit 1; }

# ports: the defaults unless taken
port_free() { ! (exec 3<>"/dev/tcp/127.0.0.1/$1") 2>/dev/null; }
ctld=6817; slurmd_port=6818
for p in 6817 16817 26817; do if port_free $p && port_free $((p + 1)); then ctld=$p; slurmd_port=$((p + 1)); break; fi; done
node=$(slurmd -C | head -n 1 | sed -e 's/^NodeName=[^ ]* //' -e 's/ RealMemory=[0-9]*//')
mkdir -p "$work/state" "$work/spool" "$work/out"
cat > "$work/slurm.conf" <<CONF
ClusterName=platoon-ci
SlurmctldHost=$host(127.0.0.1)
SlurmctldPort=$ctld
SlurmdPort=$slurmd_port
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$work/munge/munge.socket.2
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
MpiDefault=none
MailProg=/bin/true
ReturnToService=2
MinJobAge=300
StateSaveLocation=$work/state
SlurmdSpoolDir=$work/spool
SlurmctldPidFile=$work/slurmctld.pid
SlurmdPidFile=$work/slurmd.pid
SlurmctldLogFile=$work/slurmctld.log
SlurmdLogFile=$work/slurmd.log
NodeName=$host NodeAddr=127.0.0.1 $node RealMemory=1000
PartitionName=debug Nodes=ALL Default=YES MaxTime=INFINITE State=UP
CONF
export SLURM_CONF=$work/slurm.conf
slurmctld -D -f "$SLURM_CONF" > "$work/slurmctld.out.log" 2>&1 &
pids+=($!)
slurmd -D -f "$SLURM_CONF" > "$work/slurmd.out.log" 2>&1 &
pids+=($!)
state=""
for _ in $(seq 60); do
  state=$(sinfo -h -o %T 2>/dev/null | head -n 1 || true)
  [ "$state" = "idle" ] && break
  sleep 0.5
done
[ "$state" = "idle" ] || { echo "slurm node not idle (state '$state')" >&2; exit 1; }

campaign="$repo/tests/data/small.toml"
"$platoon" campaign run "$campaign" --backend cpu --out "$work/whole" > "$work/whole.log"
read -r array merge < <(PLATOON="$platoon" PLATOON_ARGS="--backend cpu --threads 1" \
  "$repo/deploy/slurm/submit.sh" "$campaign" 3 "$work/out" --export=ALL)
echo "slurm e2e: array job $array, merge job $merge"
# waits (bounded) for the jobs given, then fails unless each completed
wait_jobs() {
  local deadline=$((SECONDS + 300)) j st
  while [ -n "$(squeue -h -j "$1,$2" 2>/dev/null)" ]; do
    [ $SECONDS -lt $deadline ] || { echo "slurm jobs still queued after 300 s" >&2; squeue >&2; exit 1; }
    sleep 1
  done
  for j in "$1" "$2"; do
    st=$(scontrol show job "$j" 2>/dev/null | grep -o 'JobState=[A-Z_]*' | sort -u | tr '\n' ' ')
    echo "slurm e2e: job $j: $st"
    case "$st" in *FAILED*|*CANCELLED*|*TIMEOUT*|*NODE_FAIL*) echo "job $j did not complete: $st" >&2; exit 1;; esac
  done
}
wait_jobs "$array" "$merge"
[ -f "$work/out/merged/runs.csv" ] || { echo "no merged result" >&2; exit 1; }
cmp "$work/whole/runs.csv" "$work/out/merged/runs.csv"
cmp "$work/whole/faults.csv" "$work/out/merged/faults.csv"
python3 - "$work/whole/summary.json" "$work/out/merged/summary.json" <<'PY'
import json, sys
a, b = (json.load(open(p)) for p in sys.argv[1:3])
for d in (a, b):
    d.pop("seconds", None)
    d.pop("backend", None)
if a != b:
    sys.exit("merged summary.json differs from the unsharded run")
PY
echo "slurm e2e: 3 shards run on Slurm and merged equal the unsharded run"

# a [rare] campaign the same way: each shard repeats the adaptation and runs
# its slice of the final stage; the merge equals the unsharded run
rare="$repo/tests/data/rare_sharded.toml"
"$platoon" campaign run "$rare" --backend cpu --out "$work/rare-whole" > "$work/rare-whole.log" 2>&1
read -r array merge < <(PLATOON="$platoon" PLATOON_ARGS="--backend cpu --threads 1" \
  "$repo/deploy/slurm/submit.sh" "$rare" 3 "$work/rare-out" --export=ALL)
echo "slurm e2e: [rare] array job $array, merge job $merge"
wait_jobs "$array" "$merge"
[ -f "$work/rare-out/merged/rare_runs.csv" ] || { echo "no merged [rare] result" >&2; tail -n 20 "$work"/rare-out/*.log >&2 || true; exit 1; }
cmp "$work/rare-whole/rare_runs.csv" "$work/rare-out/merged/rare_runs.csv"
python3 - "$work/rare-whole/summary.json" "$work/rare-out/merged/summary.json" <<'PY'
import json, sys
a, b = (json.load(open(p))["rare"] for p in sys.argv[1:3])
assert b["adaptations"] == 3, b["adaptations"]
for d in (a, b):
    for k in ("seconds", "simulations_spent", "adaptations"):
        d.pop(k, None)
if a != b:
    sys.exit("merged [rare] summary.json differs from the unsharded run")
PY
echo "slurm e2e: a [rare] campaign's 3 shards run on Slurm and merged equal the unsharded run"
echo "slurm-e2e: 2 passed, 0 failed"
