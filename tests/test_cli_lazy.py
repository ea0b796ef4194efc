"""A command imports only its own CLI module: the owners table matches what the modules register."""

from __future__ import annotations

import argparse
import importlib
import json
import os
import subprocess
import sys
from pathlib import Path

from facemap.cli.main import _COMMAND_MODULES, _COMMAND_OWNERS, build_parser

ROOT = Path(__file__).resolve().parents[1]


def test_owners_are_the_modules_that_register_each_command():
    registered = {}
    for name in _COMMAND_MODULES:
        sub = argparse.ArgumentParser().add_subparsers()
        importlib.import_module(name).add_commands(sub)
        registered.update({command: name for command in sub.choices})
    assert registered == _COMMAND_OWNERS
    # one command's parser has that command's options exactly as the full parser has them
    full = build_parser()._subparsers._group_actions[0].choices
    for command in ("render", "speak", "batch"):
        alone = build_parser(command)._subparsers._group_actions[0].choices
        assert set(alone) == {c for c, m in _COMMAND_OWNERS.items() if m == _COMMAND_OWNERS[command]}
        assert alone[command].format_help() == full[command].format_help()
    # an unknown first word gets the full parser (argparse's "invalid choice" lists every command)
    assert set(build_parser("rendr")._subparsers._group_actions[0].choices) == set(_COMMAND_OWNERS)


def test_a_still_imports_no_speech_kiosk_or_batch_code():
    code = ("import json, sys; from facemap.cli.main import build_parser; build_parser('render'); "
            "print(json.dumps(sorted(sys.modules)))")
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120,
                       check=True)
    loaded = json.loads(r.stdout)
    for pkg in ("facemap.speech", "facemap.live", "facemap.batch", "facemap.web", "facemap.mapping.fitting",
                "facemap.cli.speech", "facemap.cli.live", "scipy", "starlette", "triangle"):
        assert not [m for m in loaded if m == pkg or m.startswith(pkg + ".")], pkg


def test_a_command_whose_module_is_missing_gets_the_full_list():
    code = ("import sys; sys.modules['facemap.cli.puppet'] = None\n"
            "from facemap.cli.main import main\nsys.exit(main(['puppet']))")
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)
    assert r.returncode == 2
    assert r.stderr.count("\n") == 1 and "invalid choice: 'puppet'" in r.stderr and "'export-web'" in r.stderr
