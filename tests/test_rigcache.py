"""The rig cache: a stored rig poses exactly like a new one; other wireframes or code never share it."""

from __future__ import annotations

import numpy as np

from facemap.rig.control import CONTROLS
from facemap.rig import Rig, RigConfig
from facemap.rig.cache import cached_rig, rig_key


def test_stored_rig_poses_like_a_new_one(astronaut, tmp_path):
    wf = astronaut[1]
    a = cached_rig(wf, directory=tmp_path)
    (stored,) = tmp_path.glob("*.pickle")
    b = cached_rig(wf, directory=tmp_path)
    assert b is not a and b.wireframe is wf
    fresh = Rig(wf)
    c = np.random.default_rng(5).random((40, len(CONTROLS))).astype(np.float32)
    np.testing.assert_array_equal(b.pose_many(c), fresh.pose_many(c))
    assert (b.jaw_limit, b.head_limit) == (fresh.jaw_limit, fresh.head_limit)
    # a corrupt file is set up again (and replaced), never trusted
    stored.write_bytes(b"not a pickle")
    d = cached_rig(wf, directory=tmp_path)
    np.testing.assert_array_equal(d.pose_many(c), fresh.pose_many(c))


def test_key_follows_the_wireframe_and_config(astronaut):
    wf = astronaut[1]
    moved = wf.with_nodes(wf.nodes + np.float32(0.5))
    assert rig_key(wf) == rig_key(wf)
    assert rig_key(wf) != rig_key(moved)
    assert rig_key(wf) != rig_key(wf, RigConfig(jaw_drop=0.3))
