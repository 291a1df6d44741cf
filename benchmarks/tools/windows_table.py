"""The window sets' targets, instance by instance, from a ``gnpn bench --sets windows`` run.

    .venv/bin/python benchmarks/tools/windows_table.py [benchmarks/results/windows/bench.json] [K]

For each window set, on the instances OR-Tools ran on (the first ``--ortools-instances``),
each row's mean makespan (latest end time) and the tasks it left out, summed, and the two
targets compared per instance, lexicographically as the service ranks plans (fewer tasks
left out first, then the makespan): ``refine (T) vs OR-Tools (10 T)`` and ``fast path vs
OR-Tools (T)`` as wins / ties / losses (a tie: the same tasks left out and makespans within
0.1 %; an instance a row did not answer counts as a loss for that row). K: only the first K
of those instances. The numbers are the committed run's; its machine and load are in its
``bench.md``.
"""

from __future__ import annotations

import json
import sys
from collections import defaultdict
from pathlib import Path

ROWS = {
    "gnpn-served": "fast path",
    "gnpn-served-refine": "refine (T)",
    "ortools": "OR-Tools (T)",
    "ortools-10x": "OR-Tools (10 T)",
}
TIE = 1e-3


def _rank(entry: dict | None) -> tuple[float, float]:
    if entry is None or not entry.get("solved"):
        return (float("inf"), float("inf"))
    return (float(entry.get("unassigned") or 0), float(entry["makespan"]))


def _compare(ours: dict | None, theirs: dict | None) -> str:
    a, b = _rank(ours), _rank(theirs)
    if a[0] == b[0] and (a[1] == b[1] or abs(a[1] - b[1]) <= TIE * max(abs(b[1]), 1e-12)):
        return "tie"
    return "win" if a < b else "loss"


def main() -> int:
    path = Path(sys.argv[1] if len(sys.argv) > 1 else "benchmarks/results/windows/bench.json")
    data = json.loads(path.read_text())
    limit = data["config"].get("ortools_instances")
    first = int(sys.argv[2]) if len(sys.argv) > 2 else None
    runs: dict[str, dict[str, dict[int, dict]]] = defaultdict(lambda: defaultdict(dict))
    for entry in data["instances"]:
        runs[entry["set"]][entry["method"]][int(entry["instance"])] = entry
    print(
        f"{path}: commit {(data['machine'].get('git_commit') or 'unknown')[:12]}, OR-Tools on "
        f"the first {limit} instances of each set" + (f", the first {first} here" if first else "")
    )
    header = " | ".join(ROWS.values())
    print(f"| set | {header} | refine vs OR-Tools 10 T | fast path vs OR-Tools T |")
    print("|---|" + "---|" * (len(ROWS) + 2))
    for bench_set in data["sets"]:
        name = bench_set["name"]
        methods = runs.get(name, {})
        shared = sorted(methods.get("ortools-10x", {}))[:first]
        cells = []
        for key in ROWS:
            entries = [methods.get(key, {}).get(i) for i in shared]
            answered = [e for e in entries if e is not None and e.get("solved")]
            if not answered:
                cells.append("no answer")
                continue
            mean = sum(float(e["makespan"]) for e in answered) / len(answered)
            out = sum(int(e.get("unassigned") or 0) for e in answered)
            note = "" if len(answered) == len(shared) else f" ({len(answered)}/{len(shared)})"
            cells.append(f"{mean:.4g} · {out} out{note}")
        verdicts = []
        for ours, theirs in (("gnpn-served-refine", "ortools-10x"), ("gnpn-served", "ortools")):
            tally = {"win": 0, "tie": 0, "loss": 0}
            for i in shared:
                tally[_compare(methods.get(ours, {}).get(i), methods.get(theirs, {}).get(i))] += 1
            verdicts.append(f"{tally['win']} / {tally['tie']} / {tally['loss']}")
        print(f"| {name} | " + " | ".join(cells + verdicts) + " |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
