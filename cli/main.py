"""`vpr`: the command-line entry point. Each sub-command lives in its own module and registers itself."""
from __future__ import annotations

import argparse
import sys

from model.errors import ModelNotInstalledError, ScanInputError

from cli import clean_command, evaluate_command, synth_command, train_command

# Sub-command modules: each has `register(subparsers)` that adds a parser whose `func` runs it.
COMMANDS = [clean_command, synth_command, train_command, evaluate_command]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="vpr", description="Remove reflection-induced virtual points from terrestrial LiDAR scans.")
    subparsers = parser.add_subparsers(dest="command", required=True)
    for module in COMMANDS:
        module.register(subparsers)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (ScanInputError, ModelNotInstalledError, FileNotFoundError, IsADirectoryError) as error:
        # A user's mistake gets one line and a non-zero exit, never a traceback.
        print(f"vpr {args.command}: error: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"vpr {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
