#!/usr/bin/env bash
# The benchmark run whose tables docs/benchmarks.md quotes. Two streams run side by side (one per core,
# every method is single-threaded), about an hour on the 2-core development machine.
#   bash benchmarks/run_all.sh              # then read benchmarks/results/*/bench.md
#   bash benchmarks/run_all.sh constrained  # only the constrained sets (~30 min on one core)
#   bash benchmarks/run_all.sh windows      # the window sets at reduced counts (~20 min)
#   bash benchmarks/run_all.sh shipments    # the pickup-and-delivery sets, 5 instances (~20 min)
#   bash benchmarks/run_all.sh search       # the search at full counts, both cores (~70 min)
#   bash benchmarks/run_all.sh policy       # the policy's tables: fast rows, quality vs budget (~35 min)
# Instance counts are below the protocol's defaults (docs/benchmarks.md) for the time-limited
# rows (they cost 1-100 s per instance); every table states its counts, and `gnpn bench` with no
# options runs the full protocol (several hours).
set -euo pipefail
cd "$(dirname "$0")/.."
BENCH=".venv/bin/gnpn bench --no-progress"
OUT=benchmarks/results
SMALL=uniform-50x5,uniform-50x10,uniform-100x5,uniform-100x10,uniform-200x5,uniform-200x10
FLEETS=multi-50x5,mixed-50x5,multi-100x10,mixed-100x10,clustered-100x5

# Each run's log goes next to its results (benchmarks/results/<run>.log): exactly the files
# committed under benchmarks/results (compare with `git ls-files benchmarks/results`).
run() {
  local name=$1
  shift
  $BENCH "$@" --out "$OUT/$name" > "$OUT/$name.log" 2>&1
}

# Real fleets' rules (speeds, service times, a range limit, open tours, chargers, skills; the
# group `constrained`): gnPN fast path and refine (T = 1 s), the constraint-aware non-learned
# baseline, OR-Tools with the same constraints at T and 10 T. Every answer goes through the
# independent validator (the count that passed is in bench.md). bench.md records the command,
# the commit and the model's sha256.
constrained() {
  run constrained --sets constrained \
    --methods gnpn,gnpn-served,gnpn-served-refine,baseline,ortools,ortools-10x \
    --instances 20 --refine-instances 10 --ortools-instances 10 --no-curve
}

# Time windows and shifts (the group `windows`: the window families of
# service/bench/window_sets.py on uniform (100, 5), (200, 10) and warehouse (100, 5)): the
# fast paths, the served refine (T = 1 s), OR-Tools with a time dimension at T and 10 T; every
# plan re-timed by the validator. Reduced counts (8 instances per set, OR-Tools on 5).
windows() {
  run windows --sets windows \
    --methods gnpn,gnpn-served,gnpn-served-refine,baseline,ortools,ortools-10x \
    --instances 8 --ortools-instances 5 --no-curve --no-plots
}

# Deliveries (the group `shipments`: the pickup-and-delivery families of
# service/bench/shipment_sets.py, built as request bodies and parsed by the API): the fast
# paths, the served refine (T = 1 s), the non-learned baseline, OR-Tools with pickup and
# delivery and capacity dimensions at T and 10 T; every answer's loads, pairs and order
# re-read from its request body by the validator. Reduced counts (5 instances per set).
shipments() {
  run shipments --sets shipments \
    --methods gnpn,gnpn-served,gnpn-served-refine,baseline,ortools,ortools-10x \
    --instances 5 --ortools-instances 5 --no-curve --no-plots
}

# The search at the protocol's full instance counts, one stream at a time: every refine row
# runs as the service does on an idle 2-core machine (the request's own search and one helper
# search process, --search-workers 1), so nothing else may run beside it. About 70 minutes.
search() {
  local W="--search-workers 1"
  # n <= 200 at T = 1 s on all 200 instances of each set
  run search-small --sets $SMALL --methods gnpn-served-refine $W --no-curve
  # 3 s on the first 50 instances of each set
  run search-3s --sets $SMALL --methods gnpn-served-refine --time-limit-ms 3000 --instances 50 \
    $W --no-curve
  # n = 500 (50 instances, 5 s), n = 1000 (20, 10 s), (1000, 20) (20, 10 s), (2000, 20) (20, 20 s);
  # OR-Tools at the same budgets on the first 5
  run search-large --sets uniform-500x10,uniform-1000x10,large \
    --methods sweep,gnpn-served,gnpn-served-refine,ortools --ortools-instances 5 $W --no-curve
  # other fleets: the service's search against OR-Tools at 1 s and 10 s on the same 10 instances
  run search-fleets --sets $FLEETS --methods gnpn-served-refine,ortools,ortools-10x \
    --instances 10 --ortools-instances 10 $W --no-curve
  # the quality-versus-time curve on uniform-100x10 (20 instances): policy start, sweep start,
  # both (as served), OR-Tools
  run search-curve --sets uniform-100x10 --methods gnpn --instances 20 --curve-instances 20 \
    --curve-budgets 0,100,300,1000,3000 $W
  # mTSPLib with m = 2, 3, 5, 7 robots (2 s), OR-Tools at 2 s and 20 s
  run search-mtsplib --sets mtsplib --methods gnpn,gnpn-served-refine,ortools,ortools-10x $W \
    --no-curve
}

