"""``facemap`` command line: wiring only; each part registers its own subcommands."""

from __future__ import annotations

import argparse
import importlib
import sys

from ..errors import FacemapError

# Modules that define add_commands(subparsers); each owns its commands.
_COMMAND_MODULES = ("facemap.cli.mapping", "facemap.cli.render", "facemap.cli.speech", "facemap.cli.live",
                   "facemap.cli.batch", "facemap.cli.web")


# Options (argparse dests) that name a file a command writes; ``composite -o`` names a directory.
_OUTPUTS = ("output", "overlay", "cues", "record")
_DIRECTORY_OUTPUTS = {("composite", "output"), ("export-web", "output")}


class _Parser(argparse.ArgumentParser):
    """argparse with its usage errors on one line (``facemap speak: error: ...; see --help``), exit 2."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {' '.join(message.split())} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    ap = _Parser(prog="facemap", description="Map a face photo onto an animation wireframe "
                 "and make it talk.")
    sub = ap.add_subparsers(dest="command", required=True, metavar="COMMAND", parser_class=_Parser)
    for name in _COMMAND_MODULES:
        try:
            mod = importlib.import_module(name)
        except ModuleNotFoundError as e:
            if e.name != name:
                raise
            continue
        mod.add_commands(sub)
    for p in sub.choices.values():
        if any(a.dest in _OUTPUTS for a in p._actions) and not any(a.dest == "mkdir" for a in p._actions):
            p.add_argument("--mkdir", action="store_true",
                           help="create the output's missing directories (without it a missing one is an error)")
    return ap


def _check_outputs(args: argparse.Namespace) -> None:
    """Refuse an output in a missing directory before any work (unless ``--mkdir``: then the writer makes it)."""
    from ..files import allow_mkdir, check_output

    allow_mkdir(None)
    for dest in _OUTPUTS:
        path = getattr(args, dest, None)
        if not path:
            continue
        if getattr(args, "mkdir", False):
            allow_mkdir(path)  # made when the file is written, so a failed command leaves no directories
        else:
            check_output(path, directory=(args.command, dest) in _DIRECTORY_OUTPUTS)


def main(argv: list[str] | None = None) -> int:
    ap = build_parser()
    args = ap.parse_args(argv)
    try:
        _check_outputs(args)
        return int(args.func(args) or 0)
    except (FacemapError, ValueError, OSError) as e:
        print(f"facemap: error: {_one_line(e)}", file=sys.stderr)
        return 1
    except ModuleNotFoundError as e:  # an optional package (an extra) that is not installed
        from ..extras import missing_extra

        missing = missing_extra(e)
        if missing is None:
            raise
        print(f"facemap: error: {missing}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("facemap: interrupted", file=sys.stderr)
        return 130


def _one_line(e: BaseException) -> str:
    """The error's message on one line (an OSError without a file name gets its strerror)."""
    if isinstance(e, OSError) and not isinstance(e, FacemapError) and e.strerror:
        msg = f"{e.filename}: {e.strerror}" if e.filename else e.strerror
    else:
        msg = str(e) or type(e).__name__
    return " ".join(msg.split())


if __name__ == "__main__":
    sys.exit(main())
