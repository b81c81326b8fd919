#!/usr/bin/env bash
# One install path for the Makefile, CI and the Dockerfile.
#   1. Debian 12 packages (DOLFINx 0.5.2, gmsh, OpenMPI, OpenBLAS under MUMPS, ...)
#   2. a venv with --system-site-packages holding fenics_fibershell (editable)
#      and the `fibershell` console command.
# `install.sh --packages` does step 1 only (the Dockerfile's cached layer).
# Idempotent: a second run checks and returns within a second or two.
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="${FIBERSHELL_VENV:-$here/.venv}"

# Every Debian package the project uses.  tests/test_install.py keeps the
# Dockerfile on this script, so edit the list here only.
packages=(
  python3-dolfinx python3-gmsh python3-pytest python3-pytest-xdist python3-matplotlib python3-scipy python3-sympy
  python3-meshio
  python3-venv python3-setuptools python3-wheel python3-dev
  gcc make git openmpi-bin libopenblas0-pthread
)

die() { echo "install.sh: $*" >&2; exit 1; }

# --- 1. the platform -----------------------------------------------------------
os_release="${FIBERSHELL_OS_RELEASE:-/etc/os-release}"   # overridable for tests/test_install.py
[ -r "$os_release" ] || die "cannot read $os_release; fenics_fibershell supports Debian 12 (bookworm) only"
. "$os_release"
if [ "${ID:-}" != "debian" ] || [ "${VERSION_ID:-}" != "12" ]; then
  die "this is ${PRETTY_NAME:-an unknown system}; fenics_fibershell is pinned to Debian 12 (bookworm),
whose python3-dolfinx is DOLFINx 0.5.2. Use the Dockerfile (debian:12) on other systems."
fi

. "$here/scripts/debian-packages.sh"
mapfile -t missing < <(missing_packages "${packages[@]}")
if [ ${#missing[@]} -gt 0 ]; then
  [ "$(id -u)" = 0 ] || die "missing Debian packages (${missing[*]}); run this script as root"
  echo "install.sh: installing ${missing[*]}"
  apt_install "${missing[@]}"
fi

# OpenBLAS must back libblas.so.3 (MUMPS LU is ~5x faster than with reference BLAS).
blas=$(readlink -f /usr/lib/x86_64-linux-gnu/libblas.so.3 2>/dev/null || readlink -f "/usr/lib/$(uname -m)-linux-gnu/libblas.so.3" || true)
case "$blas" in
  *openblas*) ;;
  *) echo "install.sh: warning: libblas.so.3 resolves to '$blas', not OpenBLAS" >&2 ;;
esac

if [ "${1:-}" = "--packages" ]; then
  echo "install.sh: Debian packages ready"
  exit 0
fi

# --- 2. the venv ----------------------------------------------------------------
if [ ! -x "$venv/bin/python" ]; then
  echo "install.sh: creating venv $venv"
  /usr/bin/python3 -m venv --system-site-packages "$venv"
fi
if ! "$venv/bin/python" - "$here" <<'PY' 2>/dev/null
import sys, pathlib, importlib.util, shutil
spec = importlib.util.find_spec("fenics_fibershell")
ok = spec is not None and pathlib.Path(spec.origin).resolve().is_relative_to(pathlib.Path(sys.argv[1]).resolve())
sys.exit(0 if ok and shutil.which("fibershell", path=str(pathlib.Path(sys.executable).parent)) else 1)
PY
then
  echo "install.sh: installing fenics_fibershell (editable) into $venv"
  "$venv/bin/python" -m pip install -q --no-deps --no-build-isolation --disable-pip-version-check -e "$here"
fi
"$venv/bin/python" -c "import dolfinx, fenics_fibershell" \
  || die "the venv at $venv cannot import dolfinx and fenics_fibershell"
echo "install.sh: ready ($("$venv/bin/python" -c 'import dolfinx; print("DOLFINx", dolfinx.__version__)'), venv $venv)"
