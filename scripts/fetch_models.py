"""Fetch the three MediaPipe networks that ``facemap.mapping.detect_mesh`` and ``facemap.mapping.iris`` run.

Run ``python scripts/fetch_models.py [--dest DIR]`` once after installing.  It

1. downloads the ``mediapipe==0.10.21`` wheel from PyPI with pip
   (``pip download --no-deps --only-binary=:all:``, about 35 MB, into a
   temporary folder that is removed afterwards);
2. takes out of it only ``face_detection_short_range.tflite`` (BlazeFace),
   ``face_landmark.tflite`` (Face Mesh) and ``iris_landmark.tflite`` (MediaPipe
   Iris), plus the wheel's Apache-2.0 LICENSE;
3. checks each model against the SHA-256 pinned in ``facemap/mapping/models.py`` and
   writes it atomically (temporary file in the destination, then rename), so
   an interrupted run never leaves a half-written model behind;
4. writes a NOTICE naming where the files came from.

It is idempotent: models already present with the right hash are left alone
and nothing is downloaded.  The destination defaults to
``facemap._paths.model_dir()`` (``$FACEMAP_MODELS`` or
``~/.cache/facemap/models``).  ``--wheel PATH`` uses an already downloaded
wheel instead of pip (for machines without network access).

On any failure it prints what went wrong and exits with status 1.

The models are MediaPipe's (Copyright Google LLC, Apache License 2.0); see
Bazarevsky et al. 2019 (BlazeFace), Kartynnik et al. 2019 (Face Mesh) and
Ablavatski et al. 2020 (Iris).
"""

from __future__ import annotations

import argparse
import hashlib
import os
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    # Run from a checkout without installing: `python scripts/fetch_models.py`.
    sys.path.insert(0, str(ROOT))

from facemap._paths import model_dir  # noqa: E402
from facemap.mapping.models import (  # noqa: E402
    LICENSE_MEMBER,
    MEDIAPIPE_VERSION,
    MODEL_FILES,
    WHEEL_MEMBERS,
    missing_models,
)

# The models inside are the same in every platform's wheel, but asking pip for
# one fixed wheel (whatever Python or OS runs this script) means the download
# always exists and always holds exactly the pinned bytes.
PIP_TARGET = [
    "--platform", "manylinux_2_28_x86_64",
    "--python-version", "3.11",
    "--implementation", "cp",
    "--abi", "cp311",
]

NOTICE = f"""\
These files were taken unmodified from the MediaPipe Python wheel
mediapipe=={MEDIAPIPE_VERSION} (https://pypi.org/project/mediapipe/{MEDIAPIPE_VERSION}/,
https://github.com/google-ai-edge/mediapipe) by facemap's scripts/fetch_models.py:

{{members}}

MediaPipe is Copyright The MediaPipe Authors / Google LLC and is licensed
under the Apache License, Version 2.0; the licence text, as shipped in the
wheel ({LICENSE_MEMBER}), is in the file LICENSE next to this NOTICE.

References: Bazarevsky et al. 2019, "BlazeFace: Sub-millisecond Neural Face
Detection on Mobile GPUs"; Kartynnik et al. 2019, "Real-time Facial Surface
Geometry from Monocular Video on Mobile GPUs"; Ablavatski et al. 2020,
"Real-time Pupil Tracking from Monocular Video for Digital Puppetry".
"""


_UMASK = os.umask(0o022)
os.umask(_UMASK)


class FetchError(Exception):
    """A step failed; the message says which and why."""


def _write_atomic(dest: Path, data: bytes) -> None:
    # Same folder as the target so os.replace is a rename on one file system.
    fd, tmp = tempfile.mkstemp(prefix=f".{dest.name}.", suffix=".part", dir=dest.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        # mkstemp makes the file private (0600); models and notices are meant
        # to be readable like any file the user creates.
        os.chmod(tmp, 0o666 & ~_UMASK)
        os.replace(tmp, dest)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def download_wheel(workdir: Path) -> Path:
    """Download the pinned MediaPipe wheel into `workdir` with pip; its path."""
    cmd = [
        sys.executable, "-m", "pip", "download", "--no-deps", "--only-binary=:all:",
        *PIP_TARGET, "--disable-pip-version-check", "-d", str(workdir),
        f"mediapipe=={MEDIAPIPE_VERSION}",
    ]
    print(f"downloading mediapipe=={MEDIAPIPE_VERSION} (about 35 MB) with pip ...", flush=True)
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True)
    except OSError as exc:
        raise FetchError(f"could not run pip ({exc})") from exc
    if proc.returncode != 0:
        tail = "\n".join((proc.stderr or proc.stdout).strip().splitlines()[-8:])
        raise FetchError(
            f"pip could not download mediapipe=={MEDIAPIPE_VERSION} (exit {proc.returncode}). "
            "Is PyPI reachable (proxy settings, network)? pip said:\n" + tail
        )
    wheels = sorted(workdir.glob("mediapipe-*.whl"))
    if not wheels:
        raise FetchError(f"pip reported success but left no mediapipe wheel in {workdir}")
    return wheels[0]


