"""Job lists for ``facemap batch``: JSON Lines or CSV, checked whole before anything runs.

One job a line (JSON Lines: one object a line; CSV: a header row naming the
fields, one job a row, empty cells left out).  Fields:

``photo`` (required)
    The face photo.
``fit``
    A fit.json for the photo (as ``speak --fit``); without it the photo's
    stored fit is used, or it is fitted once for the whole batch.
``text`` | ``audio`` [+ ``transcript``] | ``timeline`` [+ ``audio``, ``timeline_fps``]
    What is said: exactly one of a text (text to speech, as ``facemap
    speak``; expression tags such as ``[smile]`` are part of the text), a
    recording (``facemap lipsync``) or a timeline file (``facemap animate``).
``voice``, ``rate``
    espeak-ng voice (default ``en-us``) and words per minute (default 175), for ``text``.
``size``, ``fps``, ``msaa``, ``seed``, ``blinks``, ``idle``, ``motion``, ``expression_ramp``, ``lead_in``, ``tail``
    As the ``speak`` options of the same names (``size`` is ``"WxH"`` or ``[W, H]``).
``output``
    File name inside the output directory (``.mp4``, ``.m4v``, ``.mov`` or
    ``.mkv``); default ``<photo stem>-<line>.mp4``.

Relative paths are taken from the job file's folder.  :func:`load_jobs`
reports every problem of every line (``jobs.csv:4: ...``) in one
:class:`JobListError`; nothing is run or written for a list with a problem.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import math
import os
from dataclasses import dataclass, fields
from pathlib import Path, PurePosixPath

from ..errors import FacemapError

__all__ = ["Job", "JobError", "JobListError", "load_jobs", "parse_jobs", "job_hash", "beside", "JOB_FIELDS",
           "REPORT_NAME", "STATE_DIR"]

#: Names the batch keeps for itself inside the output directory.
REPORT_NAME = "report.jsonl"
STATE_DIR = ".facemap-batch"

# A job list larger than this is refused (it is read whole to check it).
_MAX_LIST_BYTES = 200_000_000
_VIDEO_EXTS = (".mp4", ".m4v", ".mov", ".mkv")


class JobError(FacemapError, ValueError):
    """A job with one or more problems; ``problems`` lists them, one sentence each."""

    def __init__(self, problems: list[str]) -> None:
        super().__init__("; ".join(problems))
        self.problems = list(problems)


class JobListError(FacemapError):
    """A job list with problems: ``problems`` holds one ``FILE:LINE: message`` each."""

    def __init__(self, problems: list[str]) -> None:
        n = len(problems)
        super().__init__(f"{n} problem{'s' if n != 1 else ''} in the job list, nothing was run:\n"
                         + "\n".join(problems))
        self.problems = list(problems)


@dataclass(frozen=True)
class Job:
    """One video to make.

    Attributes
    ----------
    line : int
        Line of the job list the job came from (1-based; a CSV header is line 1).
    photo : Path
        The photo.
    output : str
        File name of the video inside the output directory.
    text, audio, transcript, timeline : optional
        What is said (exactly one of ``text``, ``audio``, ``timeline``;
        ``transcript`` only with ``audio``; ``audio`` may go with ``timeline``).
    timeline_fps : float
        Frame rate of a Moho ``.dat`` timeline.
    fit : Path or None
        A fit.json for the photo.
    voice, rate : str, int
        espeak-ng voice and words per minute (``text`` only).
    size : (int, int) or None
        Video (W, H); None: the photo's, up to 1920 x 1080.
    fps : float
    msaa : {0, 4}
    seed : int
        Seed of blinks and idle motion.
    blinks, idle : bool
    motion : {"none", "subtle", "lively"}
        Head, brow and eye motion besides the mouth.
    expression_ramp : int
        Time an expression takes to come and go, ms.
    lead_in, tail : int or None
        Rest at the ends, ms (None: the defaults of ``facemap.speech.rest``).

    Raises
    ------
    JobError
        (a ``ValueError``) listing every problem of the fields' values.
    """

    line: int
    photo: Path
    output: str
    text: str | None = None
    audio: Path | None = None
    transcript: str | None = None
    timeline: Path | None = None
    timeline_fps: float = 24.0
    fit: Path | None = None
    voice: str = "en-us"
    rate: int = 175
    size: tuple[int, int] | None = None
    fps: float = 30.0
    msaa: int = 0
    seed: int = 0
    blinks: bool = True
    idle: bool = True
    motion: str = "subtle"
    expression_ramp: int = 250
    lead_in: int | None = None
    tail: int | None = None

    def __post_init__(self) -> None:
        problems = self._problems()
        if problems:
            raise JobError(problems)

    @property
    def kind(self) -> str:
        """``"speak"``, ``"lipsync"`` or ``"animate"``: the command this job is the same as."""
        return "speak" if self.text is not None else "lipsync" if self.timeline is None else "animate"

    def _problems(self) -> list[str]:
        from ..speech.expression import _MAX_RAMP
        from ..speech.motion import MOTION_LEVELS
        from ..speech.rest import RestEnds
        from ..speech.tts import MAX_TEXT_CHARS, RATE_RANGE
        from ..video import VideoSettings

        out = []
        sources = [n for n in ("text", "audio", "timeline") if getattr(self, n) is not None]
        if sources == ["audio", "timeline"]:
            sources = ["timeline"]  # a timeline with the sound to put in the video
        if not sources:
            out.append("say something: give text, audio or timeline")
        elif len(sources) > 1:
            out.append(f"give one of text, audio and timeline, not {' and '.join(sources)}")
        if self.transcript is not None and (self.audio is None or self.timeline is not None):
            out.append("transcript is what the audio says: it needs audio (and no timeline)")
        if self.text is not None:
            if not self.text.strip():
                out.append("text is empty: there is nothing to say")
            elif len(self.text) > MAX_TEXT_CHARS:
                out.append(f"text is {len(self.text)} characters, over the limit of {MAX_TEXT_CHARS}")
        if not self.voice.strip():
            out.append("voice is empty")
        if not RATE_RANGE[0] <= self.rate <= RATE_RANGE[1]:
            out.append(f"rate must be {RATE_RANGE[0]}-{RATE_RANGE[1]} words per minute, got {self.rate}")
        if self.motion not in MOTION_LEVELS:
            out.append(f"motion must be one of {', '.join(MOTION_LEVELS)}, got {self.motion!r}")
        if not 0 <= self.expression_ramp <= _MAX_RAMP:
            out.append(f"expression_ramp must be 0-{_MAX_RAMP} ms, got {self.expression_ramp}")
        if not 1 <= self.timeline_fps <= 1000:
            out.append(f"timeline_fps must be 1-1000, got {self.timeline_fps:g}")
        try:
            VideoSettings(fps=self.fps, size=self.size, msaa=self.msaa)
        except ValueError as e:
            out.append(str(e))
        else:
            try:
                RestEnds(self.lead_in, self.tail).resolve(self.fps)
            except ValueError as e:
                out.append(str(e))
        out += _output_problems(self.output)
        return out


def _output_problems(name: str) -> list[str]:
    p = PurePosixPath(name)
    if not name or name != name.strip():
        return [f"output {name!r} must be a file name without surrounding spaces"]
    if "\\" in name or p.is_absolute() or any(part in ("..", ".") for part in p.parts):
        return [f"output {name!r} must be a relative path inside the output directory (no '..')"]
    if p.parts[0] in (REPORT_NAME, STATE_DIR) or p.name.startswith("."):
        return [f"output {name!r} is a name the batch keeps for itself, or hidden; choose another"]
    if p.suffix.lower() not in _VIDEO_EXTS:
        return [f"output {name!r}: the video is H.264 + AAC, so name it {', '.join(_VIDEO_EXTS)}"]
    return []


# ---------------------------------------------------------------- reading lists

_STR = ("photo", "fit", "text", "audio", "transcript", "timeline", "voice", "motion", "output")
_PATHS = ("photo", "fit", "audio", "timeline")
_INT = ("rate", "seed", "msaa", "expression_ramp", "lead_in", "tail")
_FLOAT = ("fps", "timeline_fps")
_BOOL = ("blinks", "idle")
#: Fields a job may have (JSON keys, CSV columns).
JOB_FIELDS = ("photo", "fit", "text", "audio", "transcript", "timeline", "timeline_fps", "voice", "rate",
              "size", "fps", "msaa", "seed", "blinks", "idle", "motion", "expression_ramp", "lead_in", "tail",
              "output")


def _convert(name: str, value, from_csv: bool):
    """The field's value from JSON or a CSV cell; ``ValueError`` with a message naming the field."""
    if name in _STR:
        if not isinstance(value, str):
            raise ValueError(f"{name} must be a string, got {json.dumps(value)}")
        return value
    if name in _INT:
        if from_csv:
            try:
                return int(value.strip())
            except ValueError:
                raise ValueError(f"{name} must be a whole number, got {value!r}") from None
        if isinstance(value, bool) or not isinstance(value, (int, float)) or value != int(value):
            raise ValueError(f"{name} must be a whole number, got {json.dumps(value)}")
        return int(value)
    if name in _FLOAT:
        # JSON: a number (not a string, not true/false); CSV: a cell that reads as a finite number
        ok = isinstance(value, str) if from_csv else isinstance(value, (int, float)) and not isinstance(value, bool)
        try:
            v = float(value) if ok else math.nan
        except ValueError:
            v = math.nan
        if not math.isfinite(v):
            raise ValueError(f"{name} must be a number, got {json.dumps(value)}")
        return v
    if name in _BOOL:
        if isinstance(value, bool):
            return value
        if from_csv and value.strip().lower() in ("true", "yes", "1", "false", "no", "0"):
            return value.strip().lower() in ("true", "yes", "1")
        raise ValueError(f"{name} must be true or false, got {json.dumps(value)}")
    if name == "size":
        if isinstance(value, str):
            try:
                w, h = (int(v) for v in value.lower().replace("*", "x").split("x"))
            except ValueError:
                raise ValueError(f"size must look like \"1280x720\", got {value!r}") from None
            return w, h
        if (isinstance(value, list) and len(value) == 2
                and all(isinstance(v, int) and not isinstance(v, bool) for v in value)):
            return int(value[0]), int(value[1])
        raise ValueError(f"size must be \"WxH\" or [W, H], got {json.dumps(value)}")
    raise AssertionError(name)  # pragma: no cover - callers pass known names only


