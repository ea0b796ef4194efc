"""facemap batch: job lists, the local process pool and a real Dask LocalCluster.

Every run is real: espeak-ng, the GL renderer, ffmpeg, worker processes and
(for the cluster) ``distributed.LocalCluster`` with two worker processes on
loopback.  Videos are small (160 x 160 at 10 fps, short texts).  Worker
kills are real: the test sends SIGKILL to the pid a job reports when it
starts, while that job runs (in the local pool its worker is still fitting
the photo and setting up its rig, which take seconds; on the cluster the job
renders six seconds of speech, against milliseconds for the start event to
arrive).  The fit cache is a temporary folder (``$FACEMAP_CACHE``),
inherited by every worker.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import wave
from pathlib import Path

import numpy as np
import pytest

from facemap.batch import BatchConfig, JobListError, load_jobs, parse_jobs, run_batch

from _faces import ROOT, hopper_bgr

pytestmark = [pytest.mark.gl, pytest.mark.slow]

SMALL = {"size": "160x160", "fps": 10}
HELLO = "Hello there."
MORNING = "Good [smile] morning."  # an expression tag: batch passes the text as speak takes it
LONG = "Hello there. This is a longer sentence, so that the job is still running when its worker is killed."


def _facemap(*argv, env=None, check=False):
    return subprocess.run([sys.executable, "-m", "facemap", *map(str, argv)], capture_output=True, text=True,
                          env=env, cwd=ROOT, timeout=300, check=check)


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    """Photos (two faces, one face-less grey image), a corrupt WAV, a timeline; the fit cache set to a temp dir."""
    import cv2

    d = tmp_path_factory.mktemp("batch-in")
    shutil.copy(ROOT / "assets" / "faces" / "astronaut.jpg", d / "astronaut.jpg")
    cv2.imwrite(str(d / "hopper.jpg"), hopper_bgr())
    cv2.imwrite(str(d / "grey.png"), np.full((240, 240, 3), 128, np.uint8))
    with wave.open(str(d / "corrupt.wav"), "wb") as w:
        w.setnchannels(1)
        w.setsampwidth(2)
        w.setframerate(16000)
        w.writeframes(np.random.default_rng(0).integers(-3000, 3000, 8000).astype(np.int16).tobytes())
    data = (d / "corrupt.wav").read_bytes()
    (d / "corrupt.wav").write_bytes(data[:12] + b"JUNK" + data[16:30])  # header cut mid-chunk
    (d / "cues.tsv").write_text("0.00\tX\n0.10\tB\n0.30\tD\n0.50\tX\n0.70\tX\n")
    # read from beside the timeline (as facemap animate does): the cluster must ship it too
    (d / "cues.expr.tsv").write_text("time_ms\tcontrol\tvalue\n100\tsmile\t0.8\n")
    mp = pytest.MonkeyPatch()
    mp.setenv("FACEMAP_CACHE", str(d / "cache"))
    yield d
    mp.undo()


def _jobs(d: Path) -> list[dict]:
    """The shared job list: three good text jobs over two faces, a timeline job, two bad jobs."""
    return [
        {"photo": "astronaut.jpg", "text": HELLO, **SMALL, "output": "hello.mp4"},
        {"photo": "astronaut.jpg", "text": MORNING, "voice": "en", "rate": 190, **SMALL,
         "output": "morning.mp4"},
        # the job whose worker is killed: long enough (six seconds of speech) to be running when the kill lands
        {"photo": "hopper.jpg", "text": LONG, **SMALL, "output": "hopper.mp4"},
        {"photo": "grey.png", "text": HELLO, **SMALL, "output": "grey.mp4"},
        {"photo": "astronaut.jpg", "audio": "corrupt.wav", **SMALL, "output": "corrupt.mp4"},
        {"photo": "hopper.jpg", "timeline": "cues.tsv", **SMALL, "output": "cues.mp4"},
    ]


def _write_jsonl(path: Path, jobs: list[dict]) -> Path:
    path.write_text("".join(json.dumps(j) + "\n" for j in jobs))
    return path


def _killer(target: str, killed: dict):
    """An on_event hook that SIGKILLs the worker of job ``target`` when it first starts."""

    def on_event(kind, job, info):
        if kind == "started" and job.output == target:
            killed.setdefault("starts", []).append(info["pid"])
            if "pid" not in killed:
                killed["pid"] = info["pid"]
                os.kill(info["pid"], signal.SIGKILL)

    return on_event


def _check_run(result, outdir: Path, killed: dict) -> dict:
    """Statuses, errors and attempts of a run of ``_jobs``; the videos' bytes by name."""
    by = {r.output: r for r in result.records}
    assert [r.status for r in result.records] == ["done", "done", "done", "failed", "failed", "done"], \
        [(r.output, r.status, r.error) for r in result.records]
    assert "no face found" in by["grey.mp4"].error and "grey.png" in by["grey.mp4"].error
    assert "corrupt.wav" in by["corrupt.mp4"].error
    # input problems are not retried; the killed job was, on another worker process
    assert by["grey.mp4"].attempts == 1 and by["corrupt.mp4"].attempts == 1
    assert by["hopper.mp4"].attempts == 2, by["hopper.mp4"]
    assert len(killed["starts"]) == 2 and killed["starts"][1] != killed["pid"]
    with pytest.raises(ProcessLookupError):
        os.kill(killed["pid"], 0)
    # each distinct photo fitted at most once per batch (the cache may already hold it)
    fits = [r.fit for r in result.records if r.status == "done"]
    assert fits.count("miss") <= 2 and len(fits) == 4
    report = [json.loads(x) for x in (outdir / "report.jsonl").read_text().splitlines()]
    assert [r["output"] for r in report] == [j["output"] for j in _jobs(outdir)]
    assert report[3]["status"] == "failed" and report[3]["error"] == by["grey.mp4"].error
    assert not (outdir / "grey.mp4").exists() and not (outdir / "corrupt.mp4").exists()
    leftovers = [p.name for p in outdir.rglob("*") if p.is_file() and p.name.startswith(".")]
    assert leftovers == [], leftovers  # no temporary files left by the killed worker or the failures
    return {name: (outdir / name).read_bytes() for name in ("hello.mp4", "morning.mp4", "hopper.mp4", "cues.mp4")}


