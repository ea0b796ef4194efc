"""SIGTERM and SIGHUP stop every long command as Ctrl-C does: exit 128 + the signal, one line on
stderr, and the output folder holds only what was there before (no temporary file, no half video).

Each command is started as a user would (``python -m facemap ...``), killed by its PID once its
temporary output exists (so it is killed in the middle of the work, whatever the machine's speed),
and its folder compared with what was there before.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
# About 25 s of speech: hundreds of frames, so the command is still at work when it is killed.
LONG_TEXT = ("The quick brown fox jumps over the lazy dog, and then it runs all the way back home "
             "again, past the river, the mill and the old stone bridge. ") * 3


@pytest.fixture(scope="module")
def inputs(tmp_path_factory, astronaut_face):
    import cv2

    from facemap.store.fitfile import Fit, save_fit
    from facemap.speech import format_timeline, synthesize

    d = tmp_path_factory.mktemp("signals")
    photo, wf = astronaut_face
    cv2.imwrite(str(d / "face.png"), photo)
    save_fit(Fit(wireframe=wf, width=256, height=256, features=np.zeros((5, 2), np.float32)), d / "fit.json")
    sp = synthesize(LONG_TEXT)
    import wave

    with wave.open(str(d / "speech.wav"), "wb") as w:
        w.setnchannels(1)
        w.setsampwidth(2)
        w.setframerate(sp.sample_rate)
        w.writeframes(sp.audio.tobytes())
    (d / "speech.tsv").write_text(format_timeline(sp.timeline, "tsv"))
    return d


def _commands(d: Path, out: Path) -> dict[str, list[str]]:
    face = [str(d / "face.png"), "--fit", str(d / "fit.json")]
    return {
        "speak": ["speak", *face, LONG_TEXT, "-o", str(out / "x.mp4")],
        "lipsync": ["lipsync", *face, str(d / "speech.wav"), "--text", LONG_TEXT, "-o", str(out / "x.mp4")],
        "animate": ["animate", *face, "--timeline", str(d / "speech.tsv"), "--audio", str(d / "speech.wav"),
                    "-o", str(out / "x.mp4")],
    }


def _start(argv: list[str], **kw) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.Popen([sys.executable, "-m", "facemap", *argv], stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True, env=env, cwd=ROOT, **kw)


def _listing(d: Path) -> list[str]:
    return sorted(str(p.relative_to(d)) for p in d.rglob("*"))


def _wait_for(pred, p: subprocess.Popen, what: str, timeout: float = 120) -> None:
    deadline = time.monotonic() + timeout
    while not pred():
        if p.poll() is not None:
            pytest.fail(f"the command ended ({p.returncode}) before {what}: {p.stderr.read()}")
        if time.monotonic() > deadline:
            p.kill()
            pytest.fail(f"no {what} in {timeout} s")
        time.sleep(0.01)


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP], ids=["SIGTERM", "SIGHUP"])
@pytest.mark.parametrize("command", ["speak", "lipsync", "animate"])
def test_a_signal_stops_a_video_command_and_leaves_the_folder_as_it_was(inputs, tmp_path, command, sig):
    out = tmp_path / "out"
    out.mkdir()
    (out / "keep.txt").write_text("there before\n")
    before = _listing(out)
    p = _start(_commands(inputs, out)[command])
    try:
        # its temporary video (.x-XXXX.mp4) is there: it is rendering
        _wait_for(lambda: any(n.startswith(".x-") for n in os.listdir(out)), p, "temporary output")
        p.send_signal(sig)
        rc = p.wait(timeout=60)
        err = p.stderr.read()
    finally:
        if p.poll() is None:
            p.kill()
    assert rc == 128 + sig, err
    assert err.strip().splitlines() == [f"facemap: interrupted by {signal.Signals(sig).name}"], err
    assert _listing(out) == before


def test_a_signal_stops_a_batch_and_its_workers(inputs, tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    jobs = tmp_path / "jobs.jsonl"
    jobs.write_text("".join(json.dumps({"photo": str(inputs / "face.png"), "fit": str(inputs / "fit.json"),
                                        "text": LONG_TEXT, "output": f"v{k}.mp4"}) + "\n" for k in range(2)))
    p = _start(["batch", str(jobs), "-o", str(out), "--workers", "2"], start_new_session=True)
    tmp = out / ".facemap-batch" / "tmp"
    try:
        _wait_for(lambda: tmp.is_dir() and any(f.name.startswith(".job-") for f in tmp.rglob("*")), p,
                  "a worker's temporary video")
        p.send_signal(signal.SIGTERM)
        rc = p.wait(timeout=60)
        err = p.stderr.read()
        time.sleep(0.5)  # a worker or an ffmpeg left running would write on meanwhile
        left = [n for n in _listing(out) if n.endswith(".mp4")]
        # no process of the run is left (the workers and their ffmpegs were in its session)
        ps = subprocess.run(["ps", "-e", "-o", "sid=,stat=,pid=,args="], check=False, capture_output=True,
                            text=True).stdout
        survivors = [ln for ln in ps.splitlines()  # dead ones (zombies) waiting for init to reap them aside
                     if ln.split()[0] == str(p.pid) and not ln.split()[1].startswith("Z")]
    finally:
        if p.poll() is None:
            p.kill()
        try:
            os.killpg(p.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    assert rc == 128 + signal.SIGTERM, err
    assert "facemap: interrupted by SIGTERM" in err and "Traceback" not in err, err
    assert left == [] and survivors == []


def test_a_signal_ends_a_recording_kiosk_cleanly(inputs, tmp_path):
    """The kiosk's clean shutdown on SIGHUP: the recording is written whole, then exit 128 + SIGHUP."""
    out = tmp_path / "out"
    out.mkdir()
    p = _start(["kiosk", str(inputs / "face.png"), "--fit", str(inputs / "fit.json"), "--headless", "--no-http",
                "--no-sound", "--record", str(out / "k.mp4"), "--size", "64x64"], stdin=subprocess.PIPE)
    try:
        line = p.stderr.readline()
        while "reading standard input" not in line:
            assert line, "the kiosk ended before it started"
            line = p.stderr.readline()
        p.stdin.write("Hi.\n")
        p.stdin.flush()
        time.sleep(0.5)
        p.send_signal(signal.SIGHUP)
        rc = p.wait(timeout=60)
        err = p.stderr.read()
    finally:
        if p.poll() is None:
            p.kill()
    assert rc == 128 + signal.SIGHUP, err
    assert "stopped by SIGHUP" in err and "wrote" in err and "Traceback" not in err, err
    assert _listing(out) == ["k.mp4"]


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP], ids=["SIGTERM", "SIGHUP"])
def test_a_signal_that_lands_in_a_callback_still_stops_the_command(sig):
    # Python drops an exception raised inside a weakref callback (it only prints it): a signal that
    # lands there (importlib frees its module locks through such callbacks) must still interrupt
    import weakref

    from facemap.cli.main import _signals_interrupt
    from facemap.errors import Interrupted

    class Thing:
        pass

    def callback(_ref) -> None:
        os.kill(os.getpid(), sig)
        for _ in range(10_000):  # the handler runs in here, and its exception is dropped
            pass

    reached = []
    with pytest.raises(Interrupted) as got:
        with _signals_interrupt():
            thing = Thing()
            ref = weakref.ref(thing, callback)
            del thing  # the callback runs now
            deadline = time.monotonic() + 5.0
            while time.monotonic() < deadline:  # the signal, delivered again, interrupts this wait
                time.sleep(0.001)
            reached.append(ref)
    assert got.value.signum == sig and not reached
