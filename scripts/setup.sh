#!/usr/bin/env bash
# One-step setup on a fresh Debian/Ubuntu machine: .venv with the package and its
# dependencies, plus the system library Open3D needs (libusb-1.0-0).
# Usage: scripts/setup.sh [python]   (called by `make run` and `make test`)
set -euo pipefail
cd "$(dirname "$0")/.."
PY="${1:-python3}"
VENV=.venv
STAMP="$VENV/.installed"

need_root_apt() {  # install Debian packages when we can, otherwise say how
  if [ "$(id -u)" = "0" ] && command -v apt-get >/dev/null 2>&1; then
    echo "setup: installing $* with apt-get" >&2
    (apt-get install -y -qq "$@" >/dev/null 2>&1) || (apt-get update -qq >/dev/null 2>&1 && apt-get install -y -qq "$@" >/dev/null)
  else
    echo "setup: missing system package(s): $*. Install them with: sudo apt-get install -y $*" >&2
    exit 1
  fi
}

"$PY" -c 'import sys; sys.exit(0 if sys.version_info >= (3, 10) else 1)' || {
  echo "setup: Python 3.10 or newer is needed ($PY is $("$PY" --version 2>&1))" >&2; exit 1; }

if [ ! -x "$VENV/bin/python" ]; then
  "$PY" -m venv "$VENV" 2>/dev/null || { rm -rf "$VENV"; need_root_apt python3-venv; "$PY" -m venv "$VENV"; }
fi
if [ ! -f "$STAMP" ] || [ pyproject.toml -nt "$STAMP" ]; then
  echo "setup: installing the package and its dependencies into $VENV (first time: a few minutes)" >&2
  "$VENV/bin/python" -m pip install -q --upgrade pip
  "$VENV/bin/python" -m pip install -q -e ".[test]"
  touch "$STAMP"
fi
# Open3D's wheel links libusb-1.0 (see ../shared/NOTES.md)
# (the import's message is captured first: under pipefail, `python | grep -q` has
# python's failing status, so a pipe would never see the missing library)
if ! o3d_err="$("$VENV/bin/python" -c "import open3d" 2>&1)"; then
  case "$o3d_err" in
    *libusb*) need_root_apt libusb-1.0-0 ;;
  esac
  "$VENV/bin/python" -c "import open3d" || { echo "setup: open3d does not import" >&2; exit 1; }
fi