@pytest.fixture(scope="module")
def local_run(inputs, tmp_path_factory):
    """The shared list on the local pool (2 processes), the hopper job's worker killed mid-job."""
    out = tmp_path_factory.mktemp("batch-local")
    jobs = load_jobs(_write_jsonl(inputs / "jobs.jsonl", _jobs(inputs)))
    killed: dict = {}
    result = run_batch(jobs, out, BatchConfig(workers=2), on_event=_killer("hopper.mp4", killed))
    return result, out, killed


def test_local_pool_isolates_bad_jobs_and_survives_a_killed_worker(local_run):
    result, out, killed = local_run
    videos = _check_run(result, out, killed)
    assert all(len(v) > 1000 for v in videos.values())
    assert result.summary.done == 4 and result.summary.failed == 2


def test_batch_video_is_the_speak_video(local_run, inputs, tmp_path):
    """A batch job's MP4 is byte-identical to ``facemap speak``'s (and ``animate``'s) for the same inputs."""
    _, out, _ = local_run
    ref = tmp_path / "ref.mp4"
    for name, args in (("hello.mp4", []), ("morning.mp4", ["--voice", "en", "--rate", "190"])):
        r = _facemap("speak", inputs / "astronaut.jpg", HELLO if name == "hello.mp4" else MORNING,
                     "--size", "160x160", "--fps", "10", *args, "-o", ref)
        assert r.returncode == 0, r.stderr
        assert ref.read_bytes() == (out / name).read_bytes(), name
    # a timeline job is ``facemap animate`` (its expression track read from beside the timeline)
    r = _facemap("animate", inputs / "hopper.jpg", "--timeline", inputs / "cues.tsv", "--size", "160x160",
                 "--fps", "10", "-o", ref)
    assert r.returncode == 0, r.stderr
    assert ref.read_bytes() == (out / "cues.mp4").read_bytes()


