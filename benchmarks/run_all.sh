#!/usr/bin/env bash
# The benchmark run whose tables the README quotes. Two streams run side by side (one per core,
# every method is single-threaded), about 30 minutes on the 2-core development machine.
#   bash benchmarks/run_all.sh            # then read benchmarks/results/*/bench.md
# Instance counts are below the issue's defaults for the time-limited rows (they cost 1-100 s
# per instance); every table states its counts, and `gnpn bench` with no options runs the full
# protocol (several hours).
set -euo pipefail
cd "$(dirname "$0")/.."
BENCH=".venv/bin/gnpn bench --no-progress"
OUT=benchmarks/results
SMALL=uniform-50x5,uniform-50x10,uniform-100x5,uniform-100x10,uniform-200x5,uniform-200x10
FLEETS=multi-50x5,mixed-50x5,multi-100x10,mixed-100x10,clustered-100x5

stream_a() {
  # Fast rows on every set at the issue's default counts (200 / 50 / 20 instances).
  $BENCH --methods gnpn,gnpn-best16,untrained,sweep,nearest-depot --no-curve --out $OUT/fast
  # Large instances with their budgets (5 s at n = 500, 10 s at n = 1000).
  $BENCH --sets uniform-500x10,uniform-1000x10 --methods gnpn,gnpn-refine,baseline-refine,ortools \
    --instances 10 --ortools-instances 10 --no-curve --out $OUT/large
  # mTSPLib (2 s budget), every row, route drawings, and the quality-versus-time curve.
  $BENCH --sets mtsplib --curve-instances 10 --out $OUT/mtsplib
}

stream_b() {
  # Time-boxed rows for n <= 200 and the other fleets (1 s budget), OR-Tools at 1 s and 10 s.
  $BENCH --sets $SMALL,$FLEETS --methods gnpn,gnpn-refine,baseline-refine,ortools,ortools-10x \
    --instances 10 --ortools-instances 10 --no-curve --out $OUT/refine
}

stream_a > $OUT/stream_a.log 2>&1 &
a=$!
stream_b > $OUT/stream_b.log 2>&1 &
b=$!
wait $a
wait $b
echo "done: $OUT/{fast,large,mtsplib,refine}/bench.md"
