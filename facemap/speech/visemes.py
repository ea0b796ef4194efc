"""Visemes: the mouth postures speech is drawn with, as parametric control poses.

A viseme is what a group of phonemes looks like.  Each ``Viseme`` has a
``VisemePose``: a target for the six mouth controls of ``facemap.rig.control``
(``MOUTH_CONTROLS``) plus the Cohen-Massaro dominance parameters that say how
strongly, and how far in time, the segment imposes that target on its
neighbours (see ``facemap.speech.coarticulation``).  The dominance values
carry the phonetics: a bilabial owns ``lip_close`` (the lips *must* meet for
P, B, M whatever the vowels around do), rounding consonants own
``lip_round`` and reach far ahead (anticipatory rounding), while tongue
consonants (T, D, K, G) barely care about the lips or jaw and so take the
posture of the vowels next to them.

References
----------
.. [1] M. M. Cohen and D. W. Massaro, "Modeling coarticulation in synthetic
   visual speech", in *Models and Techniques in Computer Animation*,
   N. M. Thalmann and D. Thalmann, eds., Springer, 1993, pp. 139-156.
.. [2] Rhubarb Lip Sync, README "Mouth shapes" (the shape-to-viseme map),
   https://github.com/DanielSWolf/rhubarb-lip-sync
"""

from __future__ import annotations

import enum
from dataclasses import dataclass
from types import MappingProxyType
from typing import ClassVar, Mapping

import numpy as np

from facemap.rig.control import CONTROL_NAMES, controls

from .phonemes import Phoneme
from .shapes import MouthShape, ShapeTimeline, split_diphthong
from .timeline import PhonemeTimeline, Timed, Timeline

__all__ = [
    "MOUTH_CONTROLS",
    "MOUTH_INDEX",
    "Viseme",
    "VisemePose",
    "VISEME_POSES",
    "PHONEME_VISEMES",
    "SHAPE_VISEMES",
    "VisemeTimeline",
    "to_visemes",
]

#: The controls a viseme sets, in this order in every (…, 6) array here.
MOUTH_CONTROLS: tuple[str, ...] = (
    "jaw_open",
    "lip_width",
    "lip_round",
    "upper_lip_raise",
    "lower_lip_drop",
    "lip_close",
)
#: Index of each mouth control in the full control vector.
MOUTH_INDEX = np.array([CONTROL_NAMES.index(n) for n in MOUTH_CONTROLS], dtype=np.intp)


class Viseme(enum.Enum):
    """Mouth postures (20).  Comments: the phonemes shown with it, and why."""

    REST = "rest"  # SIL, SP: lips together and relaxed, jaw up
    MBP = "MBP"  # P B M: lips pressed shut
    FV = "FV"  # F V: lower lip against the upper teeth, upper lip lifted
    TH = "TH"  # TH DH: tongue tip between the teeth, teeth showing
    L = "L"  # L: tongue tip up behind the teeth, mouth fairly open
    TD = "TD"  # T D N: tongue on the ridge, jaw nearly closed, lips neutral
    SZ = "SZ"  # S Z: teeth together, lips slightly spread and parted
    SH = "SH"  # SH ZH CH JH: lips pushed out and squared, teeth close
    KG = "KG"  # K G NG HH: back of the tongue; the lips follow the vowels
    R = "R"  # R: slight rounding, lips a little forward
    W = "W"  # W: tight rounding, small opening
    EE = "EE"  # IY Y: lips spread wide, jaw nearly closed
    IH = "IH"  # IH: spread, a little more open than EE
    EH = "EH"  # EH, EY's start: mid-open, spread
    AE = "AE"  # AE: open and wide
    AA = "AA"  # AA, AY/AW starts: jaw wide open
    AH = "AH"  # AH: mid-open, relaxed lips
    O = "O"  # AO, OW/OY starts: open and rounded
    OO = "OO"  # UW UH, OW/AW ends: rounded, small opening
    ER = "ER"  # ER: slightly rounded, mid-open


@dataclass(frozen=True, eq=False)
class VisemePose:
    """A viseme's target posture and its Cohen-Massaro dominance parameters.

    Attributes
    ----------
    target : ndarray of shape (6,), float32
        Value of each ``MOUTH_CONTROLS`` control at the viseme, in the units
        of ``facemap.rig.control`` (0-1, lip_width -1..1).
    dominance : ndarray of shape (6,), float32
        Cohen-Massaro magnitude alpha (> 0) per control: how strongly the
        segment pulls that control to its target relative to its neighbours.
    rate_before, rate_after : ndarray of shape (6,), float32
        Decay rates theta (1/s, > 0) of the dominance before (anticipatory)
        and after (carry-over) the segment.  Higher is more local.
    """

    target: np.ndarray
    dominance: np.ndarray
    rate_before: np.ndarray
    rate_after: np.ndarray

    def __post_init__(self) -> None:
        for name in ("target", "dominance", "rate_before", "rate_after"):
            a = np.broadcast_to(np.asarray(getattr(self, name), dtype=np.float32), (6,)).copy()
            if not np.all(np.isfinite(a)):
                raise ValueError(f"{name} must be finite, got {a}")
            if name != "target" and np.any(a <= 0):
                raise ValueError(f"{name} must be positive, got {a}")
            a.setflags(write=False)
            object.__setattr__(self, name, a)
        full = controls(dict(zip(MOUTH_CONTROLS, self.target.tolist())))
        if not np.allclose(full[MOUTH_INDEX], self.target):
            raise ValueError(f"target {self.target} is outside the controls' ranges")

    def control_vector(self) -> np.ndarray:
        """The pose as a full control vector, shape (C,), float32."""
        return controls(dict(zip(MOUTH_CONTROLS, self.target.tolist())))


