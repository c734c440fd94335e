#!/usr/bin/env bash
# One prepared check on a machine with a hardware GPU (for a session that is
# lent one), within 10 minutes: the binary (built here, or one built
# beforehand), the adapters, CPU-GPU parity of both GPU mappings, the
# mapping study (both mappings at several workgroup sizes, device time from
# timestamp queries), one campaign at scale, the CPU of the same host.
# Everything goes to $OUT (default ./out): check.log (all output),
# *.jsonl (one `platoon bench --json` object a line), parity/ (the
# campaigns' runs.csv), status.txt (one line a step: ok or FAILED), and
# summary.txt (the figures, one line a measurement).
#
#   bash deploy/gpu/device_check.sh                       # builds (cargo) first
#   PLATOON_BIN=path/to/platoon bash deploy/gpu/device_check.sh   # or: ... device_check.sh path/to/platoon
#
# A host without the crates (no network) takes a binary built beforehand:
# `cargo build --release --bin platoon`, then carry target/release/platoon.
# The parity check needs nothing but the binary: the same campaign on the
# CPU and on each GPU mapping; the two mappings must give the same runs.csv
# byte for byte, and each must agree with the CPU's outcome class on at
# least 99 % of the rows (gpu_parity's criterion). With IT_BIN (the test
# binary `target/release/deps/it-*`) or cargo and the sources, the parity
# tests run too.
#
# Sizes (environment; the defaults are for an H100, SMALL=1 gives a
# lavapipe-sized self-test): PLATOONS, DURATION, REPEAT, WORKGROUPS,
# MAPPINGS, SCALE_PLATOONS, SCALE_DURATION, PARITY_RUNS (of coverage.toml's
# 30 s), CPU_PLATOONS.
# The exit status is 0 when every step passed, 1 otherwise. Step limits:
# build 240 s, adapters 30, parity 90, parity tests 120, study 180, scale
# 45 per mapping, CPU 40; the whole within BUDGET_S (570 s).
#
# Record the card, driver, figures and the chosen mapping in BENCHMARKS.md.
set -uo pipefail
out=${OUT:-out}
mkdir -p "$out" "$out/parity"
out=$(cd "$out" && pwd)
export XDG_RUNTIME_DIR=${XDG_RUNTIME_DIR:-$(mktemp -d)}
here=$(cd "$(dirname "$0")/../.." && pwd)
cd "$here" || exit 1

if [ "${SMALL:-0}" = 1 ]; then
    d_platoons=64 d_duration=0.2 d_repeat=1 d_workgroups=8,64 d_scale=256 d_scale_s=0.5
    d_parity=6 d_cpu=256
else
    # sized to finish in time even at 2e8 vehicle-steps/s (each step has its
    # own time limit; one that runs out is FAILED in status.txt, the rest go on)
    d_platoons=65536 d_duration=4 d_repeat=2 d_workgroups=32,64,128,256 d_scale=1048576
    d_scale_s=5 d_parity=256 d_cpu=4096
fi
PLATOONS=${PLATOONS:-$d_platoons}
DURATION=${DURATION:-$d_duration}
REPEAT=${REPEAT:-$d_repeat}
WORKGROUPS=${WORKGROUPS:-$d_workgroups}
MAPPINGS=${MAPPINGS:-lane,vehicle}
SCALE_PLATOONS=${SCALE_PLATOONS:-$d_scale}
SCALE_DURATION=${SCALE_DURATION:-$d_scale_s}
PARITY_RUNS=${PARITY_RUNS:-$d_parity}
CPU_PLATOONS=${CPU_PLATOONS:-$d_cpu}

: >"$out/status.txt"
failed=0
log() { echo "== $*" | tee -a "$out/check.log"; }
# The whole check stays within BUDGET_S seconds (default 570): a step gets
# its own limit or what is left, whichever is less; none starts with less
# than 10 s left.
BUDGET_S=${BUDGET_S:-570}
# step NAME SECONDS CMD...: runs CMD under a time limit, output to the log
step() {
    local name=$1 limit=$2
    shift 2
    local left=$((BUDGET_S - SECONDS))
    if [ $left -lt 10 ]; then
        echo "SKIPPED $name (the ${BUDGET_S} s budget is spent)" >>"$out/status.txt"
        failed=1
        return 1
    fi
    [ "$limit" -gt $left ] && limit=$left
    log "$name"
    local t0=$SECONDS
    timeout "$limit" "$@" >>"$out/check.log" 2>&1
    local rc=$?
    if [ $rc = 0 ]; then
        echo "ok $name ($((SECONDS - t0)) s)" >>"$out/status.txt"
    else
        echo "FAILED $name (exit $rc after $((SECONDS - t0)) s)" >>"$out/status.txt"
        failed=1
    fi
    return $rc
}

log "host"
{ date -u; uname -a; nproc; free -g; nvidia-smi || true; } >>"$out/check.log" 2>&1

bin=${1:-${PLATOON_BIN:-}}
if [ -z "$bin" ]; then
    step "build (release)" 240 cargo build --release --bin platoon --tests
    bin=target/release/platoon
