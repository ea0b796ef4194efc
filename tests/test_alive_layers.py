"""The one idle-motion pass in the kiosk (Ambient through add_alive) and the frame's layers
(facemap.speech.layers.compose_controls, what KioskSession.tick draws)."""

from __future__ import annotations

import numpy as np
import pytest

from facemap.live.kiosk import Ambient
from facemap.rig.control import CONTROL_NAMES, clip, neutral
from facemap.speech import Phoneme, PhonemeTimeline, control_track, idle_motion
from facemap.speech.alive import GAZE_SEED_OFFSET
from facemap.speech.gaze import GazeConfig, add_gaze, gaze_schedule
from facemap.speech.layers import ControlLayers, compose_controls, fade_offsets, fade_weight
from facemap.speech.motion import MotionConfig
from facemap.speech.visemes import MOUTH_INDEX


def _old_chunk(seed: int, chunk_ms: int, step_ms: int, k: int, motion: str | None):
    """Ambient._chunk as it was before it went through add_alive (its own sway and gaze),
    rebuilt from the same public functions."""
    tl = PhonemeTimeline.from_tuples([(0, chunk_ms, Phoneme.SIL)])
    tr = control_track(tl, step=step_ms, blinks=True, idle=False, seed=seed + 7919 * k)
    m = None if motion is None else MotionConfig(motion)
    scale = 1.0 if m is None else m.idle
    if scale:
        sway = idle_motion(tr.times + k * chunk_ms, seed=seed, scale=scale)
        tr = tr.with_columns(**{name: tr.column(name) + v for name, v in sway.items()})
    if m is not None and m.active:
        tr = add_gaze(tr, gaze_schedule(chunk_ms, seed=seed + 7919 * k + GAZE_SEED_OFFSET,
                                        config=GazeConfig(scale=m.gaze)))
    return tr


@pytest.mark.parametrize("motion", [None, "none", "subtle", "lively"])
def test_ambient_through_add_alive_is_the_old_ambient_exactly(motion):
    seed, chunk_s, step = 11, 20.0, 20
    amb = Ambient(seed=seed, chunk_s=chunk_s, step_ms=step, motion=motion)
    rng = np.random.default_rng(5)
    # seeded session times over three chunks, plus the chunk seams
    ts = np.concatenate([rng.uniform(0.0, 3 * chunk_s, 200), [0.0, chunk_s, 2 * chunk_s - 0.001, 2 * chunk_s]])
    for k in range(3):
        old = _old_chunk(seed, amb.chunk_ms, step, k, motion)
        new = amb._chunk(k)
        assert np.array_equal(new.times, old.times)
        assert np.array_equal(new.values, old.values), (motion, k)
    for t in ts:
        k = int(t * 1000) // amb.chunk_ms
        want = _old_chunk(seed, amb.chunk_ms, step, k, motion).sample(t * 1000 - k * amb.chunk_ms)
        assert np.array_equal(amb.controls(float(t)), want)
    # the chunks hold what the pass adds: blinks always, sway and gaze by level
    v = np.concatenate([amb._chunk(k).values for k in range(3)])
    col = {n: v[:, CONTROL_NAMES.index(n)] for n in ("blink_l", "head_dx", "gaze_x")}
    assert col["blink_l"].max() > 0.9
    assert (np.ptp(col["head_dx"]) > 0) == (motion != "none")
    assert (np.ptp(col["gaze_x"]) > 0) == (motion in ("subtle", "lively"))


def test_ambient_sway_is_one_curve_across_chunks():
    amb = Ambient(seed=3, chunk_s=5.0, motion="subtle")
    j = CONTROL_NAMES.index("head_roll")
    a, b = amb._chunk(0), amb._chunk(1)
    # the last sample of chunk 0 and the first of chunk 1 are the same session time
    assert a.times[-1] == amb.chunk_ms and b.times[0] == 0
    assert a.values[-1, j] == pytest.approx(b.values[0, j], abs=1e-6)
    assert not np.array_equal(a.values[:, j], b.values[:, j])  # and it does not repeat


def test_add_alive_with_nobody_speaking_adds_no_speech_motion():
    from facemap.speech.alive import add_alive

    tl = PhonemeTimeline.from_tuples([(0, 4000, Phoneme.SIL)])
    tr = control_track(tl, step=20, blinks=False, idle=False)
    out = add_alive(tr, None, end=4000, blinks=False, idle=False, motion=MotionConfig("lively"))
    assert np.array_equal(out.values, tr.values)


# --------------------------------------------------------------------- layers


def _vectors(seed: int, n: int) -> np.ndarray:
    """Seeded control vectors spread over (and a little past) each control's range."""
    L = ControlLayers.kiosk()
    rng = np.random.default_rng(seed)
    span = L.hi - L.lo
    return (L.lo - 0.1 * span + rng.uniform(size=(n, L.lo.size)) * 1.2 * span).astype(np.float32)


def test_kiosk_layers_split_the_controls():
    L = ControlLayers.kiosk()
    assert np.array_equal(L.mouth, MOUTH_INDEX)
    names = {CONTROL_NAMES[i] for i in L.body}
    assert {"smile", "head_dx", "gaze_x", "brow_raise"} <= names
    assert not names & {"blink_l", "blink_r", "jaw_open"}
    assert np.array_equal(L.neutral, neutral())
    with pytest.raises(ValueError, match="disjoint"):
        ControlLayers(neutral=L.neutral, lo=L.lo, hi=L.hi, mouth=L.mouth, body=L.mouth)


def test_compose_is_the_old_tick_arithmetic():
    """compose_controls against KioskSession.tick's inline formula before it was one function."""
    L = ControlLayers.kiosk()
    idle, utt, end = _vectors(1, 50), _vectors(2, 50), _vectors(3, 50)
    body, mouth = L.body, L.mouth
    for i in range(50):
        c = idle[i].copy()
        c[mouth] = utt[i][mouth]
        c[body] += utt[i][body] - neutral()[body]
        assert np.array_equal(compose_controls(idle[i], L, utterance=utt[i]), clip(c))
        off = fade_offsets(end[i], L)
        w = fade_weight(37.0 * i, 500.0)
        c = idle[i].copy()
        c[body] += np.float32(w) * off
        got = compose_controls(idle[i], L, fade=off, fade_w=w)
        assert np.array_equal(got, clip(c) if w > 0 else idle[i])
    # nothing on top: the idle face as it is, a copy
    out = compose_controls(idle[0], L)
    assert np.array_equal(out, idle[0]) and out is not idle[0]


def test_fade_weight_is_a_cosine_from_one_to_zero():
    assert fade_weight(0.0, 400.0) == 1.0
    assert fade_weight(200.0, 400.0) == pytest.approx(0.5)
    assert fade_weight(400.0, 400.0) == 0.0 and fade_weight(1e6, 400.0) == 0.0
    assert fade_weight(-5.0, 400.0) == 1.0
    w = [fade_weight(t, 400.0) for t in range(0, 401, 10)]
    assert all(a >= b for a, b in zip(w, w[1:]))
    with pytest.raises(ValueError, match="fade_ms"):
        fade_weight(1.0, 0.0)
