"""``sheet --expressions`` lays one face's cells out in a grid, not a strip of tiny faces."""

from __future__ import annotations

import numpy as np
import pytest

from facemap.store.fitfile import Fit
from facemap.sheet import BACKGROUND, expression_poses, expression_sheet

pytestmark = pytest.mark.gl


@pytest.fixture(scope="module")
def face(astronaut_face):
    photo, wf = astronaut_face
    return photo, Fit(wireframe=wf, width=photo.shape[1], height=photo.shape[0], features=np.zeros((5, 2)))


def test_expression_cells_in_rows_of_five(face, gl_context):
    gl_context.make_current()
    n = len(expression_poses())
    calls = []
    img = expression_sheet([face], cell_width=64, msaa=0, context=gl_context,
                           progress=lambda done, total: calls.append((done, total)))
    h, w = img.shape[:2]
    rows = -(-n // 5)
    assert rows >= 2 and w < 2 * h  # a grid, not a 13-cell strip (which is about 9 times wider than high)
    gap = max(2, 64 // 40)
    assert w == 5 * 64 + 6 * gap
    assert calls == [(k, n) for k in range(1, n + 1)]
    # the places after the last cell are empty: background only
    last_row_y = h - gap - 1
    empty_x0 = gap + (n - (rows - 1) * 5) * (64 + gap) + gap
    assert (img[last_row_y - 10:last_row_y, empty_x0:w - gap] == BACKGROUND).all()
    # every filled cell has a face in it (not background)
    for k in range(n):
        r, c = divmod(k, 5)
        x, y = gap + c * (64 + gap), gap + r * (img.shape[0] - gap) // rows
        assert not (img[y + 5:y + 20, x + 5:x + 59] == BACKGROUND).all(), k


def test_two_faces_each_start_a_row(face, gl_context):
    gl_context.make_current()
    one = expression_sheet([face], cell_width=48, msaa=0, context=gl_context)
    two = expression_sheet([face, face], cell_width=48, msaa=0, context=gl_context)
    gap = max(2, 48 // 40)
    assert two.shape[1] == one.shape[1] and two.shape[0] == 2 * one.shape[0] - gap
    np.testing.assert_array_equal(two[:one.shape[0]], one)


def test_columns_is_checked(face):
    with pytest.raises(ValueError, match="columns"):
        expression_sheet([face], columns=0)
