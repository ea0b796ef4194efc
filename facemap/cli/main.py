"""``facemap`` command line: wiring only; each part registers its own subcommands."""

from __future__ import annotations

import argparse
import contextlib
import importlib
import os
import signal
import sys
import tempfile
import threading

from ..errors import REPORTED, Interrupted, UsageError

# Modules that define add_commands(subparsers); each owns its commands.
_COMMAND_MODULES = ("facemap.cli.mapping", "facemap.cli.render", "facemap.cli.speech", "facemap.cli.live",
                   "facemap.cli.batch", "facemap.cli.web", "facemap.cli.puppet")

# Which module owns each command, so that running one imports only its module (a still does not pay for
# the speech, kiosk and batch imports); tests/test_cli_lazy.py checks it against what the modules register.
_COMMAND_OWNERS = {
    "fit": "facemap.cli.mapping", "faces": "facemap.cli.mapping", "composite": "facemap.cli.mapping",
    "render": "facemap.cli.render", "sheet": "facemap.cli.render", "view": "facemap.cli.render",
    "speak": "facemap.cli.speech", "lipsync": "facemap.cli.speech", "animate": "facemap.cli.speech",
    "phonemes": "facemap.cli.speech", "voices": "facemap.cli.speech",
    "play": "facemap.cli.live", "kiosk": "facemap.cli.live", "edit": "facemap.cli.live",
    "batch": "facemap.cli.batch", "export-web": "facemap.cli.web", "puppet": "facemap.cli.puppet",
}


# Options (argparse dests) that name a file a command writes; ``composite -o`` names a directory.
_OUTPUTS = ("output", "overlay", "cues", "record")
_DIRECTORY_OUTPUTS = {("composite", "output"), ("export-web", "output")}


class _Parser(argparse.ArgumentParser):
    """argparse with its usage errors on one line (``facemap speak: error: ...; see --help``), exit 2."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {' '.join(message.split())} (see {self.prog} --help)\n")


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The ``facemap`` parser: every command's, or with ``command`` (a known command's name) that module's only.

    The commands of the other modules are then missing from it, which only a
    run of ``command`` itself may use (its options and errors are the same).
    """
    ap = _Parser(prog="facemap", description="Map a face photo onto an animation wireframe "
                 "and make it talk.")
    sub = ap.add_subparsers(dest="command", required=True, metavar="COMMAND", parser_class=_Parser)
    owner = _COMMAND_OWNERS.get(command) if command is not None else None
    for name in (owner,) if owner is not None else _COMMAND_MODULES:
        try:
            mod = importlib.import_module(name)
        except ModuleNotFoundError as e:
            if e.name != name:
                raise
            continue
        mod.add_commands(sub)
    if owner is not None and command not in sub.choices:  # its module is not installed: the full list
        return build_parser()
    for p in sub.choices.values():
        if any(a.dest in _OUTPUTS for a in p._actions) and not any(a.dest == "mkdir" for a in p._actions):
            p.add_argument("--mkdir", action="store_true",
                           help="create the output's missing directories (without it a missing one is an error)")
    from .progress import PROGRESS_COMMANDS

    for name in PROGRESS_COMMANDS:
        if name in sub.choices and not any(a.dest == "quiet" for a in sub.choices[name]._actions):
            sub.choices[name].add_argument("--quiet", "-q", action="store_true",
                                           help="no progress bar (there is none anyway when stderr is not a "
                                                "terminal, or for work under a second)")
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
    """Run one ``facemap`` command; its exit status.

    0: done.  1: the input cannot be used (one line naming it).  2: a usage
    error.  3: an internal error (a bug): one line saying so, the traceback in
    a file whose path it names.  128 + N: stopped by signal N (SIGINT,
    SIGTERM, SIGHUP), with the temporary files removed.
    """
    words = sys.argv[1:] if argv is None else argv
    # An unreadable video (a driver, a camera file) is reported in one line by the command; FFmpeg's
    # own complaints (OpenCV's video backend) would come before it.  A user's own setting wins.
    os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")
    # the command is the first word (facemap itself has no options but --help)
    ap = build_parser(words[0] if words else None)
    args = _parse(ap, argv)
    with _signals_interrupt():
        try:
            _check_outputs(args)
            return int(args.func(args) or 0)
        except UsageError as e:
            print(f"facemap {args.command}: error: {_one_line(e)} (see facemap {args.command} --help)",
                  file=sys.stderr)
            return 2
        except BrokenPipeError:  # the reader went away (``facemap voices | head``): stop quietly
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, sys.stdout.fileno())  # so that the exit's flush does not complain again
            return 128 + signal.SIGPIPE
        except (*REPORTED, OSError) as e:
            print(f"facemap: error: {_one_line(e)}", file=sys.stderr)
            return 1
        except Interrupted as e:
            print(f"facemap: interrupted by {signal.Signals(e.signum).name}", file=sys.stderr)
            return 128 + e.signum
        except KeyboardInterrupt:
            print("facemap: interrupted", file=sys.stderr)
            return 128 + signal.SIGINT
        except ModuleNotFoundError as e:  # an optional package (an extra) that is not installed
            from ..extras import missing_extra

            missing = missing_extra(e)
            if missing is None:
                return _internal_error(e, argv)
            print(f"facemap: error: {missing}", file=sys.stderr)
            return 1
        except Exception as e:  # noqa: BLE001 - a bug: say so, keep the traceback
            return _internal_error(e, argv)


