"""`vpr`: the command-line entry point. Each sub-command lives in its own module and registers itself."""
from __future__ import annotations

import argparse
import importlib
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


if __name__ == "__main__":
    sys.exit(main())
