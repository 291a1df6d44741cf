"""End-to-end tests of `gnpn bench`: --quick once, and the policy rows on a tiny checkpoint."""

import json

import numpy as np
import pytest

from service.cli import main
from service.core import load_mtsplib


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    """`gnpn bench --quick` with whatever methods this checkout can run."""
    out = tmp_path_factory.mktemp("quick")
    status = main(["bench", "--quick", "--out", str(out), "--no-progress"])
    return status, out


# How long --quick takes is the benchmark's own measurement (its table prints every row's
# time), not a verdict here: a loaded machine is slower and must still pass.
def test_quick_exits_0_and_writes_everything(quick_run):
    """--quick exits 0 and writes the table, the JSON and both figures."""
    status, out = quick_run
    assert status == 0
    for name in ("bench.md", "bench.json", "mtsplib-routes.png", "quality-vs-time.png"):
        assert (out / name).stat().st_size > 0, name


def test_quick_scores_every_instance_from_its_routes(quick_run):
    """Every non-OR-Tools row solved every instance, and eil51's lengths match its routes."""
    _, out = quick_run
    data = json.loads((out / "bench.json").read_text())
    assert data["machine"]["cpu_cores"] and data["machine"]["versions"]["elkai"]
    records = data["instances"]
    assert {r["set"] for r in records} == {"uniform-50x5", "uniform-100x10", "mtsplib-eil51"}
    assert all(r["solved"] for r in records if not r["method"].startswith("ortools"))
    eil51 = load_mtsplib("eil51")
    for r in (r for r in records if r["set"] == "mtsplib-eil51" and r["solved"]):
        lengths = []
        for robot, route in enumerate(r["routes"]):
            path = np.vstack([eil51.depots[robot], eil51.tasks[route], eil51.depots[robot]])
            lengths.append(np.hypot(*np.diff(path, axis=0).T).sum() if route else 0.0)
        assert r["max_length"] == pytest.approx(max(lengths))
        assert sorted(t for route in r["routes"] for t in route) == list(range(50))


def test_quick_table_shows_rows_gaps_and_published_values(quick_run):
    """The markdown has our rows with gaps, the paper's values labelled published, and the
    reason for every skipped row."""
    _, out = quick_run
    text = (out / "bench.md").read_text()
    data = json.loads((out / "bench.json").read_text())
    assert "| sweep + LKH |" in text and "OR-Tools (10×T)" in text
    assert "| gnPN (published) | 2.174 · 0.001 s | 2.068 · 0.004 s |" in text
    assert "vs best known" in text and "## Quality versus time" in text
    cells = {(c["set"], c["method"]): c for c in data["cells"]}
    gaps = [c["gap"] for c in cells.values() if c["gap"] is not None]
    assert gaps and min(gaps) >= 0.0  # measured against the best answer on each instance
    for skipped in data["skipped"]:
        assert f"`{skipped['method']}`: {skipped['reason']}" in text


def test_policy_rows_run_on_a_checkpoint(tmp_path):
    """With a checkpoint, gnPN greedy, best-of-K and the untrained network are all rows."""
    checkpoint = pytest.importorskip("service.policy.checkpoint")
    checkpoint.random_checkpoint(tmp_path / "model")
    status = main(
        [
            "bench",
            "--sets",
            "uniform-50x5",
            "--instances",
            "2",
            "--methods",
            "gnpn,gnpn-best4,untrained",
            "--model",
            str(tmp_path / "model"),
            "--out",
            str(tmp_path / "out"),
            "--no-curve",
            "--no-plots",
            "--no-progress",
        ]
    )
    assert status == 0
    data = json.loads((tmp_path / "out" / "bench.json").read_text())
    assert data["skipped"] == []
    labels = [m["label"] for m in data["methods"]]
    assert labels == [
        "gnPN greedy",
        "gnPN, best of greedy + 4 samples",
        "untrained gnPN (random weights) greedy",
    ]
    assert len(data["instances"]) == 6 and all(r["solved"] for r in data["instances"])
    assert all(r["timings_ms"]["inference_ms"] > 0 for r in data["instances"])


def test_a_solution_limit_below_one_is_a_usage_error(tmp_path, capsys):
    """--ortools-solution-limit 0 exits 2 with the reason, before any work."""
    assert main(["bench", "--ortools-solution-limit", "0", "--out", str(tmp_path)]) == 2
    assert "--ortools-solution-limit must be >= 1" in capsys.readouterr().err


def test_unknown_method_is_a_usage_error(tmp_path, capsys):
    """A typo in --methods exits 2 with the list of valid keys."""
    assert main(["bench", "--methods", "sweeep", "--out", str(tmp_path)]) == 2
    assert "unknown method 'sweeep'" in capsys.readouterr().err
