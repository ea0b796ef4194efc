"""Encode frames and speech to MP4 (H.264 yuv420p + AAC) with imageio-ffmpeg's ffmpeg.

The frame index is the clock: frame ``i`` shows the face at
``t = i * 1000 / fps`` ms.  The video has ``ceil(audio_seconds * fps)``
frames and the audio is padded with silence to exactly that length, so the
two streams' durations agree within one frame.  Output goes to a temporary
file beside the target and is renamed into place only when ffmpeg succeeds:
a failed export leaves nothing half-written, and the file gets the mode a
normal write would (``0o666`` less the umask).  The container is the one the
extension names: ``.mp4``, ``.m4v``, ``.mov`` or ``.mkv`` (all hold H.264 +
AAC); any other extension is refused (``check_video_path``).
"""

from __future__ import annotations

import math
import os
import subprocess
import threading
import time
import wave
from pathlib import Path
from typing import Callable, Iterable

import numpy as np

from ..errors import FacemapError


class ExportError(FacemapError):
    """ffmpeg failed or the output cannot be written; the message has ffmpeg's last words."""


def ffmpeg_exe() -> str:
    """Path of the ffmpeg binary that ships in the imageio-ffmpeg wheel."""
    import imageio_ffmpeg

    return imageio_ffmpeg.get_ffmpeg_exe()


#: Extension -> ffmpeg muxer of the containers that hold H.264 video with AAC sound.
CONTAINERS = {".mp4": "mp4", ".m4v": "mp4", ".mov": "mov", ".mkv": "matroska"}


def check_video_path(path: str | os.PathLike) -> str:
    """The ffmpeg muxer for ``path``'s extension, or ``ExportError`` naming the ones there are."""
    if str(path) == "":
        raise ExportError("the output path is empty; name a video file such as out.mp4")
    if str(path).endswith(("/", os.sep)) or Path(path).is_dir():
        raise ExportError(f"{path}: is a directory; name a video file in it, such as {Path(path) / 'out.mp4'}")
    ext = Path(path).suffix.lower()
    fmt = CONTAINERS.get(ext)
    if fmt is None:
        what = f"a {ext} file" if ext else "a file without an extension"
        raise ExportError(f"{path}: cannot write {what}; the video is H.264 + AAC, so name it "
                          f"{', '.join(CONTAINERS)}")
    return fmt


def frame_count(duration_ms: float, fps: float) -> int:
    """Frames needed to cover ``duration_ms`` at ``fps`` (at least one)."""
    return max(1, math.ceil(duration_ms * fps / 1000.0 - 1e-9))