def _pose(target, dominance, before, after=None) -> VisemePose:
    return VisemePose(np.array(target), np.array(dominance), np.array(before), np.array(before if after is None else after))


# Targets: jaw_open, lip_width, lip_round, upper_lip_raise, lower_lip_drop, lip_close.
# Dominance alpha per control in the same order.  Rates theta in 1/s.
#
# Why these numbers: vowels own the jaw (alpha 2) and lip shape (1-1.5);
# consonants without a lip gesture have small alphas (0.2-0.4) so they
# inherit the vowels' posture (coarticulation, [1] sec. 3).  MBP's lip_close
# alpha of 30 with a fast decay (150/s) makes it win at its centre by far
# (lip_close >= 0.95 even between open vowels) while fading within ~30 ms.
_V = Viseme
# Rounded segments announce themselves early: lip rounding and narrowing
# start up to a few consonants before the rounded vowel (anticipatory
# coarticulation, the case Cohen & Massaro built the model around), so for
# those two controls the decay before the segment is slow.
_ROUND_AHEAD = [30.0, 15.0, 15.0, 30.0, 30.0, 30.0]
VISEME_POSES: Mapping[Viseme, VisemePose] = MappingProxyType(
    {
        _V.REST: _pose([0.0, 0.0, 0.0, 0.0, 0.0, 0.0], [0.6, 0.6, 0.6, 0.6, 0.6, 0.3], 40.0),
        _V.MBP: _pose([0.04, 0.0, 0.0, 0.0, 0.0, 1.0], [0.5, 0.4, 0.4, 3.0, 3.0, 30.0], 150.0),
        _V.FV: _pose([0.1, 0.1, 0.0, 0.45, 0.0, 0.0], [0.8, 0.5, 0.5, 3.0, 3.0, 1.0], 90.0),
        _V.TH: _pose([0.18, 0.1, 0.0, 0.25, 0.25, 0.0], [0.8, 0.3, 0.3, 1.5, 1.5, 1.0], 80.0),
        _V.L: _pose([0.32, 0.05, 0.0, 0.1, 0.12, 0.0], [0.6, 0.3, 0.3, 0.5, 0.5, 1.0], 60.0),
        _V.TD: _pose([0.15, 0.1, 0.0, 0.1, 0.1, 0.0], [0.3, 0.2, 0.2, 0.3, 0.3, 1.0], 60.0),
        _V.SZ: _pose([0.06, 0.3, 0.0, 0.3, 0.25, 0.0], [1.0, 0.5, 0.3, 1.0, 1.0, 1.0], 70.0),
        _V.SH: _pose([0.1, -0.35, 0.6, 0.35, 0.3, 0.0], [0.8, 1.5, 1.5, 1.0, 1.0, 1.0], 50.0, 60.0),
        _V.KG: _pose([0.22, 0.05, 0.0, 0.05, 0.05, 0.0], [0.25, 0.15, 0.15, 0.2, 0.2, 1.0], 60.0),
        _V.R: _pose([0.15, -0.2, 0.4, 0.15, 0.05, 0.0], [0.4, 0.8, 0.8, 0.4, 0.4, 1.0], 50.0),
        _V.W: _pose([0.08, -0.7, 0.9, 0.0, 0.0, 0.0], [0.6, 2.0, 2.0, 0.5, 0.5, 1.0], _ROUND_AHEAD, 60.0),
        _V.EE: _pose([0.14, 0.75, 0.0, 0.2, 0.2, 0.0], [2.0, 1.5, 1.0, 0.5, 0.5, 1.0], 40.0),
        _V.IH: _pose([0.25, 0.5, 0.0, 0.15, 0.15, 0.0], [2.0, 1.0, 1.0, 0.5, 0.5, 1.0], 40.0),
        _V.EH: _pose([0.45, 0.45, 0.0, 0.15, 0.2, 0.0], [2.0, 1.0, 1.0, 0.5, 0.5, 1.0], 40.0),
        _V.AE: _pose([0.6, 0.5, 0.0, 0.15, 0.25, 0.0], [2.0, 1.0, 1.0, 0.5, 0.5, 1.0], 40.0),
        _V.AA: _pose([0.8, 0.15, 0.0, 0.1, 0.2, 0.0], [2.0, 1.0, 1.0, 0.5, 0.5, 1.0], 40.0),
        _V.AH: _pose([0.5, 0.1, 0.0, 0.1, 0.15, 0.0], [1.5, 0.8, 0.8, 0.5, 0.5, 1.0], 45.0),
        _V.O: _pose([0.5, -0.4, 0.6, 0.1, 0.1, 0.0], [2.0, 1.5, 1.5, 0.5, 0.5, 1.0], _ROUND_AHEAD, 40.0),
        _V.OO: _pose([0.15, -0.6, 0.9, 0.05, 0.0, 0.0], [1.5, 1.5, 1.5, 0.5, 0.5, 1.0], _ROUND_AHEAD, 40.0),
        _V.ER: _pose([0.3, -0.15, 0.35, 0.15, 0.1, 0.0], [1.5, 1.0, 1.0, 0.5, 0.5, 1.0], 40.0),
    }
)

