"""Test helpers for the real sound path: a private PulseAudio server, and Python run in a fresh interpreter.

The ``pulse_env`` fixture (tests/conftest.py) starts the server with these.
PortAudio lists its devices once, when ``sounddevice`` is imported, so every
real-device check runs its code in a fresh interpreter (``run_python``) with
that fixture's environment.
"""

from __future__ import annotations

import glob
import json
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def alsa_pulse_plugin() -> bool:
    """Whether ALSA's pulse plugin (PortAudio -> ALSA -> PulseAudio) is installed."""
    return bool(glob.glob("/usr/lib/*/alsa-lib/libasound_module_pcm_pulse.so")
                or glob.glob("/usr/lib/alsa-lib/libasound_module_pcm_pulse.so"))


def keep_sink_awake(env: dict) -> subprocess.Popen | None:
    """Play silence into the null sink at low latency for as long as the server runs.

    A null sink with no stream falls back to 2 s processing blocks, so every
    stream that (re)connects -- a new one, or one recovering from an underrun
    -- waits up to 2 s before it plays.  A real sink does not; a low-latency
    stream kept connected makes the null sink behave like one.
    """
    exe = shutil.which("pacat")
    if exe is None or not os.path.exists("/dev/zero"):
        return None
    with open("/dev/zero", "rb") as zeros:
        return subprocess.Popen([exe, "-p", "--latency-msec=20", "--raw", "--format=s16le", "--rate=22050",
                                 "--channels=1"], stdin=zeros, env=env,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def run_python(code: str, env: dict, timeout: float = 60) -> dict:
    """Run ``code`` in a fresh interpreter (repo on sys.path); it prints one JSON line last."""
    env = dict(env, PYTHONPATH=str(ROOT) + os.pathsep + env.get("PYTHONPATH", ""))
    r = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], env=env, capture_output=True, text=True,
                       timeout=timeout, cwd=ROOT)
    assert r.returncode == 0, f"subprocess failed ({r.returncode}):\n{r.stdout[-2000:]}\n{r.stderr[-3000:]}"
    out = json.loads(r.stdout.strip().splitlines()[-1])
    out["_stderr"] = r.stderr
    return out
