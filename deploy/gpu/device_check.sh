#!/usr/bin/env bash
# One prepared check on a machine with a hardware GPU (for a session that is
# lent one): build, CPU-GPU parity, then the GPU mapping study and the CPU
# figures of the same host. Everything it prints also goes to $OUT (or ./out).
#
#   bash deploy/gpu/device_check.sh            # ~10 minutes on an H100 host
#
# Record the card, driver and the figures in BENCHMARKS.md.
set -uo pipefail
out=${OUT:-out}
mkdir -p "$out"
export XDG_RUNTIME_DIR=${XDG_RUNTIME_DIR:-$(mktemp -d)}
log() { echo "== $*" | tee -a "$out/check.log"; }
{
    log "host"; nproc; free -g; nvidia-smi || true
    log "build"; cargo build --release --bin platoon --tests 2>&1 | tail -3
    bin=target/release/platoon
    log "adapters"; $bin devices 2>&1 || true
    log "parity (CI=true: no adapter is a failure)"
    CI=true timeout 300 cargo test --release --test gpu_parity 2>&1 | tail -15
    log "gpu mapping study: workgroup size, 2^18 platoons x 10 s"
    timeout 240 $bin bench --backend gpu --platoons 262144 --duration 10 --repeat 3 \
        --workgroup-size 32,64,128,256 --json | tee "$out/gpu.jsonl"
    log "gpu at scale: 2^20 platoons x 60 s (the issue's million-platoon campaign)"
    timeout 240 $bin bench --backend gpu --platoons 1048576 --duration 60 --repeat 1 --json \
        | tee -a "$out/gpu.jsonl"
    log "cpu of the same host"
    timeout 120 $bin bench --backend cpu --platoons 4096 --duration 10 --repeat 3 --json \
        | tee "$out/cpu.jsonl"
} 2>&1 | tee -a "$out/check.log"
