"""The browser's shaders: ``shaders/*.glsl`` in their GLSL ES 3.00 form, generated, never copied.

The desktop loader (:func:`render.programs.stage_sources`) splices the
includes and adds the stage guards; here the same sources get ``#version 300
es`` and default precisions instead of ``#version 330 core``, so the browser
compiles exactly the programs the Python renderer runs and the two cannot
drift apart.  ``tests/test_web.py`` compiles them in Chromium.
"""

from __future__ import annotations

import json
import re

from facemap._paths import SHADERS
from render.programs import stage_sources

__all__ = ["PROGRAMS", "ES_VERSION", "es_sources", "shaders_js"]

#: The programs the player draws with: the layers of ``render.renderer`` (the eyes where the
#: renderer has them; the pressed lips' band) and the full-target quad that shows the sRGB frame on the canvas.
PROGRAMS = ("mouth", "face", "lips", "fringe", "quad") + (("eye",) if (SHADERS / "eye.glsl").exists() else ())
ES_VERSION = "300 es"
# ES has no default float precision in fragment shaders; the desktop programs are written
# for highp (pixel positions of photos thousands of pixels wide), so ask for it everywhere.
_PREAMBLE = "precision highp float;\nprecision highp int;\nprecision highp sampler2D;\n"


_COMMENT = re.compile(r"//[^\n]*")
_STAGE_DEFINES = {"vertex": "#define VERTEX_SHADER\n", "fragment": "#define FRAGMENT_SHADER\n"}


def es_sources(programs: tuple[str, ...] = PROGRAMS) -> dict[str, dict[str, str]]:
    """``{program: {"vertex": source, "fragment": source}}`` in GLSL ES 3.00.

    Raises
    ------
    render.errors.ShaderError
        A program's file is missing or lacks a stage.
    ValueError
        A program has a geometry stage (WebGL2 has none).
    """
    out = {}
    for name in programs:
        stages, _ = stage_sources(name, version=ES_VERSION, preamble=_PREAMBLE)
        if "geometry_shader" in stages:
            raise ValueError(f"shaders/{name}.glsl has a geometry stage, which WebGL2 does not have")
        out[name] = {"vertex": stages["vertex_shader"], "fragment": stages["fragment_shader"]}
    return out


def _shared_form(name: str, src: dict[str, str]) -> dict[str, str]:
    """A program's two stages as one body and the line that picks the stage (they differ in nothing else),
    comments blanked (line numbers kept, so a compile error's line is the file's)."""
    v, f = src["vertex"], src["fragment"]
    head, sep, body = v.partition(_STAGE_DEFINES["vertex"])
    if not sep or f != head + _STAGE_DEFINES["fragment"] + body:
        raise ValueError(f"shaders/{name}.glsl: its stages differ in more than the stage define")
    return {"head": head, "body": _COMMENT.sub("", body)}


def shaders_js(programs: tuple[str, ...] = PROGRAMS) -> str:
    """A script defining ``window.FACEMAP_SHADERS`` (loaded by ``<script src>``, so ``file://`` works).

    ``FACEMAP_SHADERS[name][stage]`` is the source :func:`es_sources` gives
    (less its comments): each program's shared body is sent once and the page
    puts each stage's ``#define`` in front of it.
    """
    shared = {name: _shared_form(name, s) for name, s in es_sources(programs).items()}
    return ("(function () {\n  const P = " + json.dumps(shared, separators=(",", ":")) + ";\n"
            "  const S = window.FACEMAP_SHADERS = {};\n"
            "  for (const n of Object.keys(P)) S[n] = {vertex: P[n].head + " + json.dumps(_STAGE_DEFINES["vertex"])
            + " + P[n].body, fragment: P[n].head + " + json.dumps(_STAGE_DEFINES["fragment"]) + " + P[n].body};\n"
            "})();\n")