def write_mp4(path: str | os.PathLike, frames: Iterable[np.ndarray], *, fps: float, size: tuple[int, int],
              n_frames: int, audio: np.ndarray | None = None, sample_rate: int | None = None,
              crf: int = 20, preset: str = "veryfast", threads: int = 1, queue: int = 0,
              progress: Callable[[int], None] | None = None, stats: dict | None = None) -> Path:
    """Encode ``n_frames`` RGBA, RGB or I420 frames and optional mono int16 audio.

    Parameters
    ----------
    path : output .mp4 (or .m4v, .mov, .mkv: the container follows the extension)
    frames : iterable of ndarray, uint8, top row first
        Of shape (H, W, 4) RGBA, (H, W, 3) RGB, or (H * 3 / 2, W) planar
        4:2:0 (I420, as ffmpeg's ``yuv420p``: the encoder then converts nothing).
    fps : frames per second
    size : (W, H); both must be even (yuv420p)
    n_frames : number of frames the iterable yields
    audio : ndarray of shape (S,), int16, optional
        Padded with silence (or trimmed) to ``n_frames / fps`` seconds.
    threads : int
        x264 encoder threads.  One by default: frames come from a software
        rasterizer that wants the other core, and measured on 2 cores a
        single-threaded encoder makes the whole export faster (bench/speak.py).
    queue : int
        0: frames are written to the encoder as they come.  k > 0: a writer
        thread takes them from a queue of at most ``k`` frames, so the caller
        makes the next frame while the encoder reads this one; the caller may
        then reuse a frame's buffer only ``k + 2`` frames after yielding it.
    progress : callable, optional
        Called with the number of frames written so far.
    stats : dict, optional
        Filled with ``wait_s``: seconds the caller spent waiting for the
        encoder (a full queue or a full pipe), and ``encoder_cpu_s``: CPU
        seconds ffmpeg used.
    """
    w, h = size
    if w % 2 or h % 2:
        raise ValueError(f"MP4 (yuv420p) needs an even width and height, got {w}x{h}")
    if fps <= 0 or n_frames < 1:
        raise ValueError("fps must be positive and n_frames at least 1")
    from ..files import check_output, temp_beside

    muxer = check_video_path(path)
    path = check_output(path)
    temps: list[Path] = []  # removed in the finally below, whatever stops the export
    proc = None
    try:
        tmp = temp_beside(path, owner=temps)
        cmd = [ffmpeg_exe(), "-hide_banner", "-loglevel", "error", "-y"]
        first = None
        it = iter(frames)
        first = next(it)
        if first.ndim == 2 and first.shape == (h * 3 // 2, w) and first.dtype == np.uint8:
            pix = "yuv420p"
        else:
            pix = {4: "rgba", 3: "rgb24"}.get(first.shape[2] if first.ndim == 3 else 0)
            if pix is None or first.shape[:2] != (h, w) or first.dtype != np.uint8:
                raise ValueError(f"frames must be ({h}, {w}, 3|4) or ({h * 3 // 2}, {w}) uint8, "
                                 f"got {first.shape} {first.dtype}")
        cmd += ["-f", "rawvideo", "-pix_fmt", pix, "-s", f"{w}x{h}", "-r", f"{fps}", "-i", "pipe:0"]
        if audio is not None:
            if sample_rate is None:
                raise ValueError("sample_rate is required with audio")
            need = round(n_frames / fps * sample_rate)
            a = np.asarray(audio, dtype=np.int16).reshape(-1)
            a = np.pad(a, (0, max(0, need - len(a))))[:need]
            wav_tmp = temp_beside(path, suffix=".wav", owner=temps)
            with wave.open(str(wav_tmp), "wb") as wf:
                wf.setnchannels(1)
                wf.setsampwidth(2)
                wf.setframerate(int(sample_rate))
                wf.writeframes(a.tobytes())
            cmd += ["-i", str(wav_tmp)]
        cmd += ["-map", "0:v:0"]
        if audio is not None:
            cmd += ["-map", "1:a:0", "-c:a", "aac", "-b:a", "128k"]
        cmd += ["-c:v", "libx264", "-preset", preset, "-crf", str(crf), "-pix_fmt", "yuv420p", "-threads", str(threads)]
        if muxer in ("mp4", "mov"):
            cmd += ["-movflags", "+faststart"]
        cmd += ["-f", muxer, str(tmp)]
        proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stderr=subprocess.PIPE)
        err_chunks: list[bytes] = []
        reader = threading.Thread(target=lambda: err_chunks.append(proc.stderr.read()), daemon=True)
        reader.start()
        written, wait = _feed(proc.stdin, _chain(first, it), n_frames, queue, progress)
        try:
            proc.stdin.close()
        except BrokenPipeError:
            pass
        _, status, usage = os.wait4(proc.pid, 0)
        proc.returncode = rc = os.waitstatus_to_exitcode(status)
        reader.join()
        if stats is not None:
            stats["wait_s"] = wait
            stats["encoder_cpu_s"] = usage.ru_utime + usage.ru_stime
        if rc != 0:
            msg = b"".join(err_chunks).decode(errors="replace").strip().splitlines()
            raise ExportError(f"ffmpeg failed ({rc}): {' | '.join(msg[-3:]) or 'no message'}")
        if written != n_frames:
            raise ExportError(f"expected {n_frames} frames, got {written}")
        os.replace(tmp, path)
        return path
    finally:
        if proc is not None and proc.returncode is None:  # interrupted (Ctrl-C, SIGTERM) or failed: stop
            proc.kill()  # ffmpeg before removing its output, or it could write the file after the unlink
            proc.wait()
        for t in temps:  # the video's is gone already when it was renamed into place
            t.unlink(missing_ok=True)


