"""Audio in and out: reading files, resampling, dither, and the ``Speech`` result.

WAV files are read with the standard library's ``wave`` (PCM) or, for float
and WAVE_FORMAT_EXTENSIBLE files it does not take, ``scipy.io.wavfile``;
every other format (MP3, OGG, FLAC, M4A ...) goes through the ffmpeg binary
that ``imageio-ffmpeg`` ships, decoded to 16-bit PCM WAV on a pipe.  All
samples come out as mono int16.
"""

from __future__ import annotations

import io
import os
import subprocess
import wave
from dataclasses import dataclass
from math import gcd
from pathlib import Path

import numpy as np

from .errors import AudioError
from .timeline import PhonemeTimeline, samples_to_ms

#: Longest recording read, seconds (a lip-sync of more is a job for several files).
MAX_AUDIO_SECONDS = 600
#: Sample rates accepted, Hz (telephone 8 kHz up to studio 384 kHz).
RATE_LIMITS = (4000, 384000)

__all__ = [
    "MAX_AUDIO_SECONDS",
    "RATE_LIMITS",
    "Speech",
    "read_audio",
    "write_wav",
    "to_mono_int16",
    "resample",
    "dither",
]


@dataclass(frozen=True, eq=False)
class Speech:
    """Audio with the phoneme timeline that goes with it.

    Attributes
    ----------
    audio : ndarray of shape (S,), int16
        Mono samples.
    sample_rate : int
        Samples per second.
    timeline : PhonemeTimeline
        Times in milliseconds from the first sample.
    """

    audio: np.ndarray
    sample_rate: int
    timeline: PhonemeTimeline

    def __post_init__(self) -> None:
        a = np.asarray(self.audio)
        if a.ndim != 1:
            raise ValueError(f"audio must have shape (S,), got {a.shape}")
        if a.dtype != np.int16:
            raise ValueError(f"audio must be int16, got {a.dtype}")
        if isinstance(self.sample_rate, bool) or int(self.sample_rate) != self.sample_rate or self.sample_rate <= 0:
            raise ValueError(f"sample_rate must be a positive integer, got {self.sample_rate!r}")
        if not isinstance(self.timeline, PhonemeTimeline):
            raise ValueError(f"timeline must be a PhonemeTimeline, got {type(self.timeline).__name__}")
        a = a.copy()
        a.setflags(write=False)
        object.__setattr__(self, "audio", a)
        object.__setattr__(self, "sample_rate", int(self.sample_rate))

    @property
    def duration(self) -> int:
        """Length of the audio, milliseconds (rounded)."""
        return samples_to_ms(self.audio.size, self.sample_rate)


def to_mono_int16(samples: np.ndarray) -> np.ndarray:
    """Mix (S,) or (S, channels) samples of any numeric dtype to mono int16.

    Integer input is rescaled from its full range, float input is taken as
    -1..1 (and clipped).
    """
    a = np.asarray(samples)
    if a.ndim == 2:
        a = a.astype(np.float64).mean(axis=1) if a.dtype.kind == "f" else _int_to_float(a).mean(axis=1)
        return _float_to_int16(a)
    if a.ndim != 1:
        raise ValueError(f"samples must have shape (S,) or (S, channels), got {a.shape}")
    if a.dtype == np.int16:
        return a.copy()
    if a.dtype.kind == "f":
        return _float_to_int16(a.astype(np.float64))
    return _float_to_int16(_int_to_float(a))


def _int_to_float(a: np.ndarray) -> np.ndarray:
    if a.dtype == np.uint8:  # 8-bit WAV is unsigned, centred on 128
        return (a.astype(np.float64) - 128.0) / 128.0
    if a.dtype.kind not in "iu":
        raise ValueError(f"unsupported sample type {a.dtype}")
    return a.astype(np.float64) / float(-np.iinfo(a.dtype).min if a.dtype.kind == "i" else np.iinfo(a.dtype).max)


def _float_to_int16(x: np.ndarray) -> np.ndarray:
    return np.clip(np.round(x * 32768.0), -32768, 32767).astype(np.int16)


