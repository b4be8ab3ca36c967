#!/usr/bin/env bash
# Set up hector-cosim on a fresh Debian machine (Python 3.11, root, no GPU needed):
# system libraries for headless OpenGL (Mesa EGL: llvmpipe on CPU, the GPU driver where present)
# and the tools of the two-host test (iproute2, openssl),
# then a virtual environment at .venv with the project and its test tools. Safe to re-run.
set -euo pipefail
cd "$(dirname "$0")/.."

need_packages=()
have_lib() { ldconfig -p 2>/dev/null | grep -q "$1"; }
have_lib libEGL.so.1 || need_packages+=(libegl1)
have_lib libEGL_mesa.so.0 || need_packages+=(libegl-mesa0)
have_lib libgbm.so.1 || need_packages+=(libgbm1)
have_lib libGL.so.1 || need_packages+=(libgl1)
# Mesa's software rasteriser (llvmpipe): swrast_dri.so, or libdril_dri.so in newer Mesa
compgen -G "/usr/lib/*/dri/swrast_dri.so" >/dev/null || compgen -G "/usr/lib/*/dri/libdril_dri.so" >/dev/null \
  || need_packages+=(libgl1-mesa-dri)
python3 -c "import venv, ensurepip" 2>/dev/null || need_packages+=(python3-venv)
# the two-host test: network namespaces (ip) and its TLS certificates (openssl)
command -v ip >/dev/null || need_packages+=(iproute2)
command -v openssl >/dev/null || need_packages+=(openssl)
if [ ${#need_packages[@]} -gt 0 ]; then
  echo "setup: installing system packages: ${need_packages[*]}"
  if [ "$(id -u)" -ne 0 ]; then SUDO=sudo; else SUDO=""; fi
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${need_packages[@]}"
fi

PYTHON=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
  "$PYTHON" -m venv .venv
fi
stamp=.venv/.hector-installed
if [ ! -f "$stamp" ] || [ pyproject.toml -nt "$stamp" ] || [ constraints.txt -nt "$stamp" ]; then
  .venv/bin/python -m pip install -q --upgrade pip
  # exact versions (constraints.txt): the same scenario and seed give the same path as documented
  .venv/bin/python -m pip install -q -e ".[dev]" -c constraints.txt
  touch "$stamp"
fi
