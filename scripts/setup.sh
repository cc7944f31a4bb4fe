#!/usr/bin/env bash
# Installs the Debian packages kinespec needs to build, test and run, if any is missing.
# Idempotent and quick when everything is present. Needs root (or sudo) only to install.
set -euo pipefail

PACKAGES=(
  g++ cmake make pkg-config
  libzmq3-dev cppzmq-dev libboost-dev libeigen3-dev libfftw3-dev
  libprotobuf-dev protobuf-compiler nlohmann-json3-dev
  libgtest-dev libbenchmark-dev
  python3 python3-numpy python3-scipy python3-sklearn python3-zmq python3-protobuf
  python3-matplotlib
)

missing=()
for p in "${PACKAGES[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done

if [ ${#missing[@]} -eq 0 ]; then
  exit 0
fi

echo "kinespec setup: installing ${missing[*]}" >&2
SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -q
$SUDO apt-get install -y -q --no-install-recommends "${missing[@]}"
