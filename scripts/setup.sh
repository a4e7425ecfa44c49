#!/usr/bin/env bash
# Installs what demcal needs on a fresh Debian machine with a Rust toolchain: the HDF5 C
# library (libhdf5-dev, pkg-config) and its command-line tools (hdf5-tools: h5dump, h5ls).
# Idempotent: does nothing when they are present.
set -euo pipefail
need=()
pkg-config --exists hdf5 2>/dev/null || need+=(libhdf5-dev pkg-config)
command -v h5dump >/dev/null 2>&1 || need+=(hdf5-tools)
if [ ${#need[@]} -gt 0 ]; then
  sudo=""
  [ "$(id -u)" -ne 0 ] && sudo="sudo"
  echo "setup: installing ${need[*]}"
  $sudo apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq "${need[@]}" >/dev/null
fi
command -v cargo >/dev/null 2>&1 || { echo "setup: cargo not found; install a Rust toolchain (rustup)" >&2; exit 1; }