def test_a_worker_keeps_its_renderer_and_makes_the_same_videos(inputs, tmp_path):
    """One worker's jobs of a face at a size share one renderer (programs compiled once), at another
    size a second; each video is byte for byte the one a fresh worker makes of the job alone."""
    from facemap.batch.worker import Worker

    lines = [{"photo": "astronaut.jpg", "text": t, **SMALL, "output": f"{k}.mp4"}
             for k, t in enumerate((HELLO, MORNING, HELLO))]
    lines.append({"photo": "astronaut.jpg", "text": MORNING, "size": "128x96", "fps": 10, "output": "3.mp4"})
    jobs = parse_jobs("\n".join(json.dumps(x) for x in lines), source="t", base=inputs, fmt="jsonl")
    kept = Worker()
    try:
        got = []
        for job in jobs:
            kept.run(job, tmp_path / job.output)
            got.append((tmp_path / job.output).read_bytes())
        assert len(kept._renderers) == 2
    finally:
        kept.close()
    assert got[0] == got[2] and got[0] != got[1]
    for job, data in zip(jobs[1:4:2], got[1:4:2]):  # the second job of a kept renderer, and another size
        fresh = Worker()
        try:
            fresh.run(job, tmp_path / "fresh.mp4")
        finally:
            fresh.close()
        assert (tmp_path / "fresh.mp4").read_bytes() == data, job.output


def test_resume_skips_what_is_made_and_redoes_a_changed_job(local_run, inputs, tmp_path):
    import shutil

    result, made, _ = local_run
    out = tmp_path / "resumed"  # a copy: the other tests read the shared run's folder, in any order
    shutil.copytree(made, out)
    jobs = load_jobs(inputs / "jobs.jsonl")
    before = {p.name: (p.stat().st_ino, p.stat().st_mtime_ns) for p in out.glob("*.mp4")}
    again = run_batch(jobs, out, BatchConfig(workers=2, resume=True))
    st = {r.output: r.status for r in again.records}
    assert [st[n] for n in ("hello.mp4", "morning.mp4", "hopper.mp4", "cues.mp4")] == ["skipped"] * 4
    assert st["grey.mp4"] == st["corrupt.mp4"] == "failed"  # failures are tried again
    assert {p.name: (p.stat().st_ino, p.stat().st_mtime_ns) for p in out.glob("*.mp4")} == before
    # a good-only list: --resume does nothing at all (no worker is started, nothing rewritten)
    good = [j for j in jobs if j.output in ("hello.mp4", "morning.mp4")]
    events: list = []
    third = run_batch(good, out, BatchConfig(workers=2, resume=True), on_event=lambda *a: events.append(a))
    assert [r.status for r in third.records] == ["skipped", "skipped"] and events == []
    assert third.summary.done == 0 and third.summary.skipped == 2
    # a changed job (other text, same output name) does not match its recorded hash: made again
    changed = [j if j.output != "morning.mp4" else
               parse_jobs(json.dumps({"photo": "astronaut.jpg", "text": "Good evening.", **SMALL,
                                      "output": "morning.mp4"}), base=inputs, fmt="jsonl")[0] for j in good]
    fourth = run_batch(changed, out, BatchConfig(workers=1, resume=True))
    assert [r.status for r in fourth.records] == ["skipped", "done"]
    assert (out / "morning.mp4").stat().st_mtime_ns != before["morning.mp4"][1]
    assert (out / "hello.mp4").stat().st_mtime_ns == before["hello.mp4"][1]


def test_dask_local_cluster_same_videos_bad_jobs_isolated_killed_worker(local_run, inputs, tmp_path):
    distributed = pytest.importorskip("distributed", reason="pip install 'facemap[cluster]'")
    _, local_out, _ = local_run
    # hello.mp4 was compared with speak above (and is compared again below)
    local_videos = {n: (local_out / n).read_bytes() for n in ("hopper.mp4", "cues.mp4")}
    jobs = load_jobs(inputs / "jobs.jsonl")
    out = tmp_path / "dask"
    out.mkdir()
    killed: dict = {}
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  dashboard_address=None, silence_logs=50) as cluster:
        result = run_batch(jobs, out, BatchConfig(scheduler=cluster.scheduler_address),
                           on_event=_killer("hopper.mp4", killed))
        videos = _check_run(result, out, killed)
        assert videos["hopper.mp4"] == local_videos["hopper.mp4"]  # the retried job: the same bytes
        assert videos["cues.mp4"] == local_videos["cues.mp4"]
        assert result.records[0].worker.startswith("tcp://127.0.0.1:")
        # --resume through the cluster: nothing to do
        again = run_batch(jobs, out, BatchConfig(scheduler=cluster.scheduler_address, resume=True))
        assert [r.status for r in again.records][:3] == ["skipped"] * 3
    # the same speak video as the local pool made before its resume run changed "morning"
    ref = tmp_path / "ref.mp4"
    r = _facemap("speak", inputs / "astronaut.jpg", HELLO, "--size", "160x160", "--fps", "10", "-o", ref)
    assert r.returncode == 0, r.stderr
    assert videos["hello.mp4"] == ref.read_bytes()