def _records(text: str, fmt: str) -> list[tuple[int, dict | None, list[str]]]:
    """(line, raw fields or None, problems) for each job of the list's text."""
    out = []
    if fmt == "jsonl":
        for i, line in enumerate(text.splitlines(), 1):
            if not line.strip():
                continue
            try:
                d = json.loads(line)
            except (json.JSONDecodeError, RecursionError) as e:
                out.append((i, None, [f"not a JSON object ({getattr(e, 'msg', e)})"]))
                continue
            if not isinstance(d, dict):
                out.append((i, None, [f"a job must be a JSON object, got {type(d).__name__}"]))
                continue
            out.append((i, d, []))
        return out
    reader = csv.reader(io.StringIO(text, newline=""))
    header = None
    try:
        for row in reader:
            line = reader.line_num  # last physical line of the row (a quoted cell may span lines)
            if header is None:
                if not any(c.strip() for c in row):
                    continue
                header = [c.strip() for c in row]
                dup = sorted({c for c in header if header.count(c) > 1})
                if dup:
                    out.append((line, None, [f"the header names {', '.join(dup)} more than once"]))
                    return out
                continue
            if not any(c.strip() for c in row):
                continue
            if len(row) > len(header):
                out.append((line, None, [f"{len(row)} cells but the header has {len(header)} columns"]))
                continue
            out.append((line, {k: v for k, v in zip(header, row) if v != ""}, []))
    except csv.Error as e:
        out.append((reader.line_num, None, [f"not CSV ({e})"]))
    if header is None:
        out.append((1, None, ["the CSV has no header row (photo,text,...)"]))
    return out


