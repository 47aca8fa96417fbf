#!/usr/bin/env bash
# Install everything autoseg needs on a fresh Debian machine (run as root), idempotently:
# Debian packages, a virtual environment at .venv, torch first, then the stack, then pyrender.
set -euo pipefail
cd "$(dirname "$0")/.."
VENV=${VENV:-.venv}
APT_PACKAGES="libosmesa6 libegl1 libegl-mesa0 libgl1-mesa-dri libglu1-mesa postgresql postgresql-15-postgis-3 chromium chromium-driver proj-data"

missing=""
for p in $APT_PACKAGES; do
  dpkg -s "$p" >/dev/null 2>&1 || missing="$missing $p"
done
if [ -n "$missing" ]; then
  echo "[setup] apt-get install:$missing"
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -qq
  apt-get install -y -qq --no-install-recommends $missing >/dev/null
fi

# Optional: podman and debootstrap for tests/docker/test_image.py (it builds the image with
# scripts/build_image.sh, whose wheels Debian's python3 resolves: hence its venv and headers).
# AUTOSEG_IMAGE_TOOLS=0 skips them; a failed install is reported and that test then skips,
# saying so.
IMAGE_TOOLS="podman debootstrap python3-venv python3-dev"
if [ "${AUTOSEG_IMAGE_TOOLS:-1}" != 0 ]; then
  missing=""
  for p in $IMAGE_TOOLS; do
    dpkg -s "$p" >/dev/null 2>&1 || missing="$missing $p"
  done
  if [ -n "$missing" ]; then
    echo "[setup] apt-get install:$missing (optional: the image build test)"
    if ! { apt-get update -qq && DEBIAN_FRONTEND=noninteractive \
      apt-get install -y -qq --no-install-recommends $missing >/dev/null; }; then
      echo "[setup] WARNING:$missing did not install; tests/docker/test_image.py will be skipped" >&2
    fi
  fi
fi

# Optional: a Label Studio server for tests/exports/test_labelstudio_server.py, in its own
# environment (the label-studio package pins Django and friends). AUTOSEG_LABEL_STUDIO=0 skips
# it; a failed install is reported and leaves no environment (that test then skips, saying so).
LS_VENV=.venv-labelstudio
LS_VERSION=1.23.2
if [ "${AUTOSEG_LABEL_STUDIO:-1}" != 0 ] && ! grep -qx "$LS_VERSION" "$LS_VENV/.installed" 2>/dev/null; then
  echo "[setup] Label Studio $LS_VERSION into $LS_VENV (optional)"
  rm -rf "$LS_VENV"
  if python3 -m venv "$LS_VENV" && echo '*' > "$LS_VENV/.gitignore" \
    && "$LS_VENV/bin/python" -m pip install -q --disable-pip-version-check "label-studio==$LS_VERSION"; then
    echo "$LS_VERSION" > "$LS_VENV/.installed"
  else
    echo "[setup] WARNING: Label Studio did not install; its server test will be skipped" >&2
    rm -rf "$LS_VENV"
  fi
fi

# Azurite (Microsoft's Azure Storage server) for the object-storage tests (tests/storage/), from
# the npm registry into .tools/ (gitignored). AUTOSEG_AZURITE=0 skips it; a failed install is
# reported and those tests then skip, saying so.
AZURITE_VERSION=3.35.0
if [ "${AUTOSEG_AZURITE:-1}" != 0 ] && ! grep -qx "$AZURITE_VERSION" .tools/.azurite-installed 2>/dev/null; then
  echo "[setup] Azurite $AZURITE_VERSION into .tools (npm)"
  if ! command -v npm >/dev/null; then
    export DEBIAN_FRONTEND=noninteractive
    { apt-get update -qq && apt-get install -y -qq --no-install-recommends npm >/dev/null; } || true
  fi
  mkdir -p .tools
  if command -v npm >/dev/null && npm install --prefix .tools --no-audit --no-fund --silent "azurite@$AZURITE_VERSION"; then
    echo "$AZURITE_VERSION" > .tools/.azurite-installed
  else
    echo "[setup] WARNING: Azurite did not install; the Azure storage tests will be skipped" >&2
  fi
fi

stamp="$VENV/.autoseg-installed"
want=$(cat requirements.txt pyproject.toml scripts/setup.sh | sha256sum | cut -d' ' -f1)
if [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$want" ]; then
  echo "[setup] $VENV is up to date"
  exit 0
fi
[ -x "$VENV/bin/python" ] || python3 -m venv "$VENV"
PIP="$VENV/bin/python -m pip --disable-pip-version-check"
$PIP install -q --upgrade pip wheel setuptools
$VENV/bin/python -c "import torch, torchvision" 2>/dev/null || $PIP install -q torch==2.14.1 torchvision==0.29.1
$PIP install -q -r requirements.txt
$PIP install -q --no-deps pyrender==0.1.45
# label-studio-sdk (the Label Studio export's brush RLE and config parser) pins
# opencv-python-headless<4.13, which would take numpy back to 2.2: installed without its
# dependencies, which requirements.txt lists (all but that opencv pin).
$PIP install -q --no-deps label-studio-sdk==2.1.2
$PIP install -q --no-deps -e .
# pip check: pyrender's PyOpenGL pin and label-studio-sdk's opencv pin are the expected
# complaints; anything else fails.
if ! out=$($PIP check 2>&1); then
  other=$(echo "$out" | grep -v -i "pyrender" | grep -v -i "^label-studio-sdk .*opencv-python-headless" || true)
  if [ -n "$other" ]; then echo "$out"; exit 1; fi
fi
echo "$want" > "$stamp"
echo "[setup] installed into $VENV"