# ------------------------------------------------------------------ the job list and the command


def test_every_problem_of_every_line_is_reported_and_nothing_runs(inputs, tmp_path):
    csv = inputs / "bad.csv"
    csv.write_text("photo,text,audio,size,fps,rate,output,colour\n"
                   "astronaut.jpg,Hello.,,160x160,10,175,a.mp4,\n"           # 2: fine
                   "missing.jpg,Hello.,,160x160,10,175,b.mp4,\n"             # 3: no such photo
                   "astronaut.jpg,,,160x161,10,999,c.avi,\n"                 # 4: nothing to say, size, rate, ext
                   "astronaut.jpg,Hi.,corrupt.wav,160x160,10,175,d.mp4,\n"   # 5: text and audio
                   "astronaut.jpg,Hi.,,160x160,ten,175,a.mp4,\n"             # 6: fps not a number
                   "astronaut.jpg,Hi.,,160x160,10,175,a.mp4,red\n"           # 7: unknown field, output reused
                   "astronaut.jpg,Hi.,,160x160,10,175,../e.mp4,\n")          # 8: output outside OUTDIR
    with pytest.raises(JobListError) as e:
        load_jobs(csv)
    probs = e.value.problems
    assert all(p.startswith(f"{csv}:") for p in probs)
    lines = [int(p.split(":")[1]) for p in probs]
    assert 2 not in lines and sorted(set(lines)) == [3, 4, 5, 6, 7, 8]
    text = "\n".join(probs)
    for needle in ("missing.jpg: no such file", "say something", "even", "rate must be 80-450",
                   "name it .mp4", "not text and audio", "fps must be a number", "unknown field 'colour'",
                   "also the output of line 2", "inside the output directory"):
        assert needle in text, needle
    out = tmp_path / "never"
    r = _facemap("batch", csv, "-o", out, "--mkdir")
    assert r.returncode == 1 and not out.exists()
    err = r.stderr.strip().splitlines()
    assert len(err) == len(probs) + 1 and all(x.startswith("facemap: error: ") for x in err[:-1])
    assert "nothing was run" in err[-1]
    bad_json = inputs / "bad.jsonl"
    bad_json.write_text('{"photo": "astronaut.jpg", "text": "Hi.", "size": [160, 160], "fps": 10}\n'
                        "\n"
                        '{"photo": "astronaut.jpg", "text": "Hi.", "voice": "xx-nowhere"}\n'
                        '{"photo": "astronaut.jpg", "text": "Hi." \n'
                        '["not", "an", "object"]\n')
    with pytest.raises(JobListError) as e:
        load_jobs(bad_json)
    assert [int(p.split(":")[1]) for p in e.value.problems] == [4, 5]  # syntax first; voices once it parses
    bad_json.write_text('{"photo": "astronaut.jpg", "text": "Hi.", "voice": "xx-nowhere"}\n')
    with pytest.raises(JobListError, match=r"bad.jsonl:1: unknown espeak-ng voice 'xx-nowhere'"):
        load_jobs(bad_json)


