#!/usr/bin/env bash
# Check that a plain `pip install facemap` (the wheel, no extras) renders and speaks, and that a
# command needing an extra says which in one line.  Builds the wheel from this checkout, installs it
# into a fresh virtual environment (no system site-packages; dependencies from the package index),
# and runs the commands from outside the checkout.  The face models come from the user's cache
# (scripts/fetch_models.py), as for any install.  Slow (it installs OpenCV, SciPy ...): not part
# of scripts/test.sh.  Usage: bash scripts/check_plain_install.sh [WORKDIR]
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$PWD
PY=${PYTHON:-python3}
WORK=${1:-$(mktemp -d /tmp/facemap-plain-XXXXXX)}
mkdir -p "$WORK"
echo "plain install: building the wheel into $WORK/wheel"
"$PY" -m pip wheel -q --no-deps -w "$WORK/wheel" "$ROOT"
WHEEL=$(ls "$WORK"/wheel/facemap-*.whl)
"$PY" -m venv "$WORK/venv"
"$WORK/venv/bin/python" -m pip install -q --upgrade pip
echo "plain install: pip install $(basename "$WHEEL") (no extras)"
"$WORK/venv/bin/python" -m pip install -q "$WHEEL"
cd "$WORK"  # away from the checkout: the installed package and its data only
"$WORK/venv/bin/python" - <<'PY'
import importlib.util, sys
extras = ["pocketsphinx", "glfw", "sounddevice", "distributed", "starlette", "uvicorn"]
present = [m for m in extras if importlib.util.find_spec(m) is not None]
assert not present, f"a plain install pulled in extras' packages: {present}"
import facemap
assert "site-packages" in facemap.__file__, facemap.__file__
print(f"plain install: none of {', '.join(extras)} installed; facemap from {facemap.__file__}")
PY
cp "$ROOT/assets/faces/astronaut.jpg" face.jpg
FACEMAP="$WORK/venv/bin/facemap"
"$FACEMAP" speak face.jpg "Hello, I am speaking from a plain install." -o hello.mp4
"$FACEMAP" render face.jpg -o still.png
"$WORK/venv/bin/python" - <<'PY'
from facemap.video.export import probe
info = probe("hello.mp4")
v, a = info["video"], info["audio"]
assert v["frames"] > 25 and a["duration"] > 1.0, info
print(f"plain install: speak wrote hello.mp4: {v['frames']} frames {v['width']}x{v['height']}, "
      f"{a['duration']:.2f} s of sound; render wrote still.png")
PY
"$WORK/venv/bin/python" -c "import wave, numpy as np; w = wave.open('tone.wav', 'wb'); w.setnchannels(1); \
w.setsampwidth(2); w.setframerate(16000); w.writeframes((3000 * np.sin(np.arange(16000) * 0.1)).astype('<i2').tobytes())"
check_extra() {  # COMMAND... : fails with one line naming the extra
  local want=$1; shift
  set +e
  err=$("$FACEMAP" "$@" 2>&1 >/dev/null)
  rc=$?
  set -e
  if [ "$rc" = 0 ] || [ "$(printf '%s\n' "$err" | wc -l)" != 1 ] || ! grep -q "'$want' extra: pip install 'facemap\[$want\]'" <<<"$err"; then
    echo "plain install: FAILED: facemap $* (rc $rc):" >&2; printf '%s\n' "$err" >&2; exit 1
  fi
  echo "plain install: facemap $* -> $err"
}
check_extra recognition phonemes --audio tone.wav -o cues.tsv
check_extra web kiosk face.jpg --headless --no-sound --port 0
echo "plain install: OK ($WORK)"
