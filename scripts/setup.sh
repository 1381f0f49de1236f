#!/usr/bin/env bash
# Bring a Debian 12 machine (or container) to the point where `make demo` and
# `make test` work: Debian packages for FEniCSx/dolfinx 0.5 and friends, then a
# virtualenv .venv that sees them (--system-site-packages) with gsh-dolfinx
# installed in editable mode. Idempotent: a second run prints nothing.
set -euo pipefail

cd "$(dirname "${BASH_SOURCE[0]}")/.."

# Everything comes from Debian; pip installs only this project (--no-deps).
# python3-dev: dolfinx's JIT (ffcx + cffi) compiles C against Python.h; today
# libdolfinx-dev's dependency chain brings it in anyway, listed so it stays so.
DEB_PACKAGES=(
  python3-dolfinx python3-petsc4py python3-mpi4py python3-gmsh gmsh
  python3-h5py python3-matplotlib python3-scipy python3-pytest python3-tomli-w
  python3-venv python3-setuptools python3-pip python3-dev
  openmpi-bin g++ make git
)

say() { echo "setup: $*"; }
die() { echo "setup: $*" >&2; exit 1; }

command -v dpkg-query >/dev/null 2>&1 ||
  die "dpkg-query not found: this script supports Debian 12 (bookworm) only"

missing=()
for pkg in "${DEB_PACKAGES[@]}"; do
  status=$(dpkg-query -W -f='${db:Status-Status}' "$pkg" 2>/dev/null || true)
  [ "$status" = installed ] || missing+=("$pkg")
done

if [ "${#missing[@]}" -gt 0 ]; then
  if [ "$(id -u)" -ne 0 ]; then
    die "missing Debian packages; as root run: apt-get install --no-install-recommends ${missing[*]}"
  fi
  log=$(mktemp /tmp/gsh-setup-apt.XXXXXX)
  say "installing Debian packages: ${missing[*]}"
  if ! { apt-get update -qq &&
         DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends \
           "${missing[@]}"; } >"$log" 2>&1; then
    tail -n 30 "$log" >&2
    die "apt-get failed (full log: $log)"
  fi
  rm -f "$log"
fi

PY=/usr/bin/python3
VENV=.venv
if [ ! -x "$VENV/bin/python" ]; then
  say "creating $VENV (with system site packages)"
  rm -rf "$VENV"
  "$PY" -m venv --system-site-packages "$VENV"
fi

# Reinstall only when pyproject.toml changed or the install is gone.
stamp="$VENV/.gsh-dolfinx-installed"
want=$(sha256sum pyproject.toml | cut -d' ' -f1)
have=$(cat "$stamp" 2>/dev/null || true)
if [ "$want" != "$have" ] || ! compgen -G "$VENV/lib/python3*/site-packages/gsh_dolfinx-*.dist-info" >/dev/null; then
  say "installing gsh-dolfinx into $VENV (editable)"
  log=$(mktemp /tmp/gsh-setup-pip.XXXXXX)
  if ! PIP_DISABLE_PIP_VERSION_CHECK=1 "$VENV/bin/python" -m pip install -q \
         --no-build-isolation --no-deps -e . >"$log" 2>&1; then
    tail -n 30 "$log" >&2
    die "pip install -e . failed (full log: $log)"
  fi
  rm -f "$log"
  echo "$want" >"$stamp"
fi
