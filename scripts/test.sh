#!/usr/bin/env bash
# Set up (scripts/setup.sh), run the checks, then the whole test suite; any finding fails the run.
#   ruff   pyflakes and bugbear rules ([tool.ruff] in pyproject.toml)
#   mypy   the public API and the data types between stages ([tool.mypy] files)
#   tsc    the browser player's scripts, // @ts-check (tools/tsconfig.json)
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
echo "checks: ruff check" >&2
.venv/bin/ruff check .
echo "checks: mypy" >&2
.venv/bin/mypy
echo "checks: tsc (facemap/web/*.js)" >&2
tools/node_modules/.bin/tsc -p tools/tsconfig.json
exec .venv/bin/python -m pytest -q "$@"
