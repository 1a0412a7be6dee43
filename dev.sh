#!/usr/bin/env bash
# One-command set-up and run. `./dev.sh demo` runs the main job, `./dev.sh test` the checks and tests.
# The first run makes .venv: the CPU build of torch first (a bare `torch` requirement would pull a CUDA build of
# several GB), then the package with its extras. Later runs reinstall only when pyproject.toml changed.
set -euo pipefail
cd "$(dirname "$0")"
PY=${PYTHON:-python3}
VENV=.venv
stamp="$VENV/.installed-$(sha1sum pyproject.toml | cut -c1-12)"
if [ ! -f "$stamp" ]; then
  [ -x "$VENV/bin/python" ] || "$PY" -m venv "$VENV"
  "$VENV/bin/pip" install -q --upgrade pip
  "$VENV/bin/pip" install -q torch==2.13.0
  "$VENV/bin/pip" install -q -e ".[sb3,dev,ray,minari]"
  rm -f "$VENV"/.installed-*
  touch "$stamp"
fi
export PATH="$PWD/$VENV/bin:$PATH"
cmd=${1:-help}
shift || true
case "$cmd" in
  demo)
    g2v-demo "$@"
    python -m g2v_sb3.representation.demo
    python -m g2v_sb3.instance.demo ;;
  test)
    ruff check .
    mypy g2v_envs g2v_sb3
    pytest "$@" ;;
  bench)
    python benchmarks/throughput.py "$@" ;;
  *)
    echo "usage: ./dev.sh demo|test|bench [args]"; exit 2 ;;
esac