def _format_of(path: Path, text: str) -> str:
    ext = path.suffix.lower()
    if ext in (".jsonl", ".ndjson", ".json"):
        return "jsonl"
    if ext in (".csv", ".tsv"):
        return "csv"
    return "jsonl" if text.lstrip().startswith("{") else "csv"


def parse_jobs(text: str, *, source: str = "jobs", base: str | os.PathLike = ".",
               fmt: str | None = None, check_files: bool = True) -> list[Job]:
    """Jobs from a job list's text; :class:`JobListError` listing every problem.

    Parameters
    ----------
    text : str
        JSON Lines or CSV.
    source : str
        Name used in messages (``source:line: ...``).
    base : path
        Folder relative paths are taken from.
    fmt : {"jsonl", "csv"}, optional
        Default: told from ``source``'s extension, else from the text.
    check_files : bool
        Check that the files a job names exist (and that timelines parse and
        voices are known), as well as the fields' values.

    Returns
    -------
    list of Job
        In the list's order; at least one.
    """
    fmt = fmt or _format_of(Path(source), text)
    if fmt not in ("jsonl", "csv"):
        raise ValueError(f"fmt must be 'jsonl' or 'csv', got {fmt!r}")
    base = Path(base)
    problems: list[str] = []
    jobs: list[Job] = []
    seen_outputs: dict[str, int] = {}
    for line, raw, probs in _records(text, fmt):
        where = f"{source}:{line}"
        if raw is None:
            problems += [f"{where}: {p}" for p in probs]
            continue
        vals, probs = {}, []
        for k, v in raw.items():
            if k not in JOB_FIELDS:
                probs.append(f"unknown field {k!r} (fields: {', '.join(JOB_FIELDS)})")
                continue
            if v is None:
                continue
            try:
                vals[k] = _convert(k, v, fmt == "csv")
            except ValueError as e:
                probs.append(str(e))
        if "photo" not in vals and "photo" not in raw:
            probs.append("photo is missing")
        for k in _PATHS:
            if isinstance(vals.get(k), str):
                vals[k] = base / vals[k] if vals[k] else None
        if "output" not in vals and isinstance(vals.get("photo"), Path):
            vals["output"] = f"{vals['photo'].stem}-{line}.mp4"
        job = None
        if not probs:
            try:
                job = Job(line=line, **{k: v for k, v in vals.items() if v is not None})
            except JobError as e:
                probs += e.problems
        if isinstance(vals.get("output"), str):
            key = os.path.normpath(vals["output"]).lower()
            if key in seen_outputs:
                probs.append(f"output {vals['output']!r} is also the output of line {seen_outputs[key]}")
            else:
                seen_outputs[key] = line
        if job is not None and check_files:
            probs += _file_problems(job)
        problems += [f"{where}: {p}" for p in probs]
        if job is not None and not probs:
            jobs.append(job)
    if not problems and not jobs:
        problems.append(f"{source}: no jobs in the list")
    if problems:
        raise JobListError(problems)
    if check_files:
        _check_voices(jobs, source)
    return jobs


