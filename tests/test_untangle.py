"""Fold-free fits and rigs by construction: untangling, the refusal of crossed landmarks, the rig's limits.

Ground truth is made here: a known fold (landmark nodes pushed across their
neighbours) must come out unfolded and close to where it was; a mirrored
landmark set must be refused; a close-up's surround reaches past the photo's
edge; a rig on a folded rest mesh is one clear error, and the rig's limits
never crash where the speech controls alone would fold (the bug of
``_expression_limit`` on a third of the corpus).
"""

from __future__ import annotations

import numpy as np
import pytest

from facemap.errors import FacemapError, FeatureError
from facemap.mapping.contours import untangle
from facemap.mapping.fitting import load_reference
from facemap.rig import FaceNotAnimatable, Rig
from facemap.types import signed_areas
from facemap.wireframe import SURROUND_MIN_BAND, SURROUND_REACH, retile_surround


def _skin(wf):
    return wf.triangles[wf.layers["skin"]]


@pytest.fixture(scope="module")
def ref():
    return load_reference().wireframe


def test_untangle_leaves_a_fold_free_mesh_alone(ref):
    nodes = ref.nodes.astype(np.float64) * 1.7 + 40.0
    u = untangle(nodes, ref)
    assert u.folded == 0 and u.blend == 0.0
    np.testing.assert_array_equal(u.nodes, nodes)


def test_untangle_undoes_a_known_fold_near_where_it_was(ref):
    nodes = ref.nodes.astype(np.float64).copy()
    iod = float(np.linalg.norm(nodes[ref.ibug68[45]] - nodes[ref.ibug68[36]]))
    # push the left mouth corner landmark (48) past the lower lip's middle: several skin triangles fold
    a, b = ref.ibug68[48], ref.ibug68[57]
    nodes[a] = nodes[b] + 0.15 * iod * np.array([0.3, 1.0])
    tris = _skin(ref)
    before = int((signed_areas(nodes, tris) <= 0).sum())
    assert before > 0
    u = untangle(nodes, ref)
    assert u.folded >= before
    assert np.all(signed_areas(u.nodes, tris) > 0)
    assert 0.0 < u.blend <= 1.0
    # the landmarks that were not moved stay close to where they were (the blend is as small as it can be)
    others = np.setdiff1d(ref.ibug68, [a])
    drift = np.linalg.norm(u.nodes[others] - nodes[others], axis=1).max() / iod
    assert drift < 0.5


def test_untangle_refuses_mirrored_landmarks(ref):
    nodes = ref.nodes.astype(np.float64).copy()
    nodes[:, 1] = 500.0 - nodes[:, 1]  # upside down: every triangle reversed
    with pytest.raises(FeatureError, match="upside down"):
        untangle(nodes, ref)


def test_a_close_up_surround_reaches_past_the_photo_edge(ref):
    # the face's margin ring fills a photo that ends just below the chin
    m = ref.nodes[ref.group("margin")].astype(np.float64)
    w, h = int(m[:, 0].max() + 2), int(m[:, 1].max() + 2)
    size = float(np.ptp(m, axis=0).max())
    for reach in (None, SURROUND_REACH):
        wf = retile_surround(ref, w, h, reach=reach)
        ring = wf.nodes[wf.group("border")].astype(np.float64)
        assert ring[:, 1].max() >= m[:, 1].max() + SURROUND_MIN_BAND * size - 1e-3
        assert ring[:, 0].max() >= m[:, 0].max() + SURROUND_MIN_BAND * size - 1e-3
        assert np.all(signed_areas(wf.nodes, wf.triangles[wf.layers["surround"]]) > 0)
    with pytest.raises(ValueError, match="min_band"):
        retile_surround(ref, w, h, reach=0.3, min_band=0.4)


def test_a_rig_on_a_folded_rest_mesh_is_one_clear_error(ref):
    wf = retile_surround(ref, 400, 400)
    nodes = wf.nodes.copy()
    a, b = wf.ibug68[48], wf.ibug68[54]
    nodes[[a, b]] = nodes[[b, a]]  # swap the mouth corners: the mouth's triangles fold
    with pytest.raises(FaceNotAnimatable, match="folded at rest") as e:
        Rig(wf.with_nodes(nodes))
    assert isinstance(e.value, FacemapError) and "\n" not in str(e.value)


@pytest.mark.parametrize("lip_width", [0.2, 0.6])
def test_rig_limits_hold_where_the_speech_controls_alone_would_fold(ref, lip_width):
    # lips that narrow this far fold the mouth corners' triangles at full amplitude, with no
    # expression at all: the old expression limit crashed here ("zero-size array to reduction
    # operation minimum"), as it did on a third of the corpus; now the lip limit takes them back
    from facemap.rig import RigConfig

    rig = Rig(retile_surround(ref, 400, 400), RigConfig(lip_width=lip_width))
    assert 0.0 < rig.lip_limit < 1.0
    assert rig.jaw_limit == 1.0
    eyes, mouth = rig._region_corners()
    assert min(rig._area_ratios(eyes).min(), rig._area_ratios(mouth).min()) > 0.02
