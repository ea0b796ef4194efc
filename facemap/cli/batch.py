"""``facemap batch``: many videos from a job list (wiring only; the work is ``facemap.batch``)."""

from __future__ import annotations

import argparse
import sys

from ..errors import UsageError


def _workers(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        n = 0
    if not 1 <= n <= 1024:
        raise argparse.ArgumentTypeError(f"--workers must be a whole number 1-1024, got {text!r}")
    return n


def add_commands(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("batch", help="many videos from a job list (JSON Lines or CSV), locally or on Dask",
                       description="Make one video per job of JOBS (JSON Lines or CSV: photo, text | audio "
                                   "[transcript] | timeline [audio], voice, rate, size, fps, output ...) into "
                                   "OUTDIR, each as 'facemap speak/lipsync/animate' makes it. Every job is "
                                   "checked first; OUTDIR/report.jsonl records each job.")
    p.add_argument("jobs", help="job list, .jsonl or .csv")
    p.add_argument("-o", "--output", dest="outdir", required=True, metavar="OUTDIR", help="output directory")
    p.add_argument("--workers", type=_workers, help="local worker processes (default: the number of cores)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="run on the Dask cluster of this scheduler, e.g. tcp://10.0.0.5:8786 "
                        "(needs pip install 'facemap[cluster]')")
    p.add_argument("--resume", action="store_true",
                   help="skip jobs whose video an earlier run made from the same job")
    p.add_argument("--mkdir", action="store_true", help="create OUTDIR if it is missing")
    p.set_defaults(func=_cmd_batch)


def _cmd_batch(args) -> int:
    from ..batch import BatchConfig, JobListError, load_jobs, run_batch
    from ..files import check_output

    if args.workers is not None and args.scheduler:
        raise UsageError("--workers is for the local pool; with --scheduler the cluster's workers run the jobs")
    config = BatchConfig(workers=args.workers, scheduler=args.scheduler, resume=args.resume)
    try:
        jobs = load_jobs(args.jobs)  # every problem of every job, before anything is made or written
    except JobListError as e:
        if len(e.problems) == 1:  # one line, as the other commands' errors
            print(f"facemap: error: {' '.join(e.problems[0].split())}; nothing was run", file=sys.stderr)
            return 1
        for problem in e.problems:  # one line each
            print(f"facemap: error: {' '.join(problem.split())}", file=sys.stderr)
        print(f"facemap: {len(e.problems)} problems in {args.jobs}; nothing was run", file=sys.stderr)
        return 1
    outdir = check_output(args.outdir, directory=True, mkdir=args.mkdir)
    if not outdir.exists():
        if not args.mkdir:
            from ..files import OutputError

            raise OutputError(f"{outdir}: the output directory does not exist (create it, or give --mkdir)")
        outdir.mkdir()
    result = run_batch(jobs, outdir, config)
    for r in result.records:
        if r.status == "failed":
            print(f"facemap: job {args.jobs}:{r.line} ({r.output}) failed: {r.error}", file=sys.stderr)
    print(result.summary.line(outdir))
    return 1 if result.summary.failed else 0
