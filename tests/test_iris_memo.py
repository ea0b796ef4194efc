"""irises_for keeps its last answers: asked again for the same photo and wireframe, the net does not run again."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import facemap.mapping.iris as iris_mod
from facemap.mapping.iris import find_irises, irises_for
from facemap.mapping.models import ModelsMissing, model_path


@pytest.fixture
def counted(monkeypatch):
    """find_irises itself, counting its calls; irises_for's memo emptied before and after."""
    calls = []

    def spy(image, ibug68, **kw):
        calls.append(1)
        return find_irises(image, ibug68, **kw)

    monkeypatch.setattr(iris_mod, "find_irises", spy)
    monkeypatch.setattr(iris_mod, "_MEMO", {})
    return calls


def test_the_same_photo_and_wireframe_are_answered_from_the_memo(astronaut, counted):
    try:
        model_path("iris_landmark")
    except ModelsMissing as exc:
        pytest.fail(str(exc), pytrace=False)
    photo, wf = astronaut
    fresh = find_irises(photo, wf.ibug_points()).as_array()
    a = irises_for(photo, wf)
    b = irises_for(photo.copy(), wf.with_nodes(wf.nodes.copy()))
    assert len(counted) == 1
    np.testing.assert_array_equal(a, fresh)
    np.testing.assert_array_equal(b, fresh)
    b[:, 2] = 0.0  # the caller's copy: the kept answer is not changed through it
    np.testing.assert_array_equal(irises_for(photo, wf), fresh)
    assert len(counted) == 1
    # another photo (one pixel) or other nodes run the net again
    other = photo.copy()
    other[0, 0, 0] ^= 1
    irises_for(other, wf)
    irises_for(photo, wf.with_nodes(wf.nodes + np.float32(0.5)))
    assert len(counted) == 3


def test_notes_are_warned_on_every_call_and_a_missing_model_still_falls_back(astronaut, counted, monkeypatch,
                                                                              tmp_path):
    photo, wf = astronaut
    shut = photo.copy()
    ib = wf.ibug_points()
    for eye in (range(36, 42), range(42, 48)):  # paint each eye over with the skin below it: no iris to find
        x0, y0 = np.floor(ib[list(eye)].min(axis=0)).astype(int) - 3
        x1, y1 = np.ceil(ib[list(eye)].max(axis=0)).astype(int) + 3
        shut[y0:y1, x0:x1] = photo[y1 + 8, (x0 + x1) // 2]
    notes = []
    for _ in range(2):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            arr = irises_for(shut, wf)
        notes.append([str(w.message) for w in caught if w.category is UserWarning])
    assert len(counted) == 1
    assert notes[0] and notes[0] == notes[1]
    assert np.all(arr[:, 2] == 0)
    # the model gone: the fallback, as before, even for a photo the memo holds
    monkeypatch.setenv("FACEMAP_MODELS", str(tmp_path))
    with pytest.warns(RuntimeWarning, match="darkest disc"):
        assert irises_for(shut, wf) is None
