#!/usr/bin/env bash
# Wall time and peak memory of `platoon campaign run` against the number of
# runs and against the mission horizon (BENCHMARKS.md, "Scaling").
#
#   bash benches/scaling.sh [BINARY]     (default: target/release/platoon)
#
# Campaign: campaigns/coverage.toml (one random fault per run, policies
# `paper` and `none`, plus the fault-free reference: 3 lanes per run) on the
# CPU backend with all threads; the horizon is set by rewriting duration_s in
# a copy of the file. Prints Markdown table rows.
set -euo pipefail
bin=${1:-target/release/platoon}
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT

measure() { # file runs -> "wall_s peak_rss_kib"
    /usr/bin/time -f "%e %M" -o "$work/time" \
        "$bin" campaign run "$1" --runs "$2" --backend cpu --out "$work/out" >/dev/null 2>&1
    rm -rf "$work/out"
    cat "$work/time"
}

with_duration() { # seconds -> file
    local f="$work/coverage_$1.toml"
    sed "s/^duration_s = .*/duration_s = $1/" campaigns/coverage.toml >"$f"
    echo "$f"
}

echo "| runs | horizon [s] | lanes x steps | wall [s] | vehicle-steps/s | peak RSS [MiB] |"
echo "|---:|---:|---:|---:|---:|---:|"
row() { # file runs duration
    read -r wall rss < <(measure "$1" "$2")
    local steps lanes vs
    steps=$(awk -v d="$3" 'BEGIN { printf "%d", d / 0.001 + 0.5 }')
    lanes=$(( 3 * $2 ))
    vs=$(awk -v l="$lanes" -v s="$steps" -v w="$wall" 'BEGIN { printf "%.3g", l * s * 4 / w }')
    printf "| %s | %s | %s x %s | %s | %s | %.1f |\n" "$2" "$3" "$lanes" "$steps" "$wall" "$vs" \
        "$(awk -v k="$rss" 'BEGIN { print k / 1024 }')"
}

short=$(with_duration 2.0)
for runs in ${RUNS_LIST:-100 1000 10000 100000}; do
    row "$short" "$runs" 2.0
done
for d in ${HORIZONS:-2.0 5.0 10.0 20.0 40.0}; do
    row "$(with_duration "$d")" 1000 "$d"
done
