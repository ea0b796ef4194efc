"""The kiosk page's frame composition (player.js ``composeControls`` and friends, what ``Kiosk._frame``
draws) in real headless Chromium against ``facemap.speech.layers`` (what ``KioskSession.tick`` draws),
on a seeded idle chunk and a seeded utterance at many times: speaking, fading out, idle, and with
controls pushed past their ranges so the clip bounds are hit."""

from __future__ import annotations

import numpy as np
import pytest

from facemap.live.kiosk import Ambient
from facemap.rig.control import CONTROL_NAMES
from facemap.speech import Phoneme, PhonemeTimeline, control_track
from facemap.speech.expression import ExpressionEvent, ExpressionTrack
from facemap.speech.layers import ControlLayers, compose_controls, fade_offsets, fade_weight
from facemap.speech.motion import MotionConfig
from facemap.speech.track import ControlTrack
from facemap.web.export import asset_text

# Float32 throughout on both sides (Math.fround after each operation): they agree to the bit but
# where Math.cos and math.cos differ by an ulp in the fade's weight, about 1e-7 in a control.
TOL = 1e-6
FADE_MS = 400.0
# The page's Kiosk._frame on plain data: the idle chunk and the utterance sampled into control
# vectors by Kiosk._controls (a face's index and neutral are all it reads), the fade's offsets at
# the utterance's last frame, its weight, and composeControls.  frames: [session ms, utterance ms or
# null, ms since the utterance ended or null].
HARNESS = """
const [amb, utt, names, neutral, lo, hi, layerNames, frames, fadeMs] = arguments;
const face = {index: Object.fromEntries(names.map((n, i) => [n, i])), neutral: Float32Array.from(neutral),
              rig: {lo, hi}};
const track = d => new facemap.Track({names: d.names, times: Int32Array.from(d.times),
                                      values: Float32Array.from(d.values), end_ms: d.times[d.times.length - 1]});
const idleTr = track(amb), uttTr = track(utt), C = names.length;
const L = facemap.controlLayers(face, ...layerNames);
const controls = facemap.Kiosk.prototype._controls;
const fade = facemap.fadeOffsets(controls.call({face}, uttTr, utt.end, new Float32Array(C)), L);
return frames.map(([t, ut, since]) => {
  const idle = controls.call({face}, idleTr, t, new Float32Array(C));
  const u = ut === null ? null : controls.call({face}, uttTr, ut, new Float32Array(C));
  const w = since === null ? 0 : facemap.fadeWeight(since, fadeMs);
  return Array.from(facemap.composeControls(new Float32Array(C), idle, u, since === null ? null : fade, w, L));
});
"""


def _payload(tr: ControlTrack, names=CONTROL_NAMES) -> dict:
    cols = [CONTROL_NAMES.index(n) for n in names]
    return {"names": list(names), "times": tr.times.tolist(), "values": tr.values[:, cols].ravel().tolist()}


def _real_tracks():
    """The kiosk's own idle chunk (lively: sway, blinks, gaze) and a lively utterance with expressions."""
    idle = Ambient(seed=5, chunk_s=10.0, motion="lively")._chunk(0)
    tl = PhonemeTimeline.from_tuples([(0, 200, Phoneme.SIL), (200, 380, Phoneme.B), (380, 700, Phoneme.AA),
                                      (700, 820, Phoneme.T), (820, 1100, Phoneme.IY), (1100, 1500, Phoneme.SIL),
                                      (1500, 1700, Phoneme.M), (1700, 2100, Phoneme.OW), (2100, 2300, Phoneme.SIL)])
    ex = ExpressionTrack((ExpressionEvent(100, "smile", 1.0), ExpressionEvent(900, "surprise", 0.8),
                          ExpressionEvent(1200, "gaze_x", -1.0), ExpressionEvent(1800, "smile", 0.2)))
    utt = control_track(tl, step=10, blinks=False, idle=False, motion=MotionConfig("lively"), expressions=ex, seed=2)
    return idle, utt


def _random_tracks():
    """Seeded tracks over and past every control's range: the sums hit both clip bounds."""
    L = ControlLayers.kiosk()
    rng = np.random.default_rng(9)
    span = L.hi - L.lo

    def track(n, step):
        v = L.lo - 0.2 * span + rng.uniform(size=(n, span.size)) * 1.4 * span
        return ControlTrack(np.arange(n, dtype=np.int64) * step, v.astype(np.float32), CONTROL_NAMES)

    return track(200, 50), track(120, 20)


