"""The look cache: a stored look equals a new one in every array; other photos, wireframes or irises never share it."""

from __future__ import annotations

import dataclasses

import numpy as np

from facemap.look import look_of
from facemap.store.lookcache import cached_look, look_key


def _assert_same(a, b, where="look") -> None:
    """``a`` and ``b`` equal field by field (arrays exactly, dtypes included), recursing into dataclasses."""
    if dataclasses.is_dataclass(a):
        assert type(a) is type(b), where
        for f in dataclasses.fields(a):
            _assert_same(getattr(a, f.name), getattr(b, f.name), f"{where}.{f.name}")
    elif isinstance(a, np.ndarray):
        assert isinstance(b, np.ndarray) and a.dtype == b.dtype, where
        np.testing.assert_array_equal(a, b, err_msg=where)
    elif isinstance(a, dict):
        assert sorted(a) == sorted(b), where
        for k in a:
            _assert_same(a[k], b[k], f"{where}[{k!r}]")
    elif isinstance(a, (list, tuple)):
        assert type(a) is type(b) and len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b)):
            _assert_same(x, y, f"{where}[{i}]")
    else:
        assert a == b, where


def test_stored_look_equals_a_new_one(astronaut_face, tmp_path):
    photo, wf = astronaut_face
    fresh = look_of(photo, wf)
    a = cached_look(photo, wf, directory=tmp_path)
    (stored,) = tmp_path.glob("*.pickle")
    b = cached_look(photo, wf, directory=tmp_path)
    assert b is not a
    _assert_same(a, fresh)
    _assert_same(b, fresh)
    # the stored one gives the renderer the same per-frame uniforms as a new one
    nodes = wf.nodes + np.float32(0.75)
    for part in ("mouth", "eyes"):
        _assert_same(getattr(b, part).frame_uniforms(nodes), getattr(fresh, part).frame_uniforms(nodes), part)
    # a corrupt file is measured again (and replaced), never trusted
    stored.write_bytes(b"not a pickle")
    _assert_same(cached_look(photo, wf, directory=tmp_path), fresh)
    assert stored.read_bytes() != b"not a pickle"


def test_key_follows_the_photo_wireframe_and_irises(astronaut_face):
    photo, wf = astronaut_face
    k = look_key(photo, wf)
    assert look_key(photo.copy(), wf.with_nodes(wf.nodes.copy())) == k
    changed = photo.copy()
    changed[128, 128, 1] ^= 1  # one pixel's green
    assert look_key(changed, wf) != k
    assert look_key(photo, wf.with_nodes(wf.nodes + np.float32(0.25))) != k
    irises = np.array([[100.0, 90.0, 6.0], [150.0, 90.0, 6.0]])
    assert look_key(photo, wf, irises) != k
    assert look_key(photo, wf, irises) != look_key(photo, wf, irises + [[0.0, 0.0, 0.5], [0.0, 0.0, 0.0]])