fi
if [ ! -x "$bin" ]; then
    echo "FAILED no binary at $bin" >>"$out/status.txt"
    cat "$out/status.txt"
    exit 1
fi
bin=$(cd "$(dirname "$bin")" && pwd)/$(basename "$bin")
step "adapters" 30 "$bin" devices

# ---- parity: the CPU and each GPU mapping on the same campaign ----
parity() {
    local p=$out/parity
    rm -rf "$p"/cpu "$p"/lane "$p"/vehicle
    local file=campaigns/coverage.toml
    "$bin" campaign run "$file" --runs "$PARITY_RUNS" --backend cpu --out "$p/cpu" -q || return 1
    local m
    for m in lane vehicle; do
        "$bin" campaign run "$file" --runs "$PARITY_RUNS" --backend gpu --gpu-mapping "$m" \
            --out "$p/$m" -q || return 1
    done
    if ! cmp "$p/lane/runs.csv" "$p/vehicle/runs.csv"; then
        echo "the lane and vehicle mappings differ"
        return 1
    fi
    for m in lane vehicle; do
        paste -d, <(cut -d, -f1-3 "$p/cpu/runs.csv") <(cut -d, -f1-3 "$p/$m/runs.csv") | awk -F, -v m="$m" '
            NR > 1 { rows++; if ($1 != $4 || $2 != $5) keyerr++; if ($3 != $6) differ++ }
            END {
                printf "%s mapping: outcome class differs from the CPU in %d of %d rows\n", m, differ, rows
                exit (keyerr > 0 || rows == 0 || differ * 100 > rows) ? 1 : 0
            }' || return 1
    done
}
export out bin PARITY_RUNS
export -f parity
step "parity: coverage.toml, $PARITY_RUNS runs, CPU and both GPU mappings" 90 bash -c parity
if [ -n "${IT_BIN:-}" ]; then
    step "parity tests ($IT_BIN)" 120 env CI=true "$IT_BIN" gpu_parity:: gpu_mapping::
elif [ -z "${1:-${PLATOON_BIN:-}}" ]; then
    step "parity tests (cargo test --release)" 120 \
        env CI=true cargo test --release --test it -- gpu_parity:: gpu_mapping::
fi

# ---- the mapping study and the scale run ----
step "gpu: mappings $MAPPINGS x workgroups $WORKGROUPS, $PLATOONS platoons x $DURATION s" 180 \
    sh -c "'$bin' bench --backend gpu --gpu-mapping '$MAPPINGS' --workgroup-size '$WORKGROUPS' \
        --platoons '$PLATOONS' --duration '$DURATION' --repeat '$REPEAT' --json >'$out/gpu.jsonl'"
: >"$out/gpu_scale.jsonl"
for m in ${MAPPINGS//,/ }; do
    step "gpu at scale: $m mapping, $SCALE_PLATOONS platoons x $SCALE_DURATION s" 45 \
        sh -c "'$bin' bench --backend gpu --gpu-mapping '$m' --platoons '$SCALE_PLATOONS' \
            --duration '$SCALE_DURATION' --repeat 1 --json >>'$out/gpu_scale.jsonl'"
done
step "cpu of the same host: $CPU_PLATOONS platoons x $DURATION s" 40 \
    sh -c "'$bin' bench --backend cpu --platoons '$CPU_PLATOONS' --duration '$DURATION' \
        --repeat '$REPEAT' --json >'$out/cpu.jsonl'"

# ---- summary: one line a measurement ----
field() { grep -o "\"$1\":[^,}]*" | head -1 | cut -d: -f2- | tr -d '"'; }
{
    echo "device_check $(date -u +%FT%TZ)"
    for f in gpu.jsonl gpu_scale.jsonl cpu.jsonl; do
        [ -s "$out/$f" ] || continue
        while IFS= read -r line; do
            printf '%-15s %-8s mapping %-7s wg %-5s %8s platoons x %7s steps: %s vehicle-steps/s end to end, kernel %s s of %s s, %s FLOP/vehicle-step, %s B/vehicle-step, %s\n' \
                "$f" "$(echo "$line" | field backend)" "$(echo "$line" | field gpu_mapping)" \
                "$(echo "$line" | field workgroup_size)" "$(echo "$line" | field platoons)" \
                "$(echo "$line" | field steps)" "$(echo "$line" | field vehicle_steps_per_s)" \
                "$(echo "$line" | field kernel_seconds)" "$(echo "$line" | field seconds)" \
                "$(echo "$line" | field flops_per_vehicle_step)" \
                "$(echo "$line" | field bytes_per_vehicle_step)" \
                "$(echo "$line" | grep -o '"adapter":"[^"]*"' | cut -d'"' -f4)"
        done <"$out/$f"
    done
    grep "mapping: outcome class" "$out/check.log" || true
    cat "$out/status.txt"
} >"$out/summary.txt"
cat "$out/summary.txt"
exit $failed