def _file_problems(job: Job) -> list[str]:
    out = []
    for name in _PATHS:
        p = getattr(job, name)
        if p is None:
            continue
        if not p.exists():
            out.append(f"{name} {p}: no such file")
        elif not p.is_file():
            out.append(f"{name} {p}: not a file")
        elif not os.access(p, os.R_OK):
            out.append(f"{name} {p}: cannot be read")
    if job.timeline is not None and not out:
        from ..speech import read_timeline
        from ..speech.errors import SpeechError

        try:
            if read_timeline(job.timeline, fps=job.timeline_fps).end <= 0 and job.audio is None:
                out.append(f"timeline {job.timeline}: the timeline is empty")
        except (SpeechError, OSError) as e:
            out.append(" ".join(str(e).split()))
    return out


def _check_voices(jobs: list[Job], source: str) -> None:
    """Every voice the text jobs name is one espeak-ng has (one short synthesis per distinct voice)."""
    from ..speech import synthesize
    from ..speech.errors import TextError, VoiceError

    bad: dict[str, str] = {}
    for voice in sorted({j.voice for j in jobs if j.text is not None}):
        try:
            synthesize("a", voice=voice)
        except VoiceError as e:
            bad[voice] = str(e)
        except TextError:
            pass
    if bad:
        raise JobListError([f"{source}:{j.line}: {bad[j.voice]}" for j in jobs
                            if j.text is not None and j.voice in bad])


