"""``gnpn train``: run, resume and export a training run.

gnpn train --run-dir runs/main                      # new run with the default config
gnpn train --run-dir runs/main --resume             # continue where it stopped
gnpn train --run-dir runs/main --resume --config rl.toml --rl-steps 500   # ... with changes
gnpn train --run-dir runs/main --resume --export model_store/gnpn --export-only
torchrun --nproc_per_node 2 -m service.training.cli --run-dir runs/ddp   # DDP scale-out
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

import numpy as np

from ..core.generators import instance_set

# Groups of the trainer's evaluation table in the model card (seeds disjoint from benchmarks).
CARD_EVALUATION_GROUPS = (
    ("single", 50, 5),
    ("single", 100, 10),
    ("single", 200, 10),
    ("single", 500, 10),
    ("single", 1000, 10),
    ("multi", 50, 5),
    ("mixed", 50, 5),
)
CARD_EVALUATION_SEED = 4242
CARD_EVALUATION_COUNT = 32


def evaluation_table(network) -> dict:
    """The served greedy gnPN (``GnpnPolicy.propose``, the decoder's arbiter included) vs the
    non-learned baseline allocator, mean max tour, same LKH routing."""
    from ..heuristics.allocators import default_allocation
    from ..policy.policy import GnpnPolicy
    from ..routing.lkh import LKHSolver
    from ..routing.protocol import route_assignment

    solver = LKHSolver()
    served = GnpnPolicy(network, {"version": "evaluation"})
    table = {}
    for fleet, n, m in CARD_EVALUATION_GROUPS:
        problems = instance_set(n, m, CARD_EVALUATION_COUNT, CARD_EVALUATION_SEED, fleet)
        allocations = [served.propose(p, 0, 0)[0] for p in problems]
        learned = [
            route_assignment(p, a, solver).makespan(p) for p, a in zip(problems, allocations)
        ]
        baseline = [
            route_assignment(p, default_allocation(p), solver).makespan(p) for p in problems
        ]
        table[f"{fleet} n={n} m={m}"] = {
            "instances": CARD_EVALUATION_COUNT,
            "seed": CARD_EVALUATION_SEED,
            "gnpn_greedy_max_tour": round(float(np.mean(learned)), 4),
            "baseline_allocator_max_tour": round(float(np.mean(baseline)), 4),
        }
    return table


def _add_arguments(parser: argparse.ArgumentParser) -> None:
    from .config import TrainConfig

    parser.add_argument("--run-dir", default="runs/main", help="logs and resumable state")
    parser.add_argument("--resume", action="store_true", help="continue from --run-dir")
    parser.add_argument("--until-step", type=int, default=None, help="stop after this step")
    parser.add_argument("--export", default=None, help="write the served checkpoint here")
    parser.add_argument("--export-only", action="store_true", help="no training, just export")
    parser.add_argument(
        "--export-current",
        action="store_true",
        help="export the run's current model, not the better of it and the REINFORCE baseline "
        "on the evaluation set (for a model chosen on other instances, e.g. validation probes)",
    )
    parser.add_argument("--quiet", action="store_true")
    parser.add_argument(
        "--config",
        default=None,
        help="TOML file of TrainConfig fields (flags override it; with --resume, the fields "
        "to change)",
    )
    parser.add_argument("--init-from", default=None, help="start from this checkpoint's weights")
    parser.add_argument(
        "--teacher-dataset",
        dest="teacher_dataset",
        default=None,
        help="imitate search-refined allocations from this .npz",
    )
    for field in dataclasses.fields(TrainConfig):
        if field.type in ("int", "float", "int | None", "float | None"):
            kind = float if field.type.startswith("float") else int
            flag = "--" + field.name.replace("_", "-")
            parser.add_argument(flag, dest=field.name, type=kind, default=None)


def run(args: argparse.Namespace) -> int:
    from ..core.errors import InvalidParameterError

    try:
        return _run(args)
    except InvalidParameterError as exc:  # a bad config value or file: say which, no trace
        raise SystemExit(f"gnpn train: {exc}") from exc


def _run(args: argparse.Namespace) -> int:
    from .trainer import TrainConfig, Trainer

    overrides = {
        f.name: getattr(args, f.name)
        for f in dataclasses.fields(TrainConfig)
        if getattr(args, f.name, None) is not None
    }
    run_dir = Path(args.run_dir)
    if args.resume:
        if args.config:  # a resumed run's fields changed from a file (flags still win)
            overrides = {**_resume_overrides(args.config), **overrides}
        trainer = Trainer.resume(run_dir, quiet=args.quiet, **overrides)
    else:
        if (run_dir / "state.json").exists():
            raise SystemExit(f"{run_dir} already holds a run: pass --resume or another --run-dir")
        base = TrainConfig.from_toml(args.config) if args.config else TrainConfig()
        config = TrainConfig.from_dict({**base.to_dict(), **overrides})
        trainer = Trainer(config, run_dir, quiet=args.quiet)
        if args.init_from:
            trainer.initialize_from(args.init_from)
        run_dir.mkdir(parents=True, exist_ok=True)
        (run_dir / "config.json").write_text(json.dumps(trainer.config.to_dict(), indent=2))
    try:
        if not args.export_only:
            trainer.run(until_step=args.until_step)
        if args.export and trainer.rank == 0:
            network = trainer.network if args.export_current else trainer.best_network()
            card = trainer.export(args.export, evaluation_table(network), network=network)
            print(json.dumps(card["evaluation"], indent=2))
    finally:
        trainer.close()
    return 0


def _resume_overrides(path: str) -> dict:
    """The fields a TOML file sets for a resumed run: any but the architecture, which the
    saved weights fix (``fleet_weights``, ``curriculum``, sizes, rates, noise, ...)."""
    from ..core.errors import InvalidParameterError
    from .trainer import TrainConfig

    data = TrainConfig.toml_fields(path)
    if "architecture" in data:
        raise InvalidParameterError("a resumed run keeps its architecture (its weights fix it)")
    return data


def register(subparsers) -> None:
    parser = subparsers.add_parser("train", help="train the gnPN policy (Algorithm 1)")
    _add_arguments(parser)
    parser.set_defaults(func=run)


def main() -> int:  # torchrun entry point: python -m service.training.cli
    parser = argparse.ArgumentParser(prog="gnpn-train")
    _add_arguments(parser)
    return run(parser.parse_args())


if __name__ == "__main__":
    raise SystemExit(main())