def _feed(pipe, frames, n_frames: int, queue: int, progress) -> tuple[int, float]:
    """Write up to ``n_frames`` frames to ``pipe``; (frames written, seconds the producer waited)."""
    if queue <= 0:
        written, wait = 0, 0.0
        try:
            for frame in frames:
                if written >= n_frames:
                    break
                t = time.perf_counter()
                pipe.write(np.ascontiguousarray(frame).data)
                wait += time.perf_counter() - t
                written += 1
                if progress is not None:
                    progress(written)
        except BrokenPipeError:
            pass
        return written, wait

    import queue as queues

    q: queues.Queue = queues.Queue(maxsize=queue)
    done = [0]
    failed: list[BaseException] = []

    def writer() -> None:
        # the pipe write releases the GIL: the producer draws the next frame meanwhile
        try:
            while (frame := q.get()) is not None:
                if not failed:
                    pipe.write(frame.data)
                    done[0] += 1
        except BrokenPipeError as e:  # ffmpeg stopped; its message is reported by the caller
            failed.append(e)
            while q.get() is not None:  # let the producer finish putting
                pass

    t_writer = threading.Thread(target=writer, name="facemap-encoder-feed", daemon=True)
    t_writer.start()
    wait, put = 0.0, 0
    try:
        for frame in frames:
            if put >= n_frames or failed:
                break
            t = time.perf_counter()
            q.put(np.ascontiguousarray(frame))
            wait += time.perf_counter() - t
            put += 1
            if progress is not None:
                progress(put)
    finally:
        q.put(None)
        t_writer.join()
    return done[0], wait


def _chain(first, rest):
    yield first
    yield from rest


def probe(path: str | os.PathLike) -> dict:
    """Streams of a media file as ffmpeg reports them: ``{"video": {...}, "audio": {...}}``.

    Video: ``frames`` (decoded count), ``fps``, ``width``, ``height``,
    ``duration`` (frames / fps).  Audio: ``duration`` (decoded samples / rate),
    ``sample_rate``.  Decodes the file (no ffprobe ships with imageio-ffmpeg).
    """
    import imageio_ffmpeg

    path = str(path)
    info: dict = {}
    n, _ = imageio_ffmpeg.count_frames_and_secs(path)
    reader = imageio_ffmpeg.read_frames(path)
    meta = next(reader)
    reader.close()
    if meta.get("fps"):
        info["video"] = {"frames": int(n), "fps": float(meta["fps"]), "width": int(meta["size"][0]),
                         "height": int(meta["size"][1]), "duration": n / float(meta["fps"]),
                         "codec": meta.get("codec")}
    pcm = decode_audio(path)
    if pcm is not None:
        a, sr = pcm
        info["audio"] = {"duration": len(a) / sr, "sample_rate": sr}
    return info


def decode_audio(path: str | os.PathLike, sample_rate: int = 16000) -> tuple[np.ndarray, int] | None:
    """The file's first audio stream as mono int16 at ``sample_rate``, or None if it has none."""
    cmd = [ffmpeg_exe(), "-hide_banner", "-loglevel", "error", "-i", str(path), "-map", "0:a:0?", "-vn",
           "-ac", "1", "-ar", str(sample_rate), "-f", "s16le", "pipe:1"]
    r = subprocess.run(cmd, capture_output=True)
    if r.returncode != 0:
        raise ExportError(f"{path}: cannot decode audio: {r.stderr.decode(errors='replace').strip()[-200:]}")
    if not r.stdout:
        return None
    return np.frombuffer(r.stdout, dtype=np.int16), sample_rate
