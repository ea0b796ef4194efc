"""``facemap`` command line: wiring only; each part registers its own subcommands."""

from __future__ import annotations

import argparse
import importlib
import sys

from ..errors import FacemapError

# Modules that define add_commands(subparsers); each owns its commands.
_COMMAND_MODULES = ("facemap.cli.mapping", "facemap.cli.render", "facemap.cli.speech", "facemap.cli.live")


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="facemap", description="Map a face photo onto an animation wireframe "
                                 "and make it talk.")
    sub = ap.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in _COMMAND_MODULES:
        try:
            mod = importlib.import_module(name)
        except ModuleNotFoundError as e:
            if e.name != name:
                raise
            continue
        mod.add_commands(sub)
    return ap


def main(argv: list[str] | None = None) -> int:
    ap = build_parser()
    args = ap.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (FacemapError, ValueError, FileNotFoundError) as e:
        print(f"facemap: error: {e}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("facemap: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