def load_jobs(path: str | os.PathLike, *, check_files: bool = True) -> list[Job]:
    """The jobs of a JSON Lines or CSV file (see the module's notes); :class:`JobListError` on any problem."""
    path = Path(path)
    try:
        if path.stat().st_size > _MAX_LIST_BYTES:
            raise JobListError([f"{path}: larger than {_MAX_LIST_BYTES} bytes"])
        data = path.read_bytes()
    except FileNotFoundError:
        raise JobListError([f"{path}: no such file"]) from None
    except IsADirectoryError:
        raise JobListError([f"{path}: is a directory, not a job list"]) from None
    except OSError as e:
        raise JobListError([f"{path}: cannot read ({e.strerror or e})"]) from None
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        raise JobListError([f"{path}: not UTF-8 text (byte {e.start})"]) from None
    return parse_jobs(text, source=str(path), base=path.parent, check_files=check_files)


# ---------------------------------------------------------------- job hash

def _file_digest(path: Path) -> str:
    from ..store.fitcache import photo_digest

    return photo_digest(path)


def job_hash(job: Job, *, digests: dict[Path, str] | None = None) -> str:
    """SHA-256 (hex) of everything that decides a job's video.

    The job's settings (every field but ``line``), the contents of the files
    it names (photo, fit, audio, timeline) and the fit key (which covers
    this facemap's version, the wireframe and the fit options).  A job whose
    hash matches a finished video's is the same video.

    Parameters
    ----------
    digests : dict, optional
        Path -> file SHA-256 memo, shared across the jobs of a list so each
        file is read once.
    """
    from ..store.fitcache import fit_key

    memo = digests if digests is not None else {}

    def digest(p: Path) -> str:
        if p not in memo:
            memo[p] = _file_digest(p)
        return memo[p]

    d = {f.name: getattr(job, f.name) for f in fields(job) if f.name not in ("line",) + _PATHS}
    for name in _PATHS:
        p = getattr(job, name)
        d[name] = None if p is None else digest(p)
        d[f"{name}_beside"] = {s.name: digest(s) for s in beside(job, name)}
    d["fit_key"] = fit_key(d["photo"])
    text = json.dumps(d, sort_keys=True, default=list, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def beside(job: Job, name: str) -> list[Path]:
    """Files read with the job's file ``name`` from beside it: a timeline's ``NAME.expr.tsv`` expressions."""
    p = getattr(job, name)
    if name != "timeline" or p is None:
        return []
    from ..speech.expression import EXPR_SUFFIX

    side = p.with_name(p.stem + EXPR_SUFFIX)
    return [side] if side.is_file() and not p.name.lower().endswith(EXPR_SUFFIX) else []
