"""Load GLSL programs from ``shaders/*.glsl``: one file per program, stages behind guards.

A shader file holds every stage of one program::

    #include "common.glsl"          // from shaders/include/
    #ifdef VERTEX_SHADER
    ...
    #endif
    #ifdef FRAGMENT_SHADER
    ...
    #endif

For each stage the loader prepends ``#version 330 core``, ``#define
<STAGE>_SHADER`` and the caller's defines, then ``#line 1 0`` so the
compiler's line numbers are the file's own.  Each ``#include`` gets its own
source-string number (1, 2, ...) and the main file's numbering is restored
after it, so an error message ``1:7(3)`` means line 7 of the first included
file.  A compile or link failure raises :class:`ShaderError` naming the file,
the stage and the log, followed by the numbered source.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Mapping

import moderngl

from .errors import ShaderError

__all__ = ["load_program", "stage_sources", "shader_path", "STAGES"]

GLSL_VERSION = "330 core"
#: (define, moderngl keyword) for each stage a file may contain, in pipeline order.
STAGES = (("VERTEX_SHADER", "vertex_shader"), ("GEOMETRY_SHADER", "geometry_shader"),
          ("FRAGMENT_SHADER", "fragment_shader"))

def _shaders_dir() -> Path:
    # a checkout (or editable install) has shaders/ beside render/; an installed wheel puts
    # them inside the facemap package (facemap/shaders), which a wheel installs beside render/
    root = Path(__file__).resolve().parent.parent
    for d in (root / "shaders", root / "facemap" / "shaders"):
        if d.is_dir():
            return d
    return root / "shaders"


#: The directory of the bundled programs (``shaders/``).
SHADERS = _shaders_dir()
_INCLUDE = re.compile(r'^\s*#\s*include\s+"([^"]+)"\s*$')


def shader_path(name: str | Path, directory: Path | None = None) -> Path:
    """The file of program ``name`` (``"face"`` -> ``shaders/face.glsl``); paths pass through."""
    p = Path(name)
    if p.suffix == ".glsl" or p.is_absolute() or len(p.parts) > 1:
        return p
    return (directory or SHADERS) / f"{name}.glsl"


def _expand(path: Path) -> tuple[str, list[Path]]:
    """Source with includes spliced in and ``#line`` directives; the source-string files."""
    files = [path]
    try:
        lines = path.read_text().splitlines()
    except OSError as e:
        raise ShaderError(f"{path}: cannot read shader ({e.strerror or e})") from None
    out = []
    for n, line in enumerate(lines, start=1):
        m = _INCLUDE.match(line)
        if not m:
            out.append(line)
            continue
        inc = path.parent / "include" / m.group(1)
        if not inc.exists():
            inc = path.parent / m.group(1)
        try:
            body = inc.read_text().splitlines()
        except OSError:
            raise ShaderError(f"{path}:{n}: cannot include {m.group(1)!r} (looked in {path.parent / 'include'})") \
                from None
        files.append(inc)
        out.append(f"#line 1 {len(files) - 1}")
        out.extend(body)
        out.append(f"#line {n + 1} 0")
    return "\n".join(out) + "\n", files


def _numbered(files: list[Path]) -> str:
    blocks = []
    for k, f in enumerate(files):
        text = f.read_text().splitlines()
        width = len(str(len(text)))
        body = "\n".join(f"{i:>{width}} | {line}" for i, line in enumerate(text, start=1))
        blocks.append(f"--- source {k}: {f} ---\n{body}")
    return "\n".join(blocks)


def stage_sources(name: str | Path, *, version: str = GLSL_VERSION, preamble: str = "",
                  defines: Mapping[str, object] | None = None,
                  directory: Path | None = None) -> tuple[dict[str, str], list[Path]]:
    """The complete source of each stage of program ``name``, as :func:`load_program` compiles it.

    Parameters
    ----------
    name : str or Path
        Program name (a file in ``directory``, default facemap's ``shaders/``) or a path.
    version : str
        The ``#version`` line's argument: ``"330 core"`` for desktop GL, ``"300 es"``
        for WebGL2 (``facemap.web`` generates the browser's shaders from the same files).
    preamble : str
        Lines placed after the ``#version`` line and before the defines (an ES
        source's default ``precision`` statements).
    defines : mapping, optional
        Extra ``#define NAME VALUE`` lines for every stage.

    Returns
    -------
    stages : dict of str to str
        moderngl keyword (``"vertex_shader"`` ...) -> source, for each stage the file has.
    files : list of Path
        The source-string files (0: the program's file, then its includes).

    Raises
    ------
    ShaderError
        Missing or unreadable file or include, or no vertex or fragment stage.
    """
    path = shader_path(name, directory)
    src, files = _expand(path)
    extra = "".join(f"#define {k} {v}\n" for k, v in (defines or {}).items())
    stages = {}
    for define, kw in STAGES:
        if re.search(rf"\b{define}\b", src):
            stages[kw] = f"#version {version}\n{preamble}#define {define}\n{extra}#line 1 0\n{src}"
    if "vertex_shader" not in stages or "fragment_shader" not in stages:
        raise ShaderError(f"{path}: needs '#ifdef VERTEX_SHADER' and '#ifdef FRAGMENT_SHADER' sections")
    return stages, files


def load_program(ctx: moderngl.Context, name: str | Path, *, defines: Mapping[str, object] | None = None,
                 directory: Path | None = None) -> moderngl.Program:
    """Compile and link the program in ``shaders/<name>.glsl``.

    Parameters
    ----------
    ctx : moderngl.Context
        Must be current.
    name : str or Path
        Program name (a file in ``directory``, default facemap's ``shaders/``) or a path.
    defines : mapping, optional
        Extra ``#define NAME VALUE`` lines for every stage.

    Raises
    ------
    ShaderError
        Missing file, no vertex or fragment stage, or a compile/link error;
        the message names the file and stage and shows the numbered source.
    """
    path = shader_path(name, directory)
    stages, files = stage_sources(path, defines=defines)
    try:
        return ctx.program(vertex_shader=stages["vertex_shader"], fragment_shader=stages["fragment_shader"],
                           geometry_shader=stages.get("geometry_shader"))
    except moderngl.Error as e:
        log = str(e).strip()
        what = "link" if "link" in log.lower()[:200] else "compile"
        stage = next((kw.replace("_", " ") for _, kw in STAGES if kw in log), "shader")
        names = ", ".join(f"{k} = {f.name}" for k, f in enumerate(files))
        raise ShaderError(f"{path}: {stage} failed to {what} (source strings: {names})\n{log}\n\n{_numbered(files)}") \
            from None
