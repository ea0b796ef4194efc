"""The whole pipeline on every face we have: the fetched corpus's 40 stills and the six development faces.

One line per photo:

``found``    facemap's detector (the default fit's) finds a face;
``dlib``     dlib's HOG frontal detector (upsampled once) finds one;
``fitted``   the default :func:`facemap.mapping.fitting.fit` succeeds;
``folds``    skin + surround triangles with non-positive signed area at rest
             (:func:`facemap.types.signed_areas`); 0 is fold-free;
``rig``      :class:`facemap.rig.Rig` builds on the fit (re-tiled to the photo, as the tests do);
``speak``, ``sheet``  a real ``facemap speak PHOTO "Hello there." -o x.mp4 --size 256x256`` and
             ``facemap sheet PHOTO -o s.png`` exit 0, run as subprocesses (``--fast`` skips them);
             the photo *animates* when both do;
``gaze%``    percentage of the eye-opening pixels (both eyes, polygons of the rest nodes) whose
             colour changes by more than 10/255 in some channel between the rest pose and
             ``gaze_x=1``, rendered offscreen; the gaze *moves* above 5 %;
``nme68``    NME of the fit's 68 iBUG nodes against dlib's 68-point shape predictor
             (mean point distance / distance of points 36 and 45), where dlib finds the face;
``fit_ms``   the default fit, warm, in process, best of ``--repeat``;
``error``    the first failure's last line, with its kind: ``internal`` (an exception the code did
             not mean to raise: an uncaught traceback, a signal, or an error raised inside a library
             such as numpy rather than by facemap's own code) or ``refusal`` (facemap's own error
             for input it will not take, e.g. no face found).

A summary follows, over the photos in which dlib sees a face (the ones a user would expect to work).

dlib comes from ``pip install 'facemap[bench]'`` (``dlib-bin``, ``face-recognition-models``); without it
the dlib and NME columns are left empty and the script says so.

``--tree DIR`` measures another checkout (e.g. the baseline before a change): its ``facemap`` is
imported and its ``facemap`` commands run (``PYTHONPATH=DIR``); by default the ``facemap`` that
``PYTHONPATH`` gives, else this checkout's.

Run: ``python bench/corpus.py [--only NAME[,NAME]] [--fast] [--json OUT] [--tree DIR]``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
import traceback
from dataclasses import asdict, dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: Eye pixels count as changed above this difference (0..255, any channel); gaze moves above MOVES_PCT.
GAZE_THRESHOLD = 10
MOVES_PCT = 5.0
SUBPROCESS_TIMEOUT_S = 600


@dataclass
class Row:
    """One photo's results; ``None`` where a step was not reached or not measured."""

    name: str
    found: bool | None = None
    dlib: bool | None = None
    fitted: bool | None = None
    folds: int | None = None
    rig: bool | None = None
    speak: bool | None = None
    sheet: bool | None = None
    gaze_pct: float | None = None
    nme68: float | None = None
    fit_ms: float | None = None
    error: str | None = None
    error_kind: str | None = None
    notes: list[str] = field(default_factory=list)

    @property
    def animates(self) -> bool | None:
        if self.speak is None or self.sheet is None:
            return None
        return self.speak and self.sheet


def _set_tree(tree: Path | None) -> Path:
    """Put `tree` first on sys.path (or this checkout last, so PYTHONPATH wins); the tree imported."""
    here = Path(__file__).resolve().parent
    # bench/ itself is sys.path[0] when run as a script, and bench/render.py would shadow the render package.
    sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != here]
    if tree is not None:
        sys.path.insert(0, str(tree))
    elif str(ROOT) not in sys.path:
        sys.path.append(str(ROOT))
    import facemap

    return Path(facemap.__file__).resolve().parents[1]


