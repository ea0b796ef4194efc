"""The fit cache: a photo is fitted once; a changed photo, options or --refit fit again."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from facemap.store.fitcache import cached_fit, fit_key, photo_digest, sidecar_path
from facemap.store.fitfile import load_fit
from facemap.mapping.fitting import FitConfig

ROOT = Path(__file__).resolve().parents[1]
PHOTO = ROOT / "assets" / "faces" / "astronaut.jpg"


@pytest.fixture
def photo(tmp_path):
    p = tmp_path / "face.jpg"
    shutil.copy(PHOTO, p)
    return p


def test_second_call_loads_the_stored_fit(photo, tmp_path):
    cache = tmp_path / "cache"
    a = cached_fit(photo, directory=cache, quiet=True)
    assert not a.hit and a.path.is_file() and a.path.parent == cache
    b = cached_fit(photo, directory=cache, quiet=True)
    assert b.hit and b.path == a.path
    # the first call returns the fit as stored, so the first command's video is every later one's
    np.testing.assert_array_equal(b.fit.nodes, a.fit.nodes)
    assert b.fit.source["photo_sha256"] == photo_digest(photo) == a.digest
    # --refit fits again (the fit is deterministic, so the nodes agree) and replaces the stored one
    c = cached_fit(photo, directory=cache, refit=True, quiet=True)
    assert not c.hit and c.path == a.path
    np.testing.assert_allclose(c.fit.nodes, a.fit.nodes, atol=1e-3)


def test_a_changed_photo_or_options_are_fitted_again(photo, tmp_path):
    cache = tmp_path / "cache"
    a = cached_fit(photo, directory=cache, quiet=True)
    # the same name with other content: a new key, a new fit
    import cv2

    img = cv2.imread(str(photo))
    cv2.imwrite(str(photo), cv2.flip(img, 1))
    b = cached_fit(photo, directory=cache, quiet=True)
    assert not b.hit and b.path != a.path
    # the face is mirrored, so the fitted nodes mirror too (about the photo's vertical centre line)
    w = img.shape[1]
    mirrored_nose = w - a.fit.nodes[a.fit.wireframe.group("nose"), 0]
    assert abs(np.median(b.fit.nodes[b.fit.wireframe.group("nose"), 0] - mirrored_nose)) < 6.0
    # other fit options never share a key
    d = photo_digest(photo)
    assert fit_key(d) != fit_key(d, FitConfig(register=False))
    assert fit_key(d) == fit_key(d, FitConfig())


def test_a_sidecar_fit_is_used_only_for_its_own_photo(photo, tmp_path):
    cache = tmp_path / "cache"
    r = subprocess.run([sys.executable, "-m", "facemap", "fit", str(photo), "-o", str(sidecar_path(photo)),
                        "--no-register"], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    side = load_fit(sidecar_path(photo))
    assert side.source["photo_sha256"] == photo_digest(photo) and not side.registered
    c = cached_fit(photo, directory=cache, quiet=True)
    assert c.hit and c.path == sidecar_path(photo) and not c.fit.registered
    # a sidecar of another photo (same size) is not taken for this one
    d = json.loads(sidecar_path(photo).read_text())
    d["source"]["photo_sha256"] = "0" * 64
    sidecar_path(photo).write_text(json.dumps(d))
    c = cached_fit(photo, directory=cache, quiet=True)
    assert not c.hit and c.fit.registered and c.path.parent == cache


def test_an_unwritable_cache_still_fits(photo, tmp_path, capsys):
    blocker = tmp_path / "not-a-dir"
    blocker.write_text("x")  # a file where the cache directory should be
    c = cached_fit(photo, directory=blocker / "fits", quiet=True)
    assert not c.hit and c.path is None and c.fit.wireframe.n_nodes > 0
    assert "cannot store the fit" in capsys.readouterr().err


def test_speak_twice_fits_once(tmp_path):
    """The CLI's second run on a photo loads the stored fit (its fit.json's mtime is unchanged)."""
    import os

    env = dict(os.environ, FACEMAP_CACHE=str(tmp_path / "cache"))
    cmd = [sys.executable, "-m", "facemap", "render", str(PHOTO), "-o", str(tmp_path / "a.png"), "--size", "128x128"]
    assert subprocess.run(cmd, env=env, capture_output=True, cwd=ROOT).returncode == 0
    (stored,) = (tmp_path / "cache" / "fits").glob("*.json")
    first = stored.stat().st_mtime_ns
    assert subprocess.run(cmd, env=env, capture_output=True, cwd=ROOT).returncode == 0
    assert stored.stat().st_mtime_ns == first
    assert subprocess.run(cmd + ["--refit"], env=env, capture_output=True, cwd=ROOT).returncode == 0
    assert stored.stat().st_mtime_ns != first
