"""Shared fixtures: a session OpenGL context, an X server for window tests, a placed test face.

``gl_context`` (session) is a real offscreen context, EGL unless ``FACEMAP_GL``
names another backend; ``gl`` (per test) hands it out current and checks that
``ctx.error`` is ``GL_NO_ERROR`` before and after the test.  Without a usable
OpenGL the GL tests error with the backend's message (what to install);
set ``FACEMAP_ALLOW_NO_GL=1`` to skip them instead.

A skip whose reason starts with ``test data missing: `` (``_corpus.skip_data_missing``:
the development faces, the fetched corpus) is reported as a **failure** when ``CI=true``
(or ``1``) is in the environment: CI has run ``scripts/setup.sh``, so missing data there
is a broken set-up that a skip would hide.

``xvfb_display`` (session) starts ``Xvfb`` on a free display number, points
``DISPLAY`` at it and stops it afterwards (skips if the ``xvfb`` package is
not installed).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
# Import this checkout's packages first: an editable install made before render/ had an
# __init__.py maps `render` to a namespace package, which would shadow the real one.
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

# Fits stored by the commands under test go to a cache of this run's own (commands run as
# subprocesses inherit it), never to the user's; one per run, so tests share the fits they make.
if "FACEMAP_CACHE" not in os.environ:
    import atexit
    import tempfile

    _cache = tempfile.mkdtemp(prefix="facemap-test-cache-")
    os.environ["FACEMAP_CACHE"] = _cache
    atexit.register(shutil.rmtree, _cache, True)


# ------------------------------------------------------------------ missing test data under CI

def _on_ci() -> bool:
    return os.environ.get("CI", "").strip().lower() in ("true", "1")


def _fail_missing_data(report) -> None:
    """Turn `report`, a skip for missing test data, into a failure when running on CI."""
    from _corpus import DATA_MISSING

    if not (report.skipped and _on_ci()) or hasattr(report, "wasxfail"):
        return
    longrepr = report.longrepr
    reason = longrepr[2] if isinstance(longrepr, tuple) and len(longrepr) == 3 else str(longrepr)
    reason = reason.removeprefix("Skipped: ")
    if reason.startswith(DATA_MISSING):
        report.outcome = "failed"
        report.longrepr = f"{reason} (CI=true: missing test data fails instead of skipping)"


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    _fail_missing_data(outcome.get_result())


@pytest.hookimpl(hookwrapper=True)
def pytest_make_collect_report(collector):
    outcome = yield
    _fail_missing_data(outcome.get_result())


# ------------------------------------------------------------------ OpenGL

@pytest.fixture(scope="session")
def gl_context():
    """A session-wide offscreen GLContext (``render.context``), released at the end."""
    from render.context import create_offscreen
    from render.errors import GLBackendError

    backend = os.environ.get("FACEMAP_GL") or "egl"
    try:
        gl = create_offscreen(backend)
    except GLBackendError as e:
        if os.environ.get("FACEMAP_ALLOW_NO_GL") == "1":
            pytest.skip(f"no OpenGL: {e}")
        raise
    yield gl
    gl.release()


@pytest.fixture
def gl(gl_context):
    """The session context, current, with no GL error pending before or after the test."""
    gl_context.make_current()
    err = gl_context.ctx.error
    assert err == "GL_NO_ERROR", f"GL error left by an earlier test: {err}"
    yield gl_context
    gl_context.make_current()
    err = gl_context.ctx.error
    assert err == "GL_NO_ERROR", f"GL error after the test: {err}"


# ------------------------------------------------------------------ X server

def _free_display() -> int:
    for n in range(90, 200):
        if not Path(f"/tmp/.X{n}-lock").exists() and not Path(f"/tmp/.X11-unix/X{n}").exists():
            return n
    raise RuntimeError("no free X display number in 90..199")


def _die_with_parent() -> None:
    """In the child: get SIGTERM when the test process dies, even if it crashes (Linux)."""
    try:
        import ctypes
        import signal

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


@pytest.fixture(scope="session")
def xvfb_display():
    """Start Xvfb (1920x1080x24) on a free display, set DISPLAY for the session, stop it after."""
    exe = shutil.which("Xvfb")
    if exe is None:
        pytest.skip("Xvfb not installed (apt install xvfb)")
    n = _free_display()
    # -noreset: by default the server resets when its last client disconnects (each window test's
    # glfw.terminate), and a connection made during the reset fails -- often on a busy machine.
    proc = subprocess.Popen([exe, f":{n}", "-screen", "0", "1920x1080x24", "-nolisten", "tcp", "-noreset"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, preexec_fn=_die_with_parent)
    sock = Path(f"/tmp/.X11-unix/X{n}")
    deadline = time.monotonic() + 10.0
    while not sock.exists():
        if proc.poll() is not None or time.monotonic() > deadline:
            proc.kill()
            err = proc.stderr.read().decode(errors="replace")[-500:] if proc.stderr else ""
            pytest.fail(f"Xvfb :{n} did not start: {err}")
        time.sleep(0.05)
    old = os.environ.get("DISPLAY")
    os.environ["DISPLAY"] = f":{n}"
    try:
        yield f":{n}"
    finally:
        if old is None:
            os.environ.pop("DISPLAY", None)
        else:
            os.environ["DISPLAY"] = old
        proc.terminate()
        try:
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


# ------------------------------------------------------------------ browser

#: Chromium's switches for the browser tests: headless, WebGL2 through SwiftShader (no GPU
#: needed), sound allowed without a click (the tests start it), no sandbox (tests may run as root);
#: file:// pages keep Chromium's default restrictions (no fetch of local files), as a user's browser has.
CHROMIUM_ARGS = ("--headless=new", "--no-sandbox", "--disable-dev-shm-usage", "--use-gl=angle",
                 "--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--autoplay-policy=no-user-gesture-required",
                 "--disable-background-timer-throttling", "--disable-renderer-backgrounding", "--window-size=800,600")


@pytest.fixture(scope="session")
def browser():
    """Headless Chromium driven by selenium (Debian's ``chromium`` and ``chromium-driver``,
    installed by ``scripts/setup.sh``); skips, saying what is missing, where they are not."""
    try:
        from selenium import webdriver
        from selenium.webdriver.chrome.service import Service
    except ImportError:
        pytest.skip("selenium is not installed (scripts/setup.sh installs it)")
    exe = shutil.which("chromium") or shutil.which("chromium-browser")
    driver = shutil.which("chromedriver")
    if exe is None or driver is None:
        pytest.skip("chromium / chromedriver not installed (apt install chromium chromium-driver)")
    opts = webdriver.ChromeOptions()
    opts.binary_location = exe
    for a in CHROMIUM_ARGS:
        opts.add_argument(a)
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    d = webdriver.Chrome(options=opts, service=Service(driver))
    d.set_script_timeout(60)
    try:
        yield d
    finally:
        d.quit()


# ------------------------------------------------------------------ test face

#: Landmarks on ``skimage.data.astronaut()`` (public domain), image pixels:
#: iBUG index -> (x, y), placed by eye and cross-checked against a 68-point
#: predictor to within a few pixels.
ASTRONAUT_LANDMARKS = {
    36: (195, 101), 39: (212, 104), 42: (238, 105), 45: (255, 104),  # eye corners
    27: (225, 103), 33: (224, 134),  # nose bridge, nose bottom
    48: (201, 140), 54: (245, 141), 8: (221, 178),  # mouth corners, chin
}


def place_template(landmarks: dict[int, tuple[float, float]], width: int, height: int):
    """The template wireframe moved onto a photo by the least-squares affine map of its iBUG
    nodes to ``landmarks`` (iBUG index -> (x, y)), with the surround re-tiled to the frame."""
    from facemap.wireframe import default_wireframe, retile_surround

    wf = default_wireframe()
    idx = sorted(landmarks)
    src = wf.nodes[wf.ibug68[idx]].astype(np.float64)
    dst = np.array([landmarks[i] for i in idx], np.float64)
    a = np.c_[src, np.ones(len(src))]
    m, *_ = np.linalg.lstsq(a, dst, rcond=None)  # (3, 2)
    nodes = np.c_[wf.nodes.astype(np.float64), np.ones(wf.n_nodes)] @ m
    return retile_surround(wf.with_nodes(nodes.astype(np.float32)), width, height)


@pytest.fixture(scope="session")
def astronaut():
    """(photo (512, 512, 3) uint8 BGR, wireframe placed on its face)."""
    import cv2
    import skimage.data

    bgr = cv2.cvtColor(skimage.data.astronaut(), cv2.COLOR_RGB2BGR)
    return bgr, place_template(ASTRONAUT_LANDMARKS, bgr.shape[1], bgr.shape[0])


@pytest.fixture(scope="session")
def astronaut_face(astronaut):
    """The astronaut cropped to 256 x 256 around the face, with the wireframe moved along."""
    from facemap.wireframe import retile_surround

    bgr, wf = astronaut
    x0, y0 = 97, 12
    crop = np.ascontiguousarray(bgr[y0:y0 + 256, x0:x0 + 256])
    moved = wf.with_nodes(wf.nodes - np.array([x0, y0], np.float32))
    return crop, retile_surround(moved, 256, 256)


@pytest.fixture(scope="session")
def pulse_env(tmp_path_factory):
    """Environment (dict) for subprocesses whose default sound output is a private PulseAudio null sink."""
    from _audio import alsa_pulse_plugin, keep_sink_awake

    exe = shutil.which("pulseaudio")
    if exe is None:
        pytest.skip("pulseaudio not installed (apt install pulseaudio)")
    if not alsa_pulse_plugin():
        pytest.skip("ALSA's pulse plugin is missing (apt install libasound2-plugins)")
    d = tmp_path_factory.mktemp("pulse")
    run = d / "run"
    run.mkdir()
    sock = run / "native"
    # The server gets its own HOME and runtime dir; clients only need PULSE_SERVER.
    client_env = dict(os.environ, PULSE_SERVER=f"unix:{sock}")
    env = dict(client_env, HOME=str(d), XDG_RUNTIME_DIR=str(run))
    # -n: no default.pa (no hardware probing); the null sink paces playback in real time.
    proc = subprocess.Popen(
        [exe, "--daemonize=no", "--exit-idle-time=-1", "-n", "--use-pid-file=no", "--disable-shm=yes",
         "--log-target=stderr", "--load=module-null-sink sink_name=facemap_null rate=44100",
         f"--load=module-native-protocol-unix socket={sock} auth-anonymous=1"],
        env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 10
    while not sock.exists():
        if proc.poll() is not None or time.monotonic() > deadline:
            proc.kill()
            err = proc.stderr.read().decode(errors="replace")[-400:]
            pytest.skip(f"pulseaudio did not start: {err}")
        time.sleep(0.05)
    keeper = keep_sink_awake(client_env)
    try:
        yield client_env
    finally:
        for p in (keeper, proc):
            if p is None:
                continue
            p.terminate()
            try:
                p.wait(timeout=5)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
