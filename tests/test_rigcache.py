"""The rig cache: a stored rig poses exactly like a new one; other wireframes or code never share it."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np

from facemap.rig.control import CONTROLS
from facemap.rig import Rig, RigConfig
from facemap.rig.cache import cached_rig, rig_key
from facemap.wireframe import default_wireframe

ROOT = Path(__file__).resolve().parents[1]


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
    # the same wireframe and config give the same key: a copy of it, and in another interpreter (the
    # key names a file on disk, so it must not hang on object identity or Python's hash seed)
    assert rig_key(wf.with_nodes(wf.nodes.copy())) == rig_key(wf)
    assert rig_key(wf, RigConfig(jaw_drop=0.3)) == rig_key(wf, RigConfig(jaw_drop=0.3))
    code = ("from facemap.wireframe import default_wireframe; from facemap.rig.cache import rig_key; "
            "print(rig_key(default_wireframe()))")
    env = dict(os.environ, PYTHONPATH=str(ROOT), PYTHONHASHSEED="12345")
    other = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120, check=True)
    assert other.stdout.strip() == rig_key(default_wireframe())
    # and anything else another
    assert rig_key(wf) != rig_key(moved)
    assert rig_key(wf) != rig_key(wf, RigConfig(jaw_drop=0.3))