def test_jsonl_and_csv_give_the_same_jobs(inputs):
    rows = _jobs(inputs)
    jl = load_jobs(_write_jsonl(inputs / "same.jsonl", rows))
    cols = ["photo", "text", "audio", "timeline", "voice", "rate", "size", "fps", "output"]
    lines = [",".join(cols)] + [",".join(f'"{r[c]}"' if c in r else "" for c in cols) for r in rows]
    (inputs / "same.csv").write_text("\n".join(lines) + "\n")
    cs = load_jobs(inputs / "same.csv")
    assert [j.line for j in jl] == [1, 2, 3, 4, 5, 6] and [j.line for j in cs] == [2, 3, 4, 5, 6, 7]
    strip = lambda j: {k: v for k, v in vars(j).items() if k != "line"}  # noqa: E731
    assert [strip(a) for a in jl] == [strip(b) for b in cs]
    assert jl[1].voice == "en" and jl[1].rate == 190 and jl[0].size == (160, 160) and jl[0].photo.is_absolute()
    # the default output name is the photo's stem and the line
    j = parse_jobs('{"photo": "hopper.jpg", "text": "Hi."}', base=inputs, fmt="jsonl")[0]
    assert j.output == "hopper-1.mp4" and j.kind == "speak"


def test_command_line_exit_status_summary_and_report(inputs, local_run, tmp_path):
    r = _facemap("fit", inputs / "astronaut.jpg", "-o", inputs / "astro.fit.json")
    assert r.returncode == 0, r.stderr
    jobs = _write_jsonl(inputs / "cli.jsonl", [
        {"photo": "astronaut.jpg", "text": HELLO, **SMALL, "output": "sub/one.mp4"},
        {"photo": "grey.png", "text": HELLO, **SMALL, "output": "grey.mp4"},
        {"photo": "astronaut.jpg", "fit": "astro.fit.json", "text": HELLO, **SMALL, "output": "given-fit.mp4"},
    ])
    out = tmp_path / "cli"
    r = _facemap("batch", jobs, "-o", out)
    assert r.returncode == 1 and "does not exist" in r.stderr and not out.exists()
    r = _facemap("batch", jobs, "-o", out, "--mkdir", "--workers", "1")
    assert r.returncode == 1, r.stderr  # one job failed
    summary = r.stdout.strip().splitlines()[-1]
    assert summary.startswith("batch: 3 jobs: 2 done, 1 failed in ") and "report.jsonl" in summary
    assert "cli.jsonl:2 (grey.mp4) failed: " in r.stderr and "no face found" in r.stderr
    assert (out / "sub" / "one.mp4").stat().st_size > 1000
    assert (out / "sub" / "one.mp4").stat().st_mode & 0o777 == 0o666 & ~_umask()
    report = [json.loads(x) for x in (out / "report.jsonl").read_text().splitlines()]
    assert [(x["output"], x["status"], x["fit"]) for x in report] == [
        ("sub/one.mp4", "done", "hit"), ("grey.mp4", "failed", None), ("given-fit.mp4", "done", "file")]
    assert set(report[0]) >= {"status", "output", "seconds", "error", "attempts", "job_hash"}
    # the same face from the job's own fit.json (as speak --fit): the same video as from the cache
    hello = (local_run[1] / "hello.mp4").read_bytes()
    assert (out / "given-fit.mp4").read_bytes() == hello == (out / "sub" / "one.mp4").read_bytes()
    r = _facemap("batch", jobs, "-o", out, "--resume", "--workers", "1")
    assert r.stdout.strip().splitlines()[-1].startswith("batch: 3 jobs: 0 done, 2 skipped (already made), 1 failed")
    # the report of the resumed run covers the whole job list: the made ones as skipped
    report = [json.loads(x) for x in (out / "report.jsonl").read_text().splitlines()]
    assert [(x["output"], x["status"]) for x in report] == [
        ("sub/one.mp4", "skipped"), ("grey.mp4", "failed"), ("given-fit.mp4", "skipped")]


def test_summary_plurals():
    from facemap.batch.report import Summary

    one = Summary(jobs=1, done=1, skipped=0, failed=0, seconds=2.0, fits_made=1, fit_hits=0).line("out")
    assert one.startswith("batch: 1 job: 1 done, 0 failed in 2.0 s (30.0 jobs/min); fit: 1 made, 0 from the cache")
    two = Summary(jobs=2, done=0, skipped=2, failed=0, seconds=1.0, fits_made=0, fit_hits=0).line("out")
    assert two.startswith("batch: 2 jobs: 0 done, 2 skipped (already made), 0 failed in 1.0 s; fits: 0 made")


def _umask() -> int:
    m = os.umask(0o022)
    os.umask(m)
    return m