def _frames(utt_end: int, rng) -> list:
    """Seeded frames: speaking (from before the utterance's start to past its end), then the fade
    (its start, middle, last moments and past it), then idle."""
    t0 = 731.0
    out = [[t0 + ut, ut, None] for ut in np.concatenate([[-5.0, 0.0, utt_end], rng.uniform(0, utt_end, 60)])]
    for since in np.concatenate([[0.0, 1e-3, FADE_MS / 2, FADE_MS - 1e-3, FADE_MS, FADE_MS + 50],
                                 rng.uniform(0, FADE_MS, 30)]):
        out.append([t0 + utt_end + since, None, since])
    out += [[t, None, None] for t in rng.uniform(0, 9000, 20)]
    return [[float(t), None if ut is None else float(ut), None if s is None else float(s)] for t, ut, s in out]


def _python(idle: ControlTrack, utt: ControlTrack, frames) -> np.ndarray:
    """KioskSession.tick's side: the same frames through facemap.speech.layers."""
    L = ControlLayers.kiosk()
    fade = fade_offsets(utt.sample(float(utt.end)), L)
    rows = []
    for t, ut, since in frames:
        u = None if ut is None else utt.sample(max(0.0, ut))
        w = 0.0 if since is None else fade_weight(since, FADE_MS)
        rows.append(compose_controls(idle.sample(t), L, utterance=u, fade=None if since is None else fade, fade_w=w))
    return np.stack(rows)


def _browser(browser, idle: ControlTrack, utt: ControlTrack, frames, source: str) -> np.ndarray:
    L = ControlLayers.kiosk()
    # The host streams an utterance's mouth and body columns only (web/stream.py): so here too.
    cols = [CONTROL_NAMES[i] for i in np.concatenate([L.mouth, L.body])]
    u = dict(_payload(utt, cols), end=int(utt.end))
    browser.get("about:blank")
    got = browser.execute_script(source + ";\n" + HARNESS, _payload(idle), u, list(CONTROL_NAMES),
                                 L.neutral.tolist(), L.lo.tolist(), L.hi.tolist(),
                                 [[CONTROL_NAMES[i] for i in L.mouth], [CONTROL_NAMES[i] for i in L.body]],
                                 frames, FADE_MS)
    return np.asarray(got, np.float32)


@pytest.fixture(scope="module")
def js():
    return asset_text("player.js")


@pytest.mark.parametrize("tracks", [_real_tracks, _random_tracks], ids=["kiosk", "past-the-ranges"])
def test_page_composes_the_frame_as_the_session_does(browser, js, tracks):
    idle, utt = tracks()
    frames = _frames(int(utt.end), np.random.default_rng(4))
    want = _python(idle, utt, frames)
    got = _browser(browser, idle, utt, frames, js)
    assert got.shape == want.shape
    err = np.abs(got - want).max(axis=1)
    worst = int(err.argmax())
    assert err.max() <= TOL, f"frame {frames[worst]}: JS {got[worst]} vs Python {want[worst]}"
    # the frames exercise what they are meant to: the fade, and (past the ranges) both bounds
    L = ControlLayers.kiosk()
    fading = [i for i, f in enumerate(frames) if f[2] is not None and 0 < f[2] < FADE_MS]
    idle_now = np.stack([idle.sample(frames[i][0]) for i in fading])
    assert np.abs(want[fading][:, L.body] - idle_now[:, L.body]).max() > 1e-3
    if tracks is _random_tracks:
        assert (want == L.lo).any(axis=0).sum() > 10 and (want == L.hi).any(axis=0).sum() > 10


@pytest.mark.parametrize("wrong, right", [
    ("out[m] = utterance[m];", "out[m] = f(out[m] + utterance[m]);"),  # mouth added, not replaced
    ("out[j] = f(out[j] + f(utterance[j] - L.neutral[j]))", "out[j] = f(utterance[j] - L.neutral[j])"),  # body replaced
    ("return 1 - (0.5 - 0.5 * Math.cos(Math.PI * x));", "return 1 - x;"),  # a linear fade
    ("out[k] = f(Math.min(L.hi[k], Math.max(L.lo[k], out[k])));", "out[k] = f(out[k]);"),  # no clip
])
def test_the_comparison_catches_a_wrong_composition(browser, js, wrong, right):
    """The same check on a player.js with one rule changed must fail."""
    assert js.count(wrong) == 1, wrong
    idle, utt = _random_tracks()
    frames = _frames(int(utt.end), np.random.default_rng(4))
    got = _browser(browser, idle, utt, frames, js.replace(wrong, right))
    assert np.abs(got - _python(idle, utt, frames)).max() > 1e-3
