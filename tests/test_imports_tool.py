"""scripts/imports.py finds import circles (inside functions too) and render -> facemap imports."""

from __future__ import annotations

import importlib.util
import sys

from _faces import ROOT


def _tool():
    spec = importlib.util.spec_from_file_location("imports_tool", ROOT / "scripts" / "imports.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules["imports_tool"] = mod
    spec.loader.exec_module(mod)
    return mod


def _tree(tmp_path, files: dict[str, str]):
    for name, text in files.items():
        f = tmp_path / name
        f.parent.mkdir(parents=True, exist_ok=True)
        f.write_text(text)
    return tmp_path


def test_a_circle_through_an_import_inside_a_function_is_found(tmp_path):
    t = _tool()
    root = _tree(tmp_path, {
        "facemap/__init__.py": "",
        "facemap/a.py": "from .b import x\n",
        "facemap/b.py": "def f():\n    from . import c\n",
        "facemap/c.py": "from facemap.a import y\n",
        "facemap/d.py": "from .a import y\n",
        "render/__init__.py": "",
        "render/draw.py": "import numpy\n",
    })
    g = t.import_graph(root)
    assert g["facemap.b"] == {"facemap.c"} and g["facemap.d"] == {"facemap.a"}
    assert t.circles(g) == [["facemap.a", "facemap.b", "facemap.c"]]


def test_no_circle_and_a_render_import_of_facemap_are_told_apart(tmp_path):
    t = _tool()
    root = _tree(tmp_path, {
        "facemap/__init__.py": "",
        "facemap/sub/__init__.py": "from .leaf import z\n",
        "facemap/sub/leaf.py": "from ..top import q\n",
        "facemap/top.py": "",
        "render/__init__.py": "",
        "render/draw.py": "from facemap.sub import leaf\n",
    })
    g = t.import_graph(root)
    assert t.circles(g) == []
    assert g["facemap.sub.leaf"] == {"facemap.top"}
    assert g["render.draw"] == {"facemap.sub.leaf"}
