"""A kiosk recording ends at rest with the eyes open, however the kiosk was stopped."""

from __future__ import annotations

import numpy as np

from facemap.rig.control import CONTROL_NAMES, neutral
from facemap.live.kiosk import FrameState, Recorder

BL, BR = CONTROL_NAMES.index("blink_l"), CONTROL_NAMES.index("blink_r")
JAW = CONTROL_NAMES.index("jaw_open")


def _frame(t, *, blink=0.0, jaw=0.0, utterance=None):
    c = neutral()
    c[[BL, BR]] = blink
    c[JAW] = jaw
    return FrameState(t=t, nodes=np.zeros((3, 2), np.float32), controls=c, utterance=utterance)


def test_stopped_mid_blink_the_recording_ends_with_the_eyes_open():
    r = Recorder(fps=25)
    for k in range(10):
        r.add_frame(_frame(k / 25))
    r.add_frame(_frame(10 / 25, blink=0.5))  # idle, at rest, but the lids half down: then stopped
    r.finish()
    assert r.tail == Recorder.REST_FRAMES and r.n_frames == 11 + Recorder.REST_FRAMES
    for _, _, c, rest, _ in r.frames[-Recorder.REST_FRAMES:]:
        assert rest and c[BL] == 0 and c[BR] == 0
    assert r.frames[10][2][BL] == np.float32(0.5)  # what was shown stays as it was


def test_stopped_mid_sentence_and_mid_blink_ends_at_rest_eyes_open():
    r = Recorder(fps=25)
    for k in range(5):
        r.add_frame(_frame(k / 25, jaw=0.4, blink=1.0 if k == 4 else 0.0, utterance="u1"))
    r.finish()
    _, _, c, rest, _ = r.frames[-1]
    assert rest and c[JAW] == neutral()[JAW] and c[BL] == 0 and c[BR] == 0


def test_a_recording_of_one_idle_frame_gets_its_rest_frames():
    """One frame drawn before the kiosk was stopped (it used to fail with an IndexError)."""
    r = Recorder(fps=25)
    r.add_frame(_frame(0.0))
    r.finish()
    assert r.n_frames == Recorder.REST_FRAMES and r.lead == Recorder.REST_FRAMES - 1
    assert all(f[3] for f in r.frames)


def test_settled_end_adds_nothing():
    r = Recorder(fps=25)
    for k in range(6):
        r.add_frame(_frame(k / 25))
    r.finish()
    assert r.tail == 0 and r.n_frames == 6 + r.lead
