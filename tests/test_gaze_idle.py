"""Idle gaze: Eyes Alive statistics (magnitudes, main sequence, fixations), seeded, rest ends; pursuit."""

from __future__ import annotations

import numpy as np
import pytest

from facemap.speech import Phoneme, PhonemeTimeline
from facemap.speech.gaze import (
    GazeConfig,
    Pursuit,
    PursuitConfig,
    gaze_curves,
    gaze_schedule,
    saccade_duration,
    saccade_magnitude,
)
from facemap.speech.timeline import Timeline, Timed

LONG = 600_000  # ten minutes of idling


@pytest.fixture(scope="module")
def sched():
    return gaze_schedule(LONG, seed=11)


def _saccades(s, unit=30.0):
    out = []
    for a, b in zip(s.items, s.items[1:]):
        out.append((b.start, np.hypot(b.value.x - a.value.x, b.value.y - a.value.y) * unit, b.value.saccade))
    return np.array(out)


def test_magnitude_law_is_eyes_alives():
    p = np.array([15.0, 15.7 / np.e, 1.0])
    np.testing.assert_allclose(saccade_magnitude(p), [-6.9 * np.log(15 / 15.7), 6.9, 6.9 * np.log(15.7)])
    assert saccade_duration(0) == 25 and saccade_duration(10) == 49


def test_away_saccades_follow_the_magnitude_distribution(sched):
    mags = np.array([np.hypot(f.x, f.y) * 30 for f in sched.values])
    away = mags[mags > 1.6]  # beyond the on-listener jitter of 1.5 deg
    assert len(away) > 60
    # A = -6.9 ln(P/15.7), P ~ U(0, 15], clipped at 15 deg: median 6.9 ln(15.7/7.5) = 5.1 deg
    # (the few under 1.6 deg are left out above, which moves the median up a little)
    assert 4.3 < np.median(away) < 6.8
    assert away.max() <= 15.0 + 1e-6
    assert np.mean(away > 10) == pytest.approx(np.exp(-10 / 6.9) * 15.7 / 15, abs=0.12)


def test_durations_follow_the_main_sequence(sched):
    s = _saccades(sched)
    np.testing.assert_array_equal(s[:, 2], np.round(25 + 2.4 * s[:, 1]))


def test_fixations_last_human_times(sched):
    d = np.array([it.duration for it in sched])[1:-1]
    assert 700 < np.median(d) < 2500 and d.min() >= 150
    rate = len(sched) / (LONG / 60_000)
    assert 25 < rate < 80  # saccades a minute


def test_seeded_and_starts_and_ends_on_the_listener(sched):
    assert gaze_schedule(LONG, seed=11) == sched
    assert gaze_schedule(LONG, seed=12) != sched
    t = np.array([0, LONG - 1])
    gx, gy = gaze_curves(t, sched)
    assert gx.tolist() == [0, 0] and gy.tolist() == [0, 0]


def test_saccades_are_smooth_and_within_their_duration(sched):
    it = next(i for i in sched.items[1:] if np.hypot(i.value.x, i.value.y) > 0.1)
    t = np.arange(it.start - 5, it.start + it.value.saccade + 6)
    gx, gy = gaze_curves(t, sched)
    assert gx[0] == gx[4] and abs(gx[-1] - it.value.x) < 1e-6  # still before, arrived after
    v = np.abs(np.diff(gx))
    assert np.argmax(v) in range(len(v) // 3, 2 * len(v) // 3 + 1)  # fastest in the middle (minimum jerk)


def test_speaking_looks_at_the_listener_more():
    speech = Timeline((Timed(0, LONG, "talk"),))
    talk = gaze_schedule(LONG, seed=3, speech=speech)
    idle = gaze_schedule(LONG, seed=3)

    def away_share(s):
        t = np.arange(0, LONG, 50)
        gx, gy = gaze_curves(t, s)
        return np.mean(np.hypot(gx, gy) * 30 > 1.6), np.abs(np.hypot(gx, gy)).mean()

    (a_t, m_t), (a_i, m_i) = away_share(talk), away_share(idle)
    assert a_t < 0.7 * a_i and m_t < 0.75 * m_i


def test_config_is_validated():
    for kw in (dict(away_prob=1.5), dict(mutual_ms=50), dict(scale=-1), dict(deg_per_unit=0)):
        with pytest.raises(ValueError, match="GazeConfig"):
            GazeConfig(**kw)
    with pytest.raises(ValueError, match="PursuitConfig"):
        PursuitConfig(max_speed=0)


def test_pipeline_gaze_only_with_motion():
    from facemap.rig.control import CONTROL_NAMES
    from facemap.speech.motion import MotionConfig
    from facemap.speech.pipeline import control_track

    tl = PhonemeTimeline.from_tuples([(0, 20_000, Phoneme.SIL)])
    gx = CONTROL_NAMES.index("gaze_x")
    assert not control_track(tl, step=20, seed=1).values[:, gx].any()
    assert control_track(tl, step=20, seed=1, motion=MotionConfig("subtle")).values[:, gx].any()
    assert not control_track(tl, step=20, seed=1, idle=False, motion=MotionConfig("subtle")).values[:, gx].any()


# ------------------------------------------------------------------ pursuit


def test_pursuit_is_critically_damped_and_speed_limited():
    p = Pursuit(PursuitConfig(omega=8.0, max_speed=100.0))
    xs = np.array([p.step((0.5, 0.0), 0.01)[0] for _ in range(200)])
    assert xs.max() <= 0.5 + 1e-9  # no overshoot
    assert abs(xs[-1] - 0.5) < 1e-4
    # unlimited, a step is the exact solution: cutting time differently gives the same point
    a, b = Pursuit(PursuitConfig(max_speed=100.0)), Pursuit(PursuitConfig(max_speed=100.0))
    for _ in range(10):
        a.step((0.3, -0.2), 0.05)
    b.step((0.3, -0.2), 0.5)
    np.testing.assert_allclose(a.x, b.x, atol=1e-9)
    slow = Pursuit(PursuitConfig(omega=30.0, max_speed=1.0))
    prev = slow.x.copy()
    for _ in range(50):
        cur = slow.step((0.9, 0.0), 1 / 60)
        assert np.linalg.norm(cur - prev) <= 1.0 / 60 + 1e-9
        prev = cur
