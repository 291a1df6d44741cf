#!/usr/bin/env bash
# Service-level measurements quoted in docs/benchmarks.md and docs/api.md: starts `gnpn serve` on loopback, calls it
# with curl and with a client generated from openapi/openapi.json, drives it with the HTTP
# driver twice (`gnpn bench --http`: the latency table, p50/p99 at concurrency 1 and 8; then
# `--load`: the 2-minute load test at concurrency 8, with the server's memory), then stops it
# with SIGTERM. Everything stays on 127.0.0.1.
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${OUT:-benchmarks/results/service}  # another folder for a variant, e.g. GNPN_POLICY_ARBITER=false
mkdir -p "$OUT"
PORT=${PORT:-8765}
URL="http://127.0.0.1:$PORT"
.venv/bin/gnpn serve --host 127.0.0.1 --port "$PORT" > "$OUT/server.log" 2>&1 &
SERVER=$!
trap 'kill -TERM $SERVER 2>/dev/null || true' EXIT
for _ in $(seq 120); do
  curl -sf "$URL/readyz" > /dev/null && break
  sleep 1
done
cat > "$OUT/example-request.json" <<'JSON'
{"robots": [{"id": "r1", "depot": [0.5, 0.5]}, {"id": "r2", "depot": [0.5, 0.5]}],
 "tasks": [{"id": "t1", "location": [0.1, 0.9]}, {"id": "t2", "location": [0.7, 0.2]},
           {"id": "t3", "location": [0.9, 0.8]}, {"id": "t4", "location": [0.2, 0.1]}],
 "objective": {"makespan_weight": 0.9}, "options": {"time_limit_ms": 0, "seed": 0}}
JSON
curl -s -i -X POST "$URL/allocate" -H 'Content-Type: application/json' -H 'X-Request-ID: demo-1' \
  --data @"$OUT/example-request.json" > "$OUT/curl-allocate.txt"
curl -s -X POST "$URL/allocate" -H 'Content-Type: application/json' \
  -d '{"robots": [{"id": "r1", "depot": [0, 0]}], "tasks": [{"id": "t1", "location": [1, NaN]}, {"id": "t1", "location": [2]}]}' \
  > "$OUT/curl-invalid.txt"
# Real fleets: a small request with every new field, and the warehouse example (chargers as
# ends, an open tour, speeds, service times, skills, ranges that leave tasks out).
cat > "$OUT/fleet-request.json" <<'JSON'
{"robots": [{"id": "picker", "depot": [0, 0], "start": [4, 2], "end": [0, 10], "speed": 1.2,
             "max_distance": 40, "skills": ["pick"]},
            {"id": "tugger", "depot": [10, 0], "open_tour": true, "max_duration": 30,
             "skills": ["pick", "tow"]}],
 "tasks": [{"id": "shelf-3", "location": [3, 7], "service_time": 20, "skills": ["pick"]},
           {"id": "cart-1", "location": [9, 6], "service_time": 5, "skills": ["tow"]},
           {"id": "shelf-9", "location": [6, 4], "priority": 10},
           {"id": "dock-far", "location": [60, 60]},
           {"id": "weld-1", "location": [5, 5], "skills": ["weld"]}],
 "options": {"time_limit_ms": 0}}
JSON
curl -s -X POST "$URL/allocate" -H 'Content-Type: application/json' \
  --data @"$OUT/fleet-request.json" > "$OUT/curl-fleet-small.json"
curl -s -X POST "$URL/allocate" -H 'Content-Type: application/json' \
  --data @examples/warehouse_fleet.json > "$OUT/curl-fleet.json"
rm -rf "$OUT/gnpn_client"
.venv/bin/openapi-python-client generate --path openapi/openapi.json --meta none \
  --output-path "$OUT/gnpn_client" > /dev/null
(cd "$OUT" && ../../../.venv/bin/python - "$URL" > client-call.txt <<'PY'
import sys
from gnpn_client import Client
from gnpn_client.api.allocation import allocate
from gnpn_client.models import AllocateOptions, AllocateRequest, Robot, Task
client = Client(base_url=sys.argv[1])
answer = allocate.sync(client=client, body=AllocateRequest(
    robots=[Robot(id="r1", depot=[0.5, 0.5]), Robot(id="r2", depot=[0.5, 0.5])],
    tasks=[Task(id="t1", location=[0.1, 0.9]), Task(id="t2", location=[0.7, 0.2]),
           Task(id="t3", location=[0.9, 0.8]), Task(id="t4", location=[0.2, 0.1])],
    options=AllocateOptions(time_limit_ms=200, seed=0)))
for route in answer.routes:
    print(route.robot_id, route.task_ids, round(route.length, 4))
print("makespan", round(answer.summary.makespan, 4), "model", answer.model.name, answer.model.version)
PY
)
rm -rf "$OUT/gnpn_client"
.venv/bin/gnpn bench --no-progress --http "$URL" --out "$OUT" > "$OUT/http-bench.log" 2>&1
.venv/bin/gnpn bench --http "$URL" --load --duration 120 --concurrency 8 \
  --server-pid "$SERVER" > "$OUT/loadtest.txt" 2>&1
kill -TERM $SERVER
wait $SERVER || true
trap - EXIT
echo "server exit after SIGTERM: see $OUT/server.log"