def extract(wheel: Path, dest: Path) -> list[str]:
    """Copy the models, LICENSE and NOTICE from `wheel` into `dest`; names written."""
    try:
        zf = zipfile.ZipFile(wheel)
    except (OSError, zipfile.BadZipFile) as exc:
        raise FetchError(f"{wheel} is not a readable wheel ({exc})") from exc
    written = []
    with zf:
        names = set(zf.namelist())
        for name, member in WHEEL_MEMBERS.items():
            filename, sha = MODEL_FILES[name]
            if member not in names:
                raise FetchError(f"{wheel.name} has no {member}; is it mediapipe {MEDIAPIPE_VERSION}?")
            data = zf.read(member)
            got = hashlib.sha256(data).hexdigest()
            if got != sha:
                raise FetchError(
                    f"{member} in {wheel.name} has SHA-256 {got}, but facemap/mapping/models.py pins {sha}; "
                    "refusing to install a model facemap was not validated with"
                )
            _write_atomic(dest / filename, data)
            written.append(filename)
        if LICENSE_MEMBER not in names:
            raise FetchError(f"{wheel.name} has no {LICENSE_MEMBER}")
        _write_atomic(dest / "LICENSE", zf.read(LICENSE_MEMBER))
        written.append("LICENSE")
    members = "\n".join(
        f"  {MODEL_FILES[n][0]}  <-  {m}\n    sha256 {MODEL_FILES[n][1]}" for n, m in WHEEL_MEMBERS.items()
    )
    _write_atomic(dest / "NOTICE", NOTICE.format(members=members).encode())
    written.append("NOTICE")
    return written


def fetch(dest: Path, wheel: Path | None = None, *, force: bool = False) -> bool:
    """Make sure `dest` holds the verified models; True if anything was written."""
    dest = Path(dest)
    if not force and not missing_models(dest) and (dest / "LICENSE").is_file() and (dest / "NOTICE").is_file():
        return False
    try:
        dest.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise FetchError(f"cannot create {dest} ({exc.strerror or exc})") from exc
    if wheel is not None:
        if not Path(wheel).is_file():
            raise FetchError(f"--wheel {wheel} does not exist")
        extract(Path(wheel), dest)
    else:
        with tempfile.TemporaryDirectory(prefix="facemap-fetch-") as tmp:
            extract(download_wheel(Path(tmp)), dest)
    problems = missing_models(dest)
    if problems:  # only if something rewrote the files under us
        raise FetchError("after writing, " + "; ".join(problems.values()))
    return True


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point; returns the exit status (0 ok, 1 failure)."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--dest", type=Path, default=None,
                    help="folder for the models (default: $FACEMAP_MODELS or ~/.cache/facemap/models)")
    ap.add_argument("--wheel", type=Path, default=None,
                    help=f"use this already downloaded mediapipe {MEDIAPIPE_VERSION} wheel instead of pip")
    ap.add_argument("--force", action="store_true", help="rewrite the files even if they are already there")
    args = ap.parse_args(argv)
    dest = args.dest if args.dest is not None else model_dir()
    try:
        changed = fetch(dest, args.wheel, force=args.force)
    except FetchError as exc:
        print(f"fetch_models: error: {exc}", file=sys.stderr)
        return 1
    except OSError as exc:
        print(f"fetch_models: error: cannot write to {dest}: {exc}", file=sys.stderr)
        return 1
    if changed:
        print(f"models installed and verified in {dest}")
    else:
        print(f"models already present and verified in {dest}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
