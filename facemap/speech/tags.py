"""Inline tags in what the face says: ``[smile] Welcome! [neutral] The exit is on your left. [look left]``.

A tag is a word (or two) in square brackets anywhere in the text.  Tags are
taken out of the spoken text (espeak-ng never says them) and timed exactly
where they stand in the speech: the text goes to espeak-ng as SSML with a
``<mark name="..."/>`` at each tag (the words between are XML-escaped), and
each tag takes the time of its mark event's sample.  Each tag becomes
expression events (``facemap.speech.expression``): a control ramps from where
it is to the tag's value over the ramp time (``--expression-ramp``) and holds
there until another tag changes it; the video's rest ends (and the kiosk, at
the end of an utterance) ramp everything back to neutral.

Tags (case and spacing do not matter; an optional intensity 0-1 follows the
name, ``[smile 0.5]``, default 1):

=============================================  ===================================
``[smile]`` ``[happy]``                        ``smile``
``[sad]``                                      ``sad``
``[surprise]`` ``[surprised]``                 ``surprise``
``[anger]`` ``[angry]``                        ``anger``
``[disgust]`` ``[disgusted]``                  ``disgust``
``[brow_raise]`` ``[raise brows]`` ``[brows up]``  ``brow_raise``
``[frown]`` ``[brow_frown]``                   ``brow_frown``
``[neutral]``                                  every expression (and the gaze) back to 0
``[look left|right|up|down]`` (``[look left 0.5]``)  gaze toward that side
``[look center]`` ``[look at me]``             gaze straight out (at the viewer)
=============================================  ===================================

The five emotions (smile, sad, surprise, anger, disgust) exclude each other:
one ends the others.  The brow tags combine with them.  Directions are the
viewer's: ``[look left]`` turns the irises toward the image's left
(``gaze_x < 0``), which is the face's own right; ``[look down]`` is
``gaze_y > 0``.  A literal ``[`` is written ``[[``; an unknown tag is an error
naming it (``TagError``), so a typo is never spoken; empty brackets ``[]``
are text.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from xml.sax.saxutils import escape

from .errors import SpeechError, TextError

__all__ = ["TagError", "Tag", "TaggedText", "parse_tags", "has_tags", "TAG_NAMES", "EMOTIONS",
           "EXPRESSION_CONTROLS", "LOOK_AMOUNT"]


class TagError(SpeechError):
    """An inline tag is unknown or malformed (the message names it)."""


#: The controls tags (and expression tracks) may set.
EXPRESSION_CONTROLS: tuple[str, ...] = ("smile", "sad", "surprise", "anger", "disgust", "brow_raise", "brow_frown",
                                        "gaze_x", "gaze_y")
#: Expressions that end each other.
EMOTIONS: tuple[str, ...] = ("smile", "sad", "surprise", "anger", "disgust")
#: How far ``[look left]`` etc. turn the eyes, in gaze units (1 = the end of their travel).
LOOK_AMOUNT = 0.6

_NAMES: dict[str, str] = {
    "smile": "smile", "happy": "smile",
    "sad": "sad",
    "surprise": "surprise", "surprised": "surprise",
    "anger": "anger", "angry": "anger",
    "disgust": "disgust", "disgusted": "disgust",
    "brow_raise": "brow_raise", "raise brows": "brow_raise", "brows up": "brow_raise", "raise_brows": "brow_raise",
    "frown": "brow_frown", "brow_frown": "brow_frown",
}
_LOOK: dict[str, tuple[float, float]] = {
    "left": (-1.0, 0.0), "right": (1.0, 0.0), "up": (0.0, -1.0), "down": (0.0, 1.0),
    "center": (0.0, 0.0), "centre": (0.0, 0.0), "at me": (0.0, 0.0), "ahead": (0.0, 0.0),
}
#: Every tag name accepted (for messages and documentation).
TAG_NAMES: tuple[str, ...] = tuple(sorted(_NAMES)) + ("neutral",) + tuple(f"look {k}" for k in _LOOK)
_NUM = re.compile(r"^(?:\d+(?:\.\d*)?|\.\d+)$")


@dataclass(frozen=True)
class Tag:
    """One inline tag.

    Attributes
    ----------
    text : str
        The tag as written, brackets included (for messages).
    position : int
        Character index in the spoken text (``TaggedText.spoken``) where it stands.
    settings : tuple of (str, float)
        The controls it sets and their values, in the order applied.
    """

    text: str
    position: int
    settings: tuple[tuple[str, float], ...]


@dataclass(frozen=True)
class TaggedText:
    """A text with its tags taken out.

    Attributes
    ----------
    spoken : str
        What espeak-ng says: the text without the tags (``[[`` as ``[``).
    tags : tuple of Tag
        In text order.
    """

    spoken: str
    tags: tuple[Tag, ...]

    def ssml(self) -> str:
        """The spoken text as SSML: XML-escaped, ``<mark name="tK"/>`` where tag ``K`` stands.

        >>> parse_tags("[smile] a < b").ssml()
        '<speak><mark name="t0"/> a &lt; b</speak>'
        """
        return self.ssml_marks()[0]

    def ssml_marks(self) -> tuple[str, tuple[int, ...]]:
        """``ssml()`` and, for each tag, the character index in it just after its mark element.

        espeak-ng numbers characters from 1 in its word events
        (``text_position``), so a word whose position is above a mark's
        index comes after that mark.
        """
        out, pos, length = ["<speak>"], 0, len("<speak>")
        ends = []
        for k, tag in enumerate(self.tags):
            seg = escape(self.spoken[pos:tag.position])
            mark = f'<mark name="t{k}"/>'
            out += [seg, mark]
            length += len(seg) + len(mark)
            ends.append(length)
            pos = tag.position
        out += [escape(self.spoken[pos:]), "</speak>"]
        return "".join(out), tuple(ends)


def has_tags(text: str) -> bool:
    """Whether ``text`` holds a tag or a ``[[`` escape (a cheap test; ``parse_tags`` checks them)."""
    return isinstance(text, str) and "[" in text


def _settings(body: str, written: str) -> tuple[tuple[str, float], ...]:
    words = body.lower().replace("_", " ").split()
    if not words:
        raise TagError(f"empty tag {written}; known tags: {', '.join(TAG_NAMES)} (write [[ for a literal [)")
    amount = 1.0
    if len(words) > 1 and _NUM.match(words[-1]):
        amount = float(words[-1])
        words = words[:-1]
        if not 0.0 <= amount <= 1.0:
            raise TagError(f"tag {written}: intensity must be 0-1, got {amount:g}")
    elif len(words) > 1 and re.match(r"^[-+.\d]", words[-1]):
        raise TagError(f"tag {written}: intensity must be a number 0-1, got {words[-1]!r}")
    name = " ".join(words)
    if name == "neutral":
        return tuple((c, 0.0) for c in EXPRESSION_CONTROLS)
    if words[0] == "look":
        where = " ".join(words[1:])
        if where not in _LOOK:
            raise TagError(f"unknown tag {written}: look where? expected one of "
                           f"{', '.join('look ' + k for k in _LOOK)}")
        dx, dy = _LOOK[where]
        a = LOOK_AMOUNT * amount
        return (("gaze_x", dx * a + 0.0), ("gaze_y", dy * a + 0.0))
    key = name.replace(" ", "_") if name.replace(" ", "_") in _NAMES else name
    control = _NAMES.get(key)
    if control is None:
        raise TagError(f"unknown tag {written}; known tags: {', '.join(TAG_NAMES)} (write [[ for a literal [)")
    if control in EMOTIONS:
        return tuple((c, 0.0) for c in EMOTIONS if c != control) + ((control, amount),)
    return ((control, amount),)


def parse_tags(text: str) -> TaggedText:
    """Take the tags out of ``text``.

    Parameters
    ----------
    text : str
        What to say, with tags (module docstring).

    Returns
    -------
    TaggedText
        The spoken text and the tags with their positions in it.  Runs of
        spaces left where a tag stood are kept (espeak-ng ignores them), so
        each position is exact.

    Raises
    ------
    TagError
        An unknown tag, a bad intensity, or a ``[`` without its ``]``; the
        message names the tag.

    Examples
    --------
    >>> t = parse_tags("[smile 0.5] Hi [[sic]. [look left]")
    >>> t.spoken, [tag.position for tag in t.tags]
    (' Hi [sic]. ', [0, 11])
    >>> t.tags[0].settings[-1]
    ('smile', 0.5)
    """
    if not isinstance(text, str):
        raise TextError(f"text must be a str, got {type(text).__name__}")
    out: list[str] = []
    tags: list[Tag] = []
    i, n, length = 0, len(text), 0
    while i < n:
        j = text.find("[", i)
        if j < 0:
            out.append(text[i:])
            break
        out.append(text[i:j])
        length += j - i
        if text.startswith("[[", j):
            out.append("[")
            length += 1
            i = j + 2
            continue
        k = text.find("]", j + 1)
        nxt = text.find("[", j + 1)
        if k < 0 or (0 <= nxt < k):
            shown = text[j:j + 20] + ("..." if len(text) > j + 20 else "")
            raise TagError(f"tag {shown!r} has no closing ]; write [[ for a literal [")
        written = text[j:k + 1]
        if not written[1:-1].strip():  # "[]" names nothing: it is text, not a tag
            out.append(written)
            length += len(written)
        else:
            tags.append(Tag(written, length, _settings(text[j + 1:k], written)))
        i = k + 1
    return TaggedText("".join(out), tuple(tags))
