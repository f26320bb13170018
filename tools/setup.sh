#!/usr/bin/env bash
# Set up everything rope_sim needs to run from this checkout, idempotently.
#
#   bash tools/setup.sh                 # .venv + pinned packages + editable rope_sim
#   bash tools/setup.sh --with-browser  # ... and Debian's chromium for the browser tests
#
# Steps (each skipped when already done, so a second run takes about a second):
#   1. create .venv at the repository root with Python 3.11 (or $ROPE_SIM_PYTHON) if it is
#      missing or broken;
#   2. pip install -r requirements.txt when its hash differs from the stamp kept in .venv;
#   3. pip install --no-deps -e src/rope_sim when the package's build files changed;
#   4. .venv/bin/rerun analytics disable (once);
#   5. with --with-browser: apt-get install chromium when /usr/bin/chromium is missing
#      (needs root and Debian's archive; fails loudly otherwise).
# Nothing outside the repository is changed except the pip cache, rerun's user config
# (analytics off) and, with --with-browser, the Debian package. No environment is exported.
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="$ROOT/.venv"
WITH_BROWSER=0
CHROMIUM=/usr/bin/chromium

for arg in "$@"; do
  case "$arg" in
    --with-browser) WITH_BROWSER=1 ;;
    -h|--help) sed -n '2,16p' "${BASH_SOURCE[0]}"; exit 0 ;;
    *) echo "setup.sh: unknown argument '$arg' (try --help)" >&2; exit 2 ;;
  esac
done

log() { echo "[setup] $*" >&2; }
die() { echo "[setup] ERROR: $*" >&2; exit 1; }

# One set-up at a time per checkout (e.g. two `make` targets started together).
if command -v flock >/dev/null 2>&1; then
  exec 9<"${BASH_SOURCE[0]}"
  flock 9
fi

export PIP_DISABLE_PIP_VERSION_CHECK=1
export PIP_NO_INPUT=1
# Playwright is used with Debian's chromium only; it must never fetch a browser build.
export PLAYWRIGHT_SKIP_BROWSER_DOWNLOAD=1

hash_of() { cat "$@" | sha256sum | cut -d' ' -f1; }

# --- 1. the virtual environment -------------------------------------------------------------
venv_ok() {
  [ -x "$VENV/bin/python" ] &&
    "$VENV/bin/python" -c 'import sys; sys.exit(sys.version_info[:2] != (3, 11))' 2>/dev/null
}

find_python() {
  local cand
  for cand in "${ROPE_SIM_PYTHON:-}" python3.11 python3; do
    [ -n "$cand" ] || continue
    if command -v "$cand" >/dev/null 2>&1 &&
       "$cand" -c 'import sys, venv; sys.exit(sys.version_info[:2] != (3, 11))' 2>/dev/null; then
      command -v "$cand"
      return 0
    fi
  done
  return 1
}

if ! venv_ok; then
  PY="$(find_python)" || die "Python 3.11 with the venv module not found (set ROPE_SIM_PYTHON)"
  if [ -e "$VENV" ]; then
    log "existing .venv is unusable; recreating it"
    rm -rf "$VENV"
  fi
  log "creating .venv with $PY ($("$PY" --version 2>&1))"
  "$PY" -m venv "$VENV"
fi
PIP=("$VENV/bin/python" -m pip)

# --- 2. pinned requirements -----------------------------------------------------------------
REQ_STAMP="$VENV/.rope_sim-requirements.sha256"
req_hash="$(hash_of "$ROOT/requirements.txt")"
if [ "$(cat "$REQ_STAMP" 2>/dev/null || true)" != "$req_hash" ]; then
  log "installing requirements.txt into .venv (new or changed; a first install takes a minute or two)"
  "${PIP[@]}" install -q -r "$ROOT/requirements.txt"
  echo "$req_hash" >"$REQ_STAMP"
else
  log "requirements.txt unchanged; skipping pip"
fi

# --- 3. rope_sim itself, editable -----------------------------------------------------------
PKG="$ROOT/src/rope_sim"
PKG_STAMP="$VENV/.rope_sim-package.sha256"
pkg_hash="$(echo "$ROOT" | cat - "$PKG/setup.py" "$PKG/setup.cfg" "$PKG/package.xml" | sha256sum | cut -d' ' -f1)"
installed_here() {
  # The import must resolve to this checkout, whichever directory we run from.
  (cd / && "$VENV/bin/python" -c '
import sys, rope_sim
sys.exit(not rope_sim.__file__.startswith(sys.argv[1]))' "$PKG/rope_sim/") 2>/dev/null
}
if [ "$(cat "$PKG_STAMP" 2>/dev/null || true)" != "$pkg_hash" ] || [ ! -d "$PKG/rope_sim.egg-info" ] ||
   ! installed_here; then
  log "installing src/rope_sim into .venv (editable, no deps)"
  "${PIP[@]}" install -q --no-deps --no-build-isolation -e "$PKG"
  installed_here || die "rope_sim does not import from $PKG after the editable install"
  echo "$pkg_hash" >"$PKG_STAMP"
else
  log "rope_sim already installed from this checkout"
fi

# --- 4. rerun: no analytics -----------------------------------------------------------------
RR_STAMP="$VENV/.rope_sim-rerun-analytics"
if [ ! -e "$RR_STAMP" ]; then
  if "$VENV/bin/rerun" analytics disable >/dev/null 2>&1; then
    touch "$RR_STAMP"
  else
    log "warning: 'rerun analytics disable' failed (continuing)"
  fi
fi

# --- 5. Debian chromium for the browser tests -----------------------------------------------
if [ "$WITH_BROWSER" = 1 ]; then
  if [ -x "$CHROMIUM" ]; then
    log "chromium present: $CHROMIUM"
  else
    command -v apt-get >/dev/null 2>&1 || die "$CHROMIUM is missing and apt-get is not available"
    SUDO=()
    if [ "$(id -u)" != 0 ]; then
      command -v sudo >/dev/null 2>&1 || die "$CHROMIUM is missing; installing it needs root"
      SUDO=(sudo -n)
    fi
    log "installing Debian chromium with apt-get (about a minute)"
    export DEBIAN_FRONTEND=noninteractive
    "${SUDO[@]}" apt-get update -qq || die "apt-get update failed"
    "${SUDO[@]}" apt-get install -y -qq --no-install-recommends chromium fonts-dejavu-core \
      >/dev/null || die "apt-get install chromium failed"
    [ -x "$CHROMIUM" ] || die "apt-get finished but $CHROMIUM is still missing"
    log "chromium installed: $("$CHROMIUM" --version 2>/dev/null || echo "$CHROMIUM")"
  fi
fi

log "ready: $VENV ($("$VENV/bin/python" --version 2>&1))"
