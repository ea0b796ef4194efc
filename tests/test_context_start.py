"""Making an EGL context starts no subprocess: glcontext is given the libraries' sonames (render.context).

Left to itself glcontext asks ``ctypes.util.find_library`` for libGL and
libEGL, which runs ``ldconfig -p`` twice (about 25 ms of a still's start), and
releasing the context looked libEGL up the same way again.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

_CHILD = """
import json, sys
started = []
sys.addaudithook(lambda event, args: started.append(str(args[0])) if event == "subprocess.Popen" else None)
from render.context import create_offscreen
gl = create_offscreen("egl")
renderer = gl.ctx.info["GL_RENDERER"]
gl.release()
print(json.dumps({"started": started, "renderer": renderer}))
"""


def _run(code: str, cwd: Path) -> dict:
    env = dict(os.environ, PYTHONPATH=str(ROOT))  # run elsewhere, so that this checkout's render is the one imported
    env.pop("FACEMAP_GL", None)  # EGL is what these tests are about
    r = subprocess.run([sys.executable, "-c", code], env=env, cwd=cwd, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout.splitlines()[-1])


def test_an_egl_context_is_made_and_released_without_a_subprocess(tmp_path):
    got = _run(_CHILD, tmp_path)
    assert got["renderer"]
    assert got["started"] == []


def test_a_soname_that_does_not_load_leaves_the_lookup_to_glcontext(tmp_path):
    """Where the usual sonames are not there, glcontext finds the libraries itself (in subprocesses), as before."""
    code = ("import render.context as c\n"
            "c._EGL_SONAMES = {'libgl': 'libGL-not-here.so.1', 'libegl': 'libEGL.so.1'}\n"
            "assert c._egl_libraries() == {}\n" + _CHILD)
    got = _run(code, tmp_path)
    assert got["renderer"]
    assert got["started"]  # find_library's ldconfig: the old way still works


def test_an_egl_display_warmed_in_a_thread_gives_the_same_context(tmp_path):
    """warm_egl initialises EGL beside the caller's work; the context made next waits for it and works."""
    code = ("import render.context as c\n"
            "c.warm_egl('osmesa')\n"
            "assert c._warming is None  # another backend first: nothing to warm\n"
            "c.warm_egl(None)\n"
            "assert c._warming is not None\n" + _CHILD.replace('create_offscreen("egl")', 'create_offscreen(None)')
            + "assert c._warming is None\n")
    got = _run(code, tmp_path)
    assert got["renderer"]
    assert got["started"] == []