# The learned policy: the fast rows at the protocol's full counts (stream A) and, beside them, the
# quality-versus-budget table (stream B): the policy's start against the sweep / nearest-depot
# start, each alone (0 ms) and refined for 100 ms, 300 ms and 1 s on the same 40 instances of
# every set of the refine table. Then the policy's stages on one core (hardening/forward-timing).
policy() {
  run fast --sets protocol,fleets,mtsplib,matrix \
    --methods gnpn,gnpn-plain,gnpn-best16,untrained,sweep,nearest-depot --no-curve &
  local a=$!
  run budget --sets $SMALL,$FLEETS \
    --methods gnpn,gnpn-refine100,gnpn-refine300,gnpn-refine1000,baseline,baseline-refine100,baseline-refine300,baseline-refine1000 \
    --instances 40 --no-curve &
  local b=$!
  wait $a
  wait $b
  mkdir -p "$OUT/hardening"
  .venv/bin/python benchmarks/tools/forward_timing.py > "$OUT/hardening/forward_timing.log" 2>&1
}

if [[ "${1:-all}" == policy ]]; then
  policy
  echo "done: $OUT/{fast,budget}/bench.md and $OUT/hardening/forward-timing.md"
  exit 0
fi
if [[ "${1:-all}" == constrained ]]; then
  constrained
  echo "done: $OUT/constrained/bench.md"
  exit 0
fi
if [[ "${1:-all}" == windows ]]; then
  windows
  echo "done: $OUT/windows/bench.md"
  exit 0
fi
if [[ "${1:-all}" == shipments ]]; then
  shipments
  echo "done: $OUT/shipments/bench.md"
  exit 0
fi
if [[ "${1:-all}" == search ]]; then
  search
  echo "done: $OUT/search-{small,3s,large,fleets,curve,mtsplib}/bench.md"
  exit 0
fi

stream_a() {
  # Fast rows on every set but the constrained ones at the protocol's default counts
  # (200 / 50 / 20 instances).
  run fast --sets protocol,fleets,mtsplib,matrix \
    --methods gnpn,gnpn-plain,gnpn-best16,untrained,sweep,nearest-depot --no-curve
  # Large instances with their budgets (5 s at n = 500, 10 s at n = 1000).
  run large --sets uniform-500x10,uniform-1000x10 --methods gnpn,gnpn-refine,baseline-refine,ortools \
    --instances 10 --ortools-instances 10 --no-curve
  # mTSPLib (2 s budget), every row, route drawings, and the quality-versus-time curve.
  run mtsplib --sets mtsplib --curve-instances 10
  constrained
}

stream_b() {
  # Time-boxed rows for n <= 200 and the other fleets (1 s budget), OR-Tools at 1 s and 10 s.
  run refine --sets $SMALL,$FLEETS --methods gnpn,gnpn-refine,baseline-refine,ortools,ortools-10x \
    --instances 10 --ortools-instances 10 --no-curve
  # Travel-cost matrices (warehouse aisles, one-way aisles, a Euclidean matrix): one BLAS
  # thread, as the service runs it per solve (the MDS embedding is a matrix product).
  OPENBLAS_NUM_THREADS=1 run matrix --sets matrix,uniform-100x10 \
    --methods gnpn,gnpn-served,gnpn-mds,gnpn-mds-served,nearest-depot,gnpn-refine,gnpn-served-refine,gnpn-mds-refine,nearest-depot-refine,ortools,ortools-10x \
    --instances 50 --refine-instances 10 --ortools-instances 10 --no-curve
}

# Service-level measurements, one at a time on a quiet machine (benchmarks/results/hardening):
# the fast path at the caps, a request's peak memory, the event loop under large bodies, LKH
# worker memory, and a request with a 2,000-location matrix.
hardening() {
  local tool
  for tool in fast_path_caps request_memory loop_latency worker_rss matrix_request forward_timing; do
    .venv/bin/python "benchmarks/tools/$tool.py" > "$OUT/hardening/$tool.log" 2>&1
  done
}

stream_a &
a=$!
stream_b &
b=$!
wait $a
wait $b
mkdir -p "$OUT/hardening"
hardening
echo "done: $OUT/{fast,large,mtsplib,constrained,refine,matrix}/bench.md and $OUT/hardening/*.md"
