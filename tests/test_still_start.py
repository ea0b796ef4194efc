"""A still with a stored fit, look and glasses imports only what it draws with, and starts no subprocess (issue 22).

``facemap render PHOTO --fit fit.json`` the second time (the look and the
glasses stored by the first) must not import Pillow (a plain JPEG is decoded by
OpenCV), numpy.ma (np.unique's), the glasses finder, the rig or the fitting
code, and must not run ``ldconfig`` (``ctypes.util.find_library``) for the GL
libraries; its frame is the first run's.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np

from facemap.store.fitfile import Fit, save_fit

ROOT = Path(__file__).resolve().parents[1]

_CHILD = """
import json, runpy, sys
started = []
sys.addaudithook(lambda event, args: started.append(str(args[0])) if event == "subprocess.Popen" else None)
out = sys.argv.pop(1)
sys.argv[0] = "facemap"
try:
    runpy.run_module("facemap", run_name="__main__", alter_sys=True)
except SystemExit as e:
    code = e.code
with open(out, "w") as f:
    json.dump({"code": code, "modules": sorted(sys.modules), "started": started}, f)
"""

NOT_IN_A_STILL = ("PIL", "numpy.ma", "zipfile", "scipy", "traceback", "facemap.look.glasses", "facemap.rig.assembly",
                  "facemap.rig.cache", "facemap.store.fitcache", "facemap.mapping", "facemap.speech", "facemap.video")


def test_a_stored_still_imports_only_what_it_draws_with(tmp_path, astronaut_face):
    photo, wf = astronaut_face
    jpg, fit = tmp_path / "face.jpg", tmp_path / "fit.json"
    cv2.imwrite(str(jpg), photo, [cv2.IMWRITE_JPEG_QUALITY, 95])
    save_fit(Fit(wireframe=wf, width=256, height=256, features=np.zeros((5, 2))), fit)
    env = dict(os.environ, PYTHONPATH=str(ROOT), FACEMAP_CACHE=str(tmp_path / "cache"))
    args = ["render", str(jpg), "--fit", str(fit), "-o"]
    first = subprocess.run([sys.executable, "-m", "facemap", *args, str(tmp_path / "first.png")], env=env,
                           cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert first.returncode == 0, first.stderr
    report = tmp_path / "report.json"
    second = subprocess.run([sys.executable, "-c", _CHILD, str(report), *args, str(tmp_path / "second.png")],
                            env=env, cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert second.returncode == 0, second.stderr
    got = json.loads(report.read_text())
    assert got["code"] in (0, None)
    loaded = [m for m in got["modules"] for pkg in NOT_IN_A_STILL if m == pkg or m.startswith(pkg + ".")]
    assert loaded == []
    assert got["started"] == []
    a, b = (cv2.imread(str(tmp_path / n), cv2.IMREAD_UNCHANGED) for n in ("first.png", "second.png"))
    assert a is not None and a.shape == (256, 256, 3) and np.array_equal(a, b)


def test_a_still_leaves_the_cycle_collector_as_it_found_it(tmp_path, astronaut_face, gl_context):
    """The still turns Python's cycle collector off while it draws, and on again after (the CLI runs in tests too)."""
    import gc

    from facemap.cli.main import main

    photo, wf = astronaut_face
    jpg, fit = tmp_path / "face.jpg", tmp_path / "fit.json"
    cv2.imwrite(str(jpg), photo)
    save_fit(Fit(wireframe=wf, width=256, height=256, features=np.zeros((5, 2))), fit)
    try:
        for enabled in (True, False):
            (gc.enable if enabled else gc.disable)()
            assert main(["render", str(jpg), "--fit", str(fit), "-o", str(tmp_path / "o.png")]) == 0
            assert gc.isenabled() is enabled
            assert main(["render", str(jpg), "--fit", str(fit), "-o", str(tmp_path / "o.bad")]) == 1  # an error too
            assert gc.isenabled() is enabled
    finally:
        gc.enable()
        gl_context.make_current()
