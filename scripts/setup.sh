#!/usr/bin/env bash
# Set up everything the toolkit needs on a fresh Debian machine; idempotent and fast when done.
#   bash scripts/setup.sh            Debian packages (when missing) + .venv with all extras
# Environment: PYTHON (interpreter for the venv, default python3), EMBRYO_SKIP_APT=1 to skip apt.
set -euo pipefail
cd "$(dirname "$0")/.."

# Debian packages: headless OpenGL (EGL/llvmpipe), a virtual X screen with real key events for
# PsychoPy, the audio libraries without which psychtoolbox's keyboard silently returns no keys,
# Chromium, in which the tests open the analysis report (scripts/check_report.py) and run the
# online session (Playwright drives it), R, with
# which they read the data files back as R users do, and the X libraries of Qt's xcb plugin
# (PsychoPy's start-up dialog; without them Qt cannot open a window at all).
DEBS=(xvfb xauth xdotool libgl1 libgl1-mesa-dri libglu1-mesa libegl1 libegl-mesa0
      libjack-jackd2-0 libportaudio2 chromium r-base-core
      libxcb-cursor0 libxcb-icccm4 libxcb-image0 libxcb-keysyms1 libxcb-randr0
      libxcb-render-util0 libxcb-shape0 libxcb-xkb1 libxkbcommon-x11-0 libfontconfig1
      libdbus-1-3)
# Node.js and npm install the pinned jsPsych of `embryo web` (package-lock.json).
command -v npm >/dev/null || DEBS+=(nodejs npm)

missing=()
for p in "${DEBS[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ "${#missing[@]}" -gt 0 ] && [ "${EMBRYO_SKIP_APT:-0}" != "1" ]; then
  if [ "$(id -u)" -ne 0 ] && ! command -v sudo >/dev/null; then
    echo "setup.sh: missing Debian packages (${missing[*]}) and not root; install them with apt-get" >&2
    exit 2
  fi
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  echo "setup.sh: installing Debian packages: ${missing[*]}"
  $SUDO apt-get update -qq || { echo "setup.sh: apt-get update failed; cannot install ${missing[*]}" >&2; exit 2; }
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null \
    || { echo "setup.sh: apt-get install failed for: ${missing[*]}" >&2; exit 2; }
fi

PY="${PYTHON:-python3}"
if [ ! -x .venv/bin/python ]; then
  "$PY" -m venv .venv
  .venv/bin/python -m pip install -q --upgrade pip
fi

# Reinstall only when the project's requirements changed since the last successful install.
stamp=.venv/.embryo-installed
want=$(sha256sum pyproject.toml | cut -d' ' -f1)
if [ "$(cat "$stamp" 2>/dev/null)" != "$want" ]; then
  .venv/bin/python -m pip install -q -e ".[render,experiment,cluster,online,dev]"
  echo "$want" > "$stamp"
fi
# jsPsych for `embryo web`: exactly the versions package-lock.json pins, from the npm registry.
js_stamp=node_modules/.embryo-installed
js_want=$(sha256sum package-lock.json | cut -d' ' -f1)
if [ "$(cat "$js_stamp" 2>/dev/null)" != "$js_want" ]; then
  npm ci --no-audit --no-fund --loglevel=error >/dev/null \
    || { echo "setup.sh: npm ci failed (jsPsych for embryo web)" >&2; exit 2; }
  echo "$js_want" > "$js_stamp"
fi
# The growth kernels, compiled once into numba's cache beside their source (half a minute),
# so that a lab's first embryo does not wait for them; again whenever they or numba change.
k_stamp=toolkit/morphogenesis/__pycache__/.embryo-compiled
k_want=$(cat toolkit/morphogenesis/kernels.py "$stamp" | sha256sum | cut -d' ' -f1)
if [ "$(cat "$k_stamp" 2>/dev/null)" != "$k_want" ]; then
  echo "setup.sh: compiling the growth kernels (once, about half a minute)"
  .venv/bin/python -c "from toolkit.morphogenesis import grow; grow(rng=0, cycles=2)" \
    || { echo "setup.sh: compiling the growth kernels failed" >&2; exit 2; }
  mkdir -p "$(dirname "$k_stamp")" && echo "$k_want" > "$k_stamp"
fi
echo "setup.sh: ready (.venv/bin/embryo $(.venv/bin/python -c 'import toolkit; print(toolkit.__version__)'))"