def _dlib_module():
    """bench/_dlib.py, loaded by its path (bench/ is off sys.path here: its render.py would shadow render)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("bench_dlib", Path(__file__).resolve().parent / "_dlib.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _dlib():
    """(detector, shape predictor) or None, with the one-line how-to on stderr."""
    models = _dlib_module().dlib_models()
    if models is None:
        print("bench/corpus.py: dlib is not installed (pip install 'facemap[bench]', i.e. dlib-bin and "
              "face-recognition-models); the dlib and nme68 columns are left empty", file=sys.stderr)
    return models


def faces(only: set[str] | None, workdir: Path):
    """[(name, photo path, BGR image)]: the corpus's stills, then the six development faces."""
    import cv2
    import matplotlib.cbook
    import skimage.data

    try:
        from facemap._paths import corpus_dir
    except ImportError:  # a tree from before corpus_dir(): the same rule, here
        def corpus_dir() -> Path:
            env = os.environ.get("FACEMAP_CORPUS")
            cache = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
            return Path(env) if env else cache / "facemap" / "corpus"

    manifest = ROOT / "scripts" / "faces.sha256"
    names = [line.split("  ", 1)[1] for line in manifest.read_text().splitlines() if line.strip()]
    stills = [corpus_dir() / n for n in names if n != "franck.mp4"]
    missing = [p for p in stills if not p.is_file()]
    if missing:
        raise SystemExit(f"bench/corpus.py: the face corpus is not in {corpus_dir()} ({missing[0].name} absent); "
                         "run scripts/fetch_faces.py")
    astronaut = workdir / "astronaut.png"
    cv2.imwrite(str(astronaut), cv2.cvtColor(skimage.data.astronaut(), cv2.COLOR_RGB2BGR))
    dev = [astronaut, Path(matplotlib.cbook.get_sample_data("grace_hopper.jpg", asfileobj=False))]
    dev += [ROOT / "tests" / "data" / f"{n}.jpg" for n in ("biden", "biden2", "obama", "obama2")]
    out = []
    for p in [*stills, *dev]:
        name = p.stem if p in dev else p.name
        if only is not None and name not in only and p.name not in only:
            continue
        img = cv2.imread(str(p))
        if img is None:
            raise SystemExit(f"bench/corpus.py: cannot read {p}")
        out.append((name, p, img))
    return out


def _kind_of(exc: BaseException, tree: Path) -> str:
    """``refusal`` for facemap's own errors (FacemapError, or a ValueError raised by its code), else ``internal``.

    An error re-raised from another (``raise FacemapError(str(e)) from None`` keeps the original
    as ``__context__``) is judged by the original at the root of the chain.
    """
    from facemap.errors import FacemapError

    seen = {id(exc)}
    while (inner := exc.__cause__ or exc.__context__) is not None and id(inner) not in seen:
        seen.add(id(inner))
        exc = inner
    if isinstance(exc, FacemapError):
        return "refusal"
    tb = traceback.extract_tb(exc.__traceback__)
    where = Path(tb[-1].filename).resolve() if tb else None
    ours = where is not None and any(where.is_relative_to(tree / d) for d in ("facemap", "render"))
    return "refusal" if isinstance(exc, ValueError) and ours else "internal"


def _one_line(exc: BaseException) -> str:
    return f"{type(exc).__name__}: {' '.join(str(exc).split())}"


def _fail(row: Row, step: str, msg: str, kind: str) -> None:
    if row.error is None:
        row.error, row.error_kind = f"{step}: {msg}", kind


def gaze_change(ctx, img, wf, rig) -> float:
    """Percentage of eye-opening pixels changed by more than GAZE_THRESHOLD between rest and gaze_x=1."""
    import numpy as np

    from facemap.rig.control import controls
    from facemap.quality import polygon_mask
    from render.offscreen import OffscreenRenderer

    try:  # the irises the commands use (MediaPipe's iris model); a tree without it finds its own
        import warnings

        from facemap.mapping.iris import irises_for

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # a face with closed or hidden eyes: its gaze is off
            kw = {"irises": irises_for(img, wf)}
    except ImportError:
        kw = {}
    with OffscreenRenderer(img, wf, context=ctx, **kw) as r:
        rest = r.render(rig.pose(controls()))[..., :3].astype(np.int16)
        look = r.render(rig.pose(controls(gaze_x=1.0)))[..., :3].astype(np.int16)
    ctx.make_current()
    mask = np.zeros(img.shape[:2], bool)
    for side in ("l", "r"):
        mask |= polygon_mask(wf.nodes[wf.group(f"eye_{side}_opening")], img.shape[:2])
    if not mask.any():
        return 0.0
    changed = np.abs(look - rest).max(axis=2) > GAZE_THRESHOLD
    return 100.0 * float(changed[mask].mean())


