"""Optional parts: a command that needs a missing extra says which, in one line (exit 1).

The plain install itself (the wheel without extras, in a fresh environment) is checked by
``scripts/check_plain_install.sh``; here an extra's package is made unimportable in a fresh
interpreter (``sys.modules[name] = None``: its import fails as a missing package's does).
"""

from __future__ import annotations

import subprocess
import sys
import wave
from pathlib import Path

import numpy as np
import pytest

from facemap.extras import EXTRAS, MissingExtra, missing_extra, require

ROOT = Path(__file__).resolve().parents[1]


def test_missing_extra_names_the_extra_and_how_to_install_it():
    e = missing_extra(ModuleNotFoundError("No module named 'glfw'", name="glfw"))
    assert isinstance(e, MissingExtra) and e.extra == "live"
    assert str(e) == "a window needs the 'live' extra: pip install 'facemap[live]'"
    assert missing_extra(ModuleNotFoundError(name="pocketsphinx.model")).extra == "recognition"
    assert missing_extra(ModuleNotFoundError(name="numpy")) is None  # the core is not an extra
    assert {extra for extra, _ in EXTRAS.values()} == {"recognition", "live", "cluster", "web"}
    with pytest.raises(ValueError, match="one of the optional modules"):
        require("json")


def _cli_without(module: str, argv: list[str], cwd: Path) -> subprocess.CompletedProcess:
    code = (f"import sys; sys.modules[{module!r}] = None\n"
            "from facemap.cli.main import main\n"
            f"sys.exit(main({argv!r}))")
    return subprocess.run([sys.executable, "-c", code], cwd=cwd, capture_output=True, text=True, timeout=300,
                          env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin", "HOME": str(Path.home())})


def test_recognition_without_pocketsphinx_is_one_line(tmp_path):
    with wave.open(str(tmp_path / "tone.wav"), "wb") as w:
        w.setnchannels(1)
        w.setsampwidth(2)
        w.setframerate(16000)
        w.writeframes((3000 * np.sin(np.arange(16000) * 0.1)).astype("<i2").tobytes())
    r = _cli_without("pocketsphinx", ["phonemes", "--audio", "tone.wav", "-o", "cues.tsv"], tmp_path)
    assert r.returncode == 1, r.stderr
    assert r.stderr == ("facemap: error: speech recognition needs the 'recognition' extra: "
                        "pip install 'facemap[recognition]'\n")
    assert not (tmp_path / "cues.tsv").exists()


def test_kiosk_server_without_uvicorn_is_one_line(tmp_path):
    import shutil

    shutil.copy(ROOT / "assets" / "faces" / "astronaut.jpg", tmp_path / "face.jpg")
    r = _cli_without("uvicorn", ["kiosk", "face.jpg", "--headless", "--no-sound", "--port", "0"], tmp_path)
    assert r.returncode == 1, r.stderr
    assert r.stderr == "facemap: error: the kiosk's HTTP server needs the 'web' extra: pip install 'facemap[web]'\n"