_P = Phoneme
#: Phoneme -> its viseme(s); diphthongs have two (first 60 %, then second).
PHONEME_VISEMES: Mapping[Phoneme, tuple[Viseme, ...]] = MappingProxyType(
    {
        _P.SIL: (_V.REST,), _P.SP: (_V.REST,),
        _P.P: (_V.MBP,), _P.B: (_V.MBP,), _P.M: (_V.MBP,),
        _P.F: (_V.FV,), _P.V: (_V.FV,),
        _P.TH: (_V.TH,), _P.DH: (_V.TH,),
        _P.L: (_V.L,),
        _P.T: (_V.TD,), _P.D: (_V.TD,), _P.N: (_V.TD,),
        _P.S: (_V.SZ,), _P.Z: (_V.SZ,),
        _P.SH: (_V.SH,), _P.ZH: (_V.SH,), _P.CH: (_V.SH,), _P.JH: (_V.SH,),
        _P.K: (_V.KG,), _P.G: (_V.KG,), _P.NG: (_V.KG,), _P.HH: (_V.KG,),
        _P.R: (_V.R,), _P.W: (_V.W,), _P.Y: (_V.EE,),
        _P.IY: (_V.EE,), _P.IH: (_V.IH,), _P.EH: (_V.EH,), _P.AE: (_V.AE,),
        _P.AA: (_V.AA,), _P.AH: (_V.AH,), _P.AO: (_V.O,), _P.UH: (_V.OO,),
        _P.UW: (_V.OO,), _P.ER: (_V.ER,),
        _P.EY: (_V.EH, _V.EE), _P.AY: (_V.AA, _V.EE), _P.AW: (_V.AA, _V.OO),
        _P.OW: (_V.O, _V.OO), _P.OY: (_V.O, _V.EE),
    }
)

_S = MouthShape
#: Rhubarb shape -> viseme, following the shape descriptions of [2].
SHAPE_VISEMES: Mapping[MouthShape, Viseme] = MappingProxyType(
    {
        _S.A: _V.MBP,  # closed, pressed
        _S.B: _V.SZ,  # slightly open, clenched teeth
        _S.C: _V.EH,  # open
        _S.D: _V.AA,  # wide open
        _S.E: _V.ER,  # slightly rounded, no wider than C
        _S.F: _V.OO,  # puckered
        _S.G: _V.FV,  # teeth on lower lip
        _S.H: _V.L,  # tongue up, between C and D
        _S.X: _V.REST,  # idle
    }
)


@dataclass(frozen=True)
class VisemeTimeline(Timeline[Viseme]):
    """A timeline of ``Viseme`` values, the input of coarticulation."""

    value_type: ClassVar[type] = Viseme


def to_visemes(timeline: Timeline, *, end: int | None = None) -> VisemeTimeline:
    """Turn a phoneme or mouth-shape timeline into a gap-free viseme timeline.

    Diphthongs become two visemes (60 % / 40 %, as Rhubarb times them); gaps,
    and the span from 0 to the first item, become ``REST``; neighbours with
    the same viseme are *not* merged, because each segment is one
    articulatory gesture with its own dominance peak.

    Parameters
    ----------
    timeline : PhonemeTimeline, ShapeTimeline or VisemeTimeline
    end : int, optional
        Fill with ``REST`` up to here (milliseconds).

    Returns
    -------
    VisemeTimeline
    """
    rows: list[Timed[Viseme]] = []
    if isinstance(timeline, VisemeTimeline):
        rows = list(timeline)
    elif isinstance(timeline, ShapeTimeline):
        rows = [Timed(it.start, it.end, SHAPE_VISEMES[it.value]) for it in timeline]
    elif isinstance(timeline, PhonemeTimeline):
        for it in timeline:
            vis = PHONEME_VISEMES[it.value]
            if len(vis) == 1:
                rows.append(Timed(it.start, it.end, vis[0]))
            else:
                cut = split_diphthong(it.start, it.end)
                if cut > it.start:
                    rows.append(Timed(it.start, cut, vis[0]))
                if it.end > cut:
                    rows.append(Timed(cut, it.end, vis[1]))
    else:
        raise TypeError(
            "to_visemes needs a PhonemeTimeline, ShapeTimeline or VisemeTimeline, "
            f"got {type(timeline).__name__}"
        )
    return VisemeTimeline(tuple(rows)).filled(Viseme.REST, start=0, end=end)
