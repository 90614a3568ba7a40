"""The ``tmt`` command. Each part of the project registers its own subcommands."""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence

from tmt.errors import InputError

# Each module has ``register(subparsers)``; a subcommand sets ``func(args) -> int``.
_COMMAND_MODULES = (
    "tmt.shapes.cli",
    "tmt.materials.cli",
    "tmt.data.cli",
    "tmt.bench.cli",
    "services.cli",
    "tmt.demo",
    "tmt.eval.cli",
    "tmt.sample",
    "training.cli",
    "api.cli",
    "worker.cli",
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="tmt", description="Photo-to-shape material transfer: the synthetic world, models and service."
    )
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    import importlib

    for name in _COMMAND_MODULES:
        importlib.import_module(name).register(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except InputError as err:
        print(f"error: {err} [{err.code}]", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 0
    except Exception as err:  # an internal fault: say so in one line (TMT_DEBUG=1 shows the traceback)
        if os.environ.get("TMT_DEBUG"):
            raise
        from services.models import ModelError

        kind = "model error" if isinstance(err, ModelError) else "internal error"
        print(f"{kind}: {type(err).__name__}: {err}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
