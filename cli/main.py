"""`vpr`: the command-line entry point. Each sub-command lives in its own module and registers itself."""
from __future__ import annotations

import argparse
import importlib
import os
import sys

from model.errors import ModelNotInstalledError, ScanInputError

# Sub-command -> module with `register(subparsers)`. Only the module of the command being run is
# imported: `vpr synth` pulls in Open3D (about a second), which `vpr clean` must not pay for.
COMMANDS = {
    "clean": "cli.clean_command",
    "synth": "cli.synth_command",
    "train": "cli.train_command",
    "finetune": "cli.train_command",
    "evaluate": "cli.evaluate_command",
    "submit": "cli.submit_command",
}
# Commands whose process ends as soon as their work is written and their output flushed, without
# the interpreter's teardown: with torch loaded that takes 0.3-0.6 s on two cores (measured:
# `import torch` exits in 1.85-2.26 s, with os._exit in 1.39-1.57 s), a tenth of `vpr clean`'s
# 4 s budget for 1M points. Every file the command writes is closed before it returns.
FAST_EXIT_COMMANDS = frozenset({"clean"})


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="vpr", description="Remove reflection-induced virtual points from terrestrial LiDAR scans.")
    subparsers = parser.add_subparsers(dest="command", required=True)
    modules = [COMMANDS[command]] if command in COMMANDS else list(dict.fromkeys(COMMANDS.values()))
    for module in modules:
        importlib.import_module(module).register(subparsers)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    args = build_parser(argv[0] if argv else None).parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (ScanInputError, ModelNotInstalledError, FileNotFoundError, IsADirectoryError) as error:
        # A user's mistake gets one line and a non-zero exit, never a traceback.
        print(f"vpr {args.command}: error: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"vpr {args.command}: interrupted", file=sys.stderr)
        return 130


def console_main() -> int:
    """The `vpr` executable (and `python -m cli.main`): main() on sys.argv, then, for the
    FAST_EXIT_COMMANDS, the process ends without the interpreter's teardown. main() itself returns
    normally, so callers in a longer-lived process keep theirs."""
    argv = sys.argv[1:]
    code = main(argv)
    if argv and argv[0] in FAST_EXIT_COMMANDS:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    return code


if __name__ == "__main__":
    sys.exit(console_main())
