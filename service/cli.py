"""``gnpn`` command line: each subcommand lives with the package it drives.

Sub-modules are imported lazily, so ``gnpn solve --allocator sweep`` never loads torch and
``gnpn serve`` never loads the trainer.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

# subcommand -> module with ``register(subparsers)``; the module's parser sets ``func``.
SUBCOMMANDS = {
    "solve": "service.solve_cli",
    "serve": "service.api.cli",
    "openapi": "service.api.cli",
    "train": "service.training.cli",
    "bench": "service.bench.cli",
}


def build_parser(argv: list[str]) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="gnpn", description=__doc__.splitlines()[0])
    subparsers = parser.add_subparsers(dest="command", required=True)
    wanted = argv[0] if argv and argv[0] in SUBCOMMANDS else None
    registered: set[str] = set()
    for name, module_name in SUBCOMMANDS.items():
        if module_name in registered:
            continue
        if wanted is not None and SUBCOMMANDS[wanted] != module_name:
            subparsers.add_parser(name)  # listed in --help, loaded only when used
            continue
        importlib.import_module(module_name).register(subparsers)
        registered.add(module_name)
    return parser


#: Subcommands that solve requests: numpy's BLAS gets one thread there (set before numpy is
#: first imported). Its only large products are the MDS embedding of a matrix request, which a
#: pool of threads made 100x slower on a loaded 2-core machine (85-130 ms against 1 ms for 100
#: locations) while the solve threads already keep the cores busy.
_ONE_BLAS_THREAD = ("serve", "solve")


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] in _ONE_BLAS_THREAD:
        for variable in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
            os.environ.setdefault(variable, "1")
    args = build_parser(argv).parse_args(argv)
    return int(args.func(args) or 0)


if __name__ == "__main__":
    raise SystemExit(main())