def resample(samples: np.ndarray, rate_in: int, rate_out: int) -> np.ndarray:
    """Polyphase-resample mono int16 samples from ``rate_in`` to ``rate_out`` Hz.

    Returns
    -------
    ndarray of shape (S',), int16
        ``S' = ceil(S * rate_out / rate_in)``.
    """
    from scipy.signal import resample_poly

    a = np.asarray(samples, dtype=np.int16)
    if rate_in == rate_out:
        return a.copy()
    g = gcd(int(rate_in), int(rate_out))
    y = resample_poly(a.astype(np.float64), rate_out // g, rate_in // g)
    return np.clip(np.round(y), -32768, 32767).astype(np.int16)


def dither(samples: np.ndarray, *, seed: int = 0, level: float = 2.0) -> np.ndarray:
    """Add seeded Gaussian noise of ``level`` LSB RMS to int16 samples.

    Speech recognisers normalise each feature by its variance over the
    utterance; stretches of exact digital zeros have none and make the
    features (log energies) blow up, so a trace of noise is added first.
    """
    a = np.asarray(samples, dtype=np.int16)
    rng = np.random.default_rng(seed)
    y = a.astype(np.float64) + rng.normal(0.0, level, size=a.size)
    return np.clip(np.round(y), -32768, 32767).astype(np.int16)


def read_audio(path: str | os.PathLike) -> tuple[np.ndarray, int]:
    """Read an audio file as mono int16.

    Parameters
    ----------
    path : str or path-like
        A WAV file, or anything ffmpeg decodes.

    Returns
    -------
    samples : ndarray of shape (S,), int16
    sample_rate : int

    Raises
    ------
    AudioError
        If the file is missing, not audio, corrupt, or holds no samples; the
        message names the file.
    """
    p = Path(path)
    if not p.is_file():
        raise AudioError(f"{p}: no such audio file" if not p.is_dir() else f"{p}: is a directory, not an audio file")
    try:
        with open(p, "rb") as f:
            head = f.read(64)
    except OSError as e:
        raise AudioError(f"{p}: cannot read the audio file ({e.strerror or e})") from None
    if not head:
        raise AudioError(f"{p}: the file is empty")
    # By content, not by name: a RIFF WAVE is read here, anything else (MP3, FLAC, OGG, M4A ... with
    # whatever extension) goes through ffmpeg.
    if head[:4] in (b"RIFF", b"RIFX", b"RF64") and head[8:12] == b"WAVE":
        _check_wav_header(p)
        samples, rate = _read_wav(p)
    else:
        samples, rate = _read_ffmpeg(p, head)
    if samples.size == 0:
        raise AudioError(f"{p}: the file holds no audio samples")
    _check_length(p, samples.size, rate)
    return samples, rate


def _check_length(p: Path, n: int, rate: int) -> None:
    if not RATE_LIMITS[0] <= rate <= RATE_LIMITS[1]:
        raise AudioError(f"{p}: sample rate {rate} Hz is out of range ({RATE_LIMITS[0]}-{RATE_LIMITS[1]} Hz)")
    if n > MAX_AUDIO_SECONDS * rate:
        raise AudioError(f"{p}: {n / rate / 60:.1f} minutes of audio, over the limit of "
                         f"{MAX_AUDIO_SECONDS // 60} minutes; split the recording")


def _check_wav_header(p: Path) -> None:
    """Refuse a WAV whose header says it is too long or at an odd rate, before reading its samples."""
    try:
        with wave.open(str(p), "rb") as w:
            n, rate = w.getnframes(), w.getframerate()
    except (wave.Error, EOFError, ValueError, OSError):
        return  # not a plain PCM header: the readers below say what is wrong
    _check_length(p, n, rate)


def _read_wav(p: Path) -> tuple[np.ndarray, int]:
    data = p.read_bytes()
    if not data:
        raise AudioError(f"{p}: the file is empty")
    try:
        return _wave_bytes(data)
    except (wave.Error, EOFError, ValueError) as first:
        try:
            # Float or WAVE_FORMAT_EXTENSIBLE files: wave refuses, scipy reads them.
            from scipy.io import wavfile

            rate, data = wavfile.read(str(p))
            return to_mono_int16(data), int(rate)
        except Exception as second:  # noqa: BLE001 - any failure here means "not a WAV we can read"
            why = str(first) or type(first).__name__
            raise AudioError(f"{p}: not a readable WAV file ({why}; {second})") from None


def _wave_bytes(data: bytes) -> tuple[np.ndarray, int]:
    with wave.open(io.BytesIO(data), "rb") as w:
        ch, width, rate = w.getnchannels(), w.getsampwidth(), w.getframerate()
        raw = w.readframes(w.getnframes())
    if rate <= 0 or ch <= 0:
        raise ValueError(f"bad header: {ch} channels at {rate} Hz")
    if width == 1:
        a = np.frombuffer(raw, dtype=np.uint8)
    elif width == 2:
        a = np.frombuffer(raw, dtype="<i2")
    elif width == 3:  # 24-bit: widen to int32 by hand
        b = np.frombuffer(raw[: len(raw) - len(raw) % 3], dtype=np.uint8).reshape(-1, 3)
        a = (b[:, 0].astype(np.int32) << 8 | b[:, 1].astype(np.int32) << 16 | b[:, 2].astype(np.int32) << 24)
    elif width == 4:
        a = np.frombuffer(raw, dtype="<i4")
    else:
        raise ValueError(f"unsupported sample width {width} bytes")
    n = a.size - a.size % ch
    a = a[:n].reshape(-1, ch)
    return to_mono_int16(a if ch > 1 else a[:, 0]), int(rate)


#: What a file that is not audio starts with (to say what it is instead).
_NOT_AUDIO = ((b"\xff\xd8\xff", "a JPEG image"), (b"\x89PNG", "a PNG image"), (b"GIF8", "a GIF image"),
              (b"BM", "a BMP image"), (b"II*\x00", "a TIFF image"), (b"MM\x00*", "a TIFF image"),
              (b"%PDF", "a PDF document"), (b"PK\x03\x04", "a ZIP archive"))


def _what_it_is(head: bytes) -> str | None:
    """What a non-audio file is, from its first bytes: "a JPEG image", "text" ... or None (unknown)."""
    for magic, what in _NOT_AUDIO:
        if head.startswith(magic):
            return what
    if head[:4] == b"RIFF" and head[8:12] == b"WEBP":
        return "a WebP image"
    try:
        text = head.decode("utf-8")
    except UnicodeDecodeError:
        return None
    return "text" if all(ch.isprintable() or ch in "\t\r\n" for ch in text) else None


def _read_ffmpeg(p: Path, head: bytes = b"") -> tuple[np.ndarray, int]:
    import imageio_ffmpeg

    exe = imageio_ffmpeg.get_ffmpeg_exe()
    cmd = [exe, "-nostdin", "-v", "error", "-i", str(p), "-map", "0:a:0?", "-vn", "-f", "wav", "-acodec",
           "pcm_s16le", "-"]
    try:
        proc = subprocess.run(cmd, capture_output=True, timeout=600, check=False)
    except (OSError, subprocess.TimeoutExpired) as e:
        raise AudioError(f"{p}: ffmpeg could not be run ({e})") from None
    kind = "a WAV" if p.suffix.lower() in (".wav", ".wave") else "an audio"
    what = _what_it_is(head)
    if what is not None and (proc.returncode != 0 or not proc.stdout):
        raise AudioError(f"{p}: holds no audio: it is {what}, not {kind} file")
    if proc.returncode != 0:
        err = proc.stderr.decode("utf-8", "replace")
        if "Invalid data found" in err or "Error opening input" in err:
            raise AudioError(f"{p}: not {kind} file we can read: neither a WAV nor any audio format ffmpeg "
                             "decodes (MP3, FLAC, OGG, M4A ...)")
        if "Error opening output" in err or "does not contain any stream" in err:
            raise AudioError(f"{p}: holds no audio: the file has no sound track")
        msg = err.strip().splitlines()
        raise AudioError(f"{p}: not {kind} file we can read (ffmpeg: {msg[-1] if msg else 'failed'})")
    if not proc.stdout:  # a video or a container without a sound track
        raise AudioError(f"{p}: holds no audio: the file has no sound track")
    try:
        # ffmpeg cannot seek back on a pipe to fix the header's sizes, so the
        # frame count is bogus; readframes just returns what is there.
        return _wave_bytes(proc.stdout)
    except (wave.Error, EOFError, ValueError) as e:
        raise AudioError(f"{p}: ffmpeg output could not be read ({e})") from None


def write_wav(path: str | os.PathLike, samples: np.ndarray, sample_rate: int) -> None:
    """Write mono int16 samples as a 16-bit PCM WAV file."""
    a = np.asarray(samples)
    if a.ndim != 1 or a.dtype != np.int16:
        raise ValueError(f"samples must be int16 of shape (S,), got {a.dtype} {a.shape}")
    with wave.open(str(path), "wb") as w:
        w.setnchannels(1)
        w.setsampwidth(2)
        w.setframerate(int(sample_rate))
        w.writeframes(a.astype("<i2").tobytes())
