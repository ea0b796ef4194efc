"""``facemap export-web``: a folder that plays the talking face in any browser, offline.

The folder holds ``index.html`` and four scripts loaded by ``<script src>``
(Chromium refuses ``fetch`` of local files, so a page opened from
``file://`` can read nothing else): ``player.js`` (package data),
``shaders.js`` (generated from ``shaders/``), ``face.js`` (the photo, the
mesh, the rig's fields: :mod:`facemap.web.bundle`) and ``clip.js`` (the
control track and the sound, base64, decoded with Web Audio).

The track is the one ``facemap speak`` renders (``facemap.speech.rest.rest_ends``:
rest at both ends, blinks, idle motion), sampled at the video's frame times;
the page interpolates it at its audio clock, so at a frame time it shows the
video's frame.

The folder is written beside its destination and renamed into place: a
failed export leaves nothing, and a reader never sees half a folder.
"""

from __future__ import annotations

import base64
import json
import os
import shutil
import tempfile
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from ..files import OutputError, check_output, file_mode
from .bundle import audio_payload, face_bundle, resolve_controls, track_payload
from .shaders_es import shaders_js

__all__ = ["WebExport", "export_web", "clip_payload", "page_html", "asset_text", "EXPORT_FILES"]

#: The files of an exported folder.
EXPORT_FILES = ("index.html", "player.js", "shaders.js", "face.js", "clip.js")
_DATA_MARK = "<!--FACEMAP_DATA-->"


def asset_text(name: str) -> str:
    """A static file of the player (``index.html``, ``player.js``, ``operator.html``) from the package."""
    return resources.files("facemap.web").joinpath(name).read_text(encoding="utf-8")


def page_html(scripts: tuple[str, ...] = ()) -> str:
    """``index.html`` with ``<script src>`` tags for ``scripts`` (an export's data files) in place of its mark."""
    html = asset_text("index.html")
    tags = "\n".join(f'<script src="{s}"></script>' for s in scripts)
    return html.replace(_DATA_MARK, tags)


def _wav_bytes(n_samples: int) -> int:
    return 44 + 2 * int(n_samples)  # the size of the speech as a 16-bit mono WAV file


@dataclass(frozen=True)
class WebExport:
    """What ``export_web`` wrote.

    Attributes
    ----------
    path : Path
        The folder.
    files : dict of str to int
        File name -> size in bytes.
    photo_bytes : int
        The photo file's size (the reference of :attr:`ratio`).
    audio_bytes : int
        The speech's size as a 16-bit mono WAV (0 without sound).
    duration_ms : float
    """

    path: Path
    files: dict
    photo_bytes: int
    audio_bytes: int
    duration_ms: float

    @property
    def total_bytes(self) -> int:
        return int(sum(self.files.values()))

    @property
    def ratio(self) -> float:
        """Folder size over photo + audio."""
        return self.total_bytes / max(1, self.photo_bytes + self.audio_bytes)


def clip_payload(rested, audio: np.ndarray | None, sample_rate: int | None, rig) -> dict:
    """The clip for the page: ``rested`` (``facemap.speech.rest.RestedTrack``) at its frame times,
    resolved for ``rig`` as ``facemap.video.render_video`` poses them (all frames as one batch),
    its length and the (already padded) sound as base64 FLAC or WAV."""
    t = rested.frame_times
    values = resolve_controls(rig, rested.track.sample(t))
    clip = {"track": track_payload(t, values, rested.track.names), "duration_ms": float(rested.duration_ms),
            "fps": float(rested.fps), "lead_in_ms": int(rested.lead_in), "audio": None}
    if audio is not None:
        mime, data = audio_payload(audio, int(sample_rate))
        clip["audio"] = {"mime": mime, "base64": base64.b64encode(data).decode("ascii"),
                         "sample_rate": int(sample_rate), "samples": int(np.asarray(audio).size)}
    return clip


def _script(var: str, obj) -> str:
    return f"window.{var} = " + json.dumps(obj, separators=(",", ":")) + ";\n"


def export_web(path: str | os.PathLike, photo_bgr: np.ndarray, fit, rested, *, audio: np.ndarray | None = None,
               sample_rate: int | None = None, size: tuple[int, int] | None = None,
               photo_source: bytes | None = None, speech_samples: int | None = None,
               mkdir: bool = False, progress=None) -> WebExport:
    """Write the player folder for one clip.

    Parameters
    ----------
    path : path-like
        The folder to write; an existing one is replaced only if it holds an
        earlier export's files and nothing else.
    photo_bgr : ndarray of shape (H, W, 3), uint8
    fit : facemap.store.fitfile.Fit
        Fitted to the photo, surround tiled.
    rested : facemap.speech.rest.RestedTrack
        The clip's controls (``rest_ends``).
    audio, sample_rate : optional
        Mono int16 sound, already delayed by the lead-in (``pad_audio``).
    size : (width, height), optional
        The page's canvas size in pixels (default: the photo's, fitted in 1280 x 720).
    photo_source : bytes, optional
        The photo file, embedded as it is when it decodes to ``photo_bgr``.
    speech_samples : int, optional
        Length of the speech as given (before the lead-in), for the size report.
    progress : callable, optional
        ``progress(done, total)`` after each of the export's steps (the rig, the face's bundle, the
        clip, each file written).

    Raises
    ------
    OutputError
        The folder's parent is missing (without ``mkdir``), or it exists and
        holds other files.
    ValueError
        The face cannot be drawn or posed by the page.
    """
    from ..video import output_size

    out = check_output(path, mkdir=mkdir, directory=True)
    if out.exists():
        extra = sorted(p.name for p in out.iterdir() if p.name not in EXPORT_FILES)
        if extra:
            raise OutputError(f"{out}: exists and holds other files ({', '.join(extra[:3])}); "
                              "give a new folder or an earlier export's")
    w, h = output_size(fit, size, limit=(1280, 720)) if size is None else size
    from ..rig import Rig

    steps = 3 + len(EXPORT_FILES)
    tell = progress if progress is not None else (lambda done, total: None)
    rig = Rig(fit.wireframe)
    tell(1, steps)
    bundle = face_bundle(photo_bgr, fit.wireframe, rig=rig, photo_source=photo_source)
    tell(2, steps)
    clip = clip_payload(rested, audio, sample_rate, rig)
    tell(3, steps)
    contents = {
        "index.html": page_html(("face.js", "clip.js")),
        "player.js": asset_text("player.js"),
        "shaders.js": shaders_js(),
        "face.js": _script("FACEMAP_FACE", bundle.data) + f'window.FACEMAP_SIZE = "{int(w)}x{int(h)}";\n',
        "clip.js": _script("FACEMAP_CLIP", clip),
    }
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}-", dir=out.parent))
    try:
        mode = file_mode()
        os.chmod(tmp, mode | ((mode & 0o444) >> 2))  # a folder's usual mode: searchable where readable
        sizes = {}
        for name, text in contents.items():
            data = text.encode("utf-8")
            (tmp / name).write_bytes(data)
            os.chmod(tmp / name, file_mode())
            sizes[name] = len(data)
            tell(3 + len(sizes), steps)
        if out.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{out.name}-old-", dir=out.parent))
            os.replace(out, old / out.name)
            os.replace(tmp, out)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    n_speech = speech_samples if speech_samples is not None else (0 if audio is None else np.asarray(audio).size)
    return WebExport(path=out, files=sizes, photo_bytes=len(photo_source) if photo_source else bundle.photo_bytes,
                     audio_bytes=_wav_bytes(n_speech) if audio is not None else 0,
                     duration_ms=float(rested.duration_ms))