def run_command(argv: list[str], tree: Path, cache: Path, cwd: Path) -> tuple[bool, str, str]:
    """Run ``facemap ARGV`` from `tree` as a subprocess: (ok, last stderr line, kind of failure)."""
    env = {**os.environ, "PYTHONPATH": str(tree), "FACEMAP_CACHE": str(cache)}
    try:
        p = subprocess.run([sys.executable, "-m", "facemap", *argv], cwd=cwd, env=env, capture_output=True,
                           text=True, timeout=SUBPROCESS_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        return False, f"timed out after {SUBPROCESS_TIMEOUT_S} s", "internal"
    if p.returncode == 0:
        return True, "", ""
    lines = [ln for ln in p.stderr.strip().splitlines() if ln.strip()] or [f"exit {p.returncode}, no output"]
    last = lines[-1].strip()
    if "Traceback (most recent call last)" in p.stderr or p.returncode not in (1, 2):
        return False, last, "internal"
    return False, last, "refusal"


def _reclassify(argv: list[str], last: str, tree: Path, cache: Path, cwd: Path) -> str:
    """Re-run a failed command's handler in process, unguarded, to see where its error was raised."""
    from facemap.cli.main import build_parser

    old = os.environ.get("FACEMAP_CACHE")
    os.environ["FACEMAP_CACHE"] = str(cache)
    here = os.getcwd()
    try:
        os.chdir(cwd)
        args = build_parser().parse_args(argv)
        args.func(args)
    except BaseException as exc:  # noqa: BLE001 - classifying whatever it was
        if " ".join(str(exc).split()) in last:
            return _kind_of(exc, tree)
        return "refusal"
    finally:
        os.chdir(here)
        if old is None:
            os.environ.pop("FACEMAP_CACHE", None)
        else:
            os.environ["FACEMAP_CACHE"] = old
    return "refusal"  # did not fail in process: keep the subprocess's plain error line


def measure(name, path, img, *, tree, dlib_models, ctx, repeat, fast, workdir) -> Row:
    import numpy as np

    from facemap.mapping.detect import detect
    from facemap.mapping.features import nme
    from facemap.mapping.fitting import FitConfig, fit
    from facemap.rig import Rig
    from facemap.types import signed_areas
    from facemap.wireframe import retile_surround

    row = Row(name)
    h, w = img.shape[:2]
    try:
        detect(img, detector=FitConfig().detector)
        row.found = True
    except Exception as exc:  # noqa: BLE001
        row.found = False
        row.notes.append(f"detect: {_one_line(exc)}")
    truth = None
    if dlib_models is not None:
        truth = _dlib_module().dlib_landmarks(dlib_models, img)
        row.dlib = truth is not None
    f = None
    try:
        f = fit(img)
        row.fitted = True
    except Exception as exc:  # noqa: BLE001
        row.fitted = False
        _fail(row, "fit", _one_line(exc), _kind_of(exc, tree))
    rig = wf = None
    if f is not None:
        ts = []
        for _ in range(repeat):
            t0 = time.perf_counter()
            fit(img)
            ts.append((time.perf_counter() - t0) * 1000.0)
        row.fit_ms = round(min(ts), 1)
        if truth is not None:
            row.nme68 = round(nme(f.ibug68, truth), 4)
        wf = retile_surround(f.wireframe, w, h)
        tri = np.concatenate([wf.layers["skin"], wf.layers["surround"]])
        row.folds = int((signed_areas(wf.nodes, wf.triangles[tri]) <= 0).sum())
        try:
            rig = Rig(wf)
            row.rig = True
        except Exception as exc:  # noqa: BLE001
            row.rig = False
            _fail(row, "rig", _one_line(exc), _kind_of(exc, tree))
    if rig is not None and ctx is not None:
        try:
            row.gaze_pct = round(gaze_change(ctx, img, wf, rig), 1)
        except Exception as exc:  # noqa: BLE001
            _fail(row, "gaze render", _one_line(exc), _kind_of(exc, tree))
    if not fast:
        cache = workdir / "cache" / name
        out = workdir / "out" / name
        out.mkdir(parents=True, exist_ok=True)
        for step, argv in (("speak", ["speak", str(path), "Hello there.", "-o", "x.mp4", "--size", "256x256"]),
                           ("sheet", ["sheet", str(path), "-o", "s.png"])):
            ok, last, kind = run_command(argv, tree, cache, out)
            setattr(row, step, ok)
            if not ok:
                if kind == "refusal":
                    kind = _reclassify(argv, last, tree, cache, out)
                row.notes.append(f"facemap {step}: [{kind}] {last}")
                _fail(row, f"facemap {step}", last, kind)
    return row


def _fmt(v, width, spec=""):
    if v is None:
        s = "-"
    elif isinstance(v, bool):
        s = "yes" if v else "NO"
    else:
        s = format(v, spec)
    return s.rjust(width)


HEADER = (f"{'name':38s} {'found':>5s} {'dlib':>4s} {'fitted':>6s} {'folds':>5s} {'rig':>3s} {'speak':>5s} "
          f"{'sheet':>5s} {'gaze%':>6s} {'nme68':>6s} {'fit_ms':>7s}  error")


def line(r: Row) -> str:
    err = f"[{r.error_kind}] {r.error}" if r.error else ""
    return (f"{r.name:38s} {_fmt(r.found, 5)} {_fmt(r.dlib, 4)} {_fmt(r.fitted, 6)} {_fmt(r.folds, 5)} "
            f"{_fmt(r.rig, 3)} {_fmt(r.speak, 5)} {_fmt(r.sheet, 5)} {_fmt(r.gaze_pct, 6, '.1f')} "
            f"{_fmt(r.nme68, 6, '.3f')} {_fmt(r.fit_ms, 7, '.0f')}  {err}")


def _pct(n: int, of: int) -> str:
    return f"{n} ({100.0 * n / of:.0f} %)" if of else f"{n}"


def summary(label: str, rows: list[Row], fast: bool) -> str:
    """Counts over `rows`, and over those dlib finds a face in (all of them without dlib)."""
    import numpy as np

    n = len(rows)
    have_dlib = any(r.dlib is not None for r in rows)
    base = [r for r in rows if r.dlib] if have_dlib else rows
    nb = len(base)
    found = sum(bool(r.found) for r in rows)
    head = f"{label}: {n} photos, facemap finds {found}; "
    head += f"dlib finds {nb}; of those " if have_dlib else "(no dlib) of all "
    parts = [f"found {_pct(sum(bool(r.found) for r in base), nb)}",
             f"fitted {_pct(sum(bool(r.fitted) for r in base), nb)}",
             f"fold-free {_pct(sum(r.folds == 0 for r in base), nb)}",
             f"rig builds {_pct(sum(bool(r.rig) for r in base), nb)}"]
    if not fast:
        parts.append(f"animate {_pct(sum(bool(r.animates) for r in base), nb)}")
    parts.append(f"gaze moves {_pct(sum(r.gaze_pct is not None and r.gaze_pct > MOVES_PCT for r in base), nb)}")
    for kind in ("internal", "refusal"):
        k_base, k_all = sum(r.error_kind == kind for r in base), sum(r.error_kind == kind for r in rows)
        word = "internal errors" if kind == "internal" else "refusals"
        parts.append(f"{word} {k_base}" + (f" ({k_all} in all {n})" if k_all != k_base else ""))
    nmes = [r.nme68 for r in base if r.nme68 is not None]
    if nmes:
        parts.append(f"NME68 median {np.median(nmes):.3f} (max {max(nmes):.3f})")
    times = [r.fit_ms for r in base if r.fit_ms is not None]
    if times:
        parts.append(f"fit median {np.median(times):.0f} ms")
    return head + ", ".join(parts)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--only", default=None, help="comma-separated names (audrey.jpg or audrey, obama, astronaut, ...)")
    ap.add_argument("--json", type=Path, default=None, help="also write the rows as JSON here")
    ap.add_argument("--fast", action="store_true", help="skip the speak and sheet subprocesses")
    ap.add_argument("--repeat", type=int, default=3, help="fit timing repeats per photo (best reported)")
    ap.add_argument("--tree", type=Path, default=None, help="checkout whose facemap to measure (default: PYTHONPATH's)")
    args = ap.parse_args(argv)
    if args.repeat < 1:
        ap.error("--repeat must be at least 1")
    if args.tree is not None and not (args.tree / "facemap" / "__init__.py").is_file():
        ap.error(f"--tree {args.tree} has no facemap package")
    tree = _set_tree(args.tree.resolve() if args.tree else None)
    only = {s.strip() for s in args.only.split(",") if s.strip()} if args.only else None
    dlib_models = _dlib()

    from render.context import create_offscreen

    ctx = create_offscreen(None)
    rows = []
    with tempfile.TemporaryDirectory(prefix="facemap-bench-corpus-") as tmp:
        work = Path(tmp)
        items = faces(only, work)
        if not items:
            raise SystemExit(f"bench/corpus.py: --only {args.only} matches no photo")
        print(f"# facemap from {tree}; {len(items)} photos; dlib {'yes' if dlib_models else 'absent'}; "
              f"{'--fast (no speak/sheet)' if args.fast else 'speak + sheet as subprocesses'}", flush=True)
        print(HEADER, flush=True)
        for name, path, img in items:
            r = measure(name, path, img, tree=tree, dlib_models=dlib_models, ctx=ctx, repeat=args.repeat,
                        fast=args.fast, workdir=work)
            rows.append(r)
            print(line(r), flush=True)
    ctx.release()
    dev_names = {"astronaut", "grace_hopper", "biden", "biden2", "obama", "obama2"}
    corpus = [r for r in rows if r.name not in dev_names]
    dev = [r for r in rows if r.name in dev_names]
    print()
    if corpus:
        print(summary("corpus", corpus, args.fast))
    if dev:
        print(summary("development faces", dev, args.fast))
    if args.json is not None:
        payload = {"tree": str(tree), "fast": args.fast, "gaze_threshold": GAZE_THRESHOLD, "moves_pct": MOVES_PCT,
                   "rows": [{**asdict(r), "animates": r.animates} for r in rows]}
        args.json.write_text(json.dumps(payload, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