def _internal_error(e: BaseException, argv: list[str] | None) -> int:
    """Say that ``e`` is a bug in one line, with the path of the file its traceback went to; exit status 3."""
    print(f"facemap: internal error ({type(e).__name__}: {_one_line(e)}); this is a bug in facemap, "
          f"not a problem with the input; traceback in {_write_traceback(e, argv)}", file=sys.stderr)
    return 3


def _parse(ap: argparse.ArgumentParser, argv: list[str] | None) -> argparse.Namespace:
    """``ap.parse_args``, with an optional positional also found after the options.

    argparse fills ``TEXT`` of ``export-web PHOTO [TEXT]`` only from the words
    before the first option, so ``export-web face.jpg --fit f.json "Hello"``
    would be "unrecognized arguments: Hello".  Here such a word goes to the
    command's first unfilled optional positional.
    """
    args, extra = ap.parse_known_args(argv)
    if extra:
        sub = next(a for a in ap._actions if isinstance(a, argparse._SubParsersAction)).choices[args.command]
        for action in sub._actions:
            if (action.option_strings or action.nargs != "?" or getattr(args, action.dest, None) is not None
                    or not extra or extra[0].startswith("-")):
                continue
            setattr(args, action.dest, action.type(extra[0]) if callable(action.type) else extra.pop(0))
            if callable(action.type):
                extra.pop(0)
        if extra:
            sub.error(f"unrecognized arguments: {' '.join(extra)}")
    return args


@contextlib.contextmanager
def _signals_interrupt():
    """SIGTERM and SIGHUP raise ``Interrupted`` in the main thread, as SIGINT raises KeyboardInterrupt.

    A second such signal while the first unwinds is ignored, so that the
    clean-up (temporary files, worker processes, ffmpeg) is not cut short.
    The previous handlers come back at the end (the CLI runs in-process in
    tests).  Off the main thread nothing changes (Python allows handlers
    only there).
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum, frame):
        for s in _SIGNALS:
            signal.signal(s, signal.SIG_IGN)
        raise Interrupted(signum)

    def unraisable(u) -> None:
        # a signal that lands while a callback runs (a weakref's or the GC's, e.g. importlib's module
        # locks being freed) raises there, and Python only prints and drops such an exception: the
        # command would go on to the end.  Deliver the signal again, to the code the callback interrupted.
        if isinstance(u.exc_value, Interrupted):
            signal.signal(u.exc_value.signum, handler)
            # sent again from another thread a moment later, when the callback has returned (sent
            # now, or raised here, the handler would run inside this hook, which drops it too)
            resend = threading.Timer(0.02, os.kill, (os.getpid(), u.exc_value.signum))
            resend.daemon = True
            resend.start()
            return
        previous_hook(u)

    old = {s: signal.signal(s, handler) for s in _SIGNALS}
    previous_hook = sys.unraisablehook
    sys.unraisablehook = unraisable
    try:
        yield
    finally:
        sys.unraisablehook = previous_hook
        for s, h in old.items():
            signal.signal(s, h)


_SIGNALS = (signal.SIGTERM, signal.SIGHUP)


def _write_traceback(e: BaseException, argv: list[str] | None) -> str:
    """Write ``e``'s traceback (and the command line) to a new file in the temporary folder; its path."""
    import traceback  # here: only a bug needs it

    text = (f"facemap {' '.join(sys.argv[1:] if argv is None else argv)}\n"
            + "".join(traceback.format_exception(type(e), e, e.__traceback__)))
    try:
        fd, path = tempfile.mkstemp(prefix="facemap-crash-", suffix=".txt")
        with os.fdopen(fd, "w", encoding="utf-8", errors="replace") as f:
            f.write(text)
    except OSError:
        return "no file (the temporary folder is not writable)"
    return path


def _one_line(e: BaseException) -> str:
    """The error's message on one line (an OSError without a file name gets its strerror)."""
    if isinstance(e, OSError) and not isinstance(e, REPORTED) and e.strerror:
        msg = f"{e.filename}: {e.strerror}" if e.filename else e.strerror
    else:
        msg = str(e) or type(e).__name__
    return " ".join(msg.split())


if __name__ == "__main__":
    sys.exit(main())
