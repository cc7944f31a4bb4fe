#!/usr/bin/env bash
# Installs the Debian packages kinespec needs to build, test and run, if any is missing.
# Idempotent and quick when everything is present. Needs root (or sudo) only to install.
set -euo pipefail

PACKAGES=(
  g++ cmake make pkg-config
  libzmq3-dev cppzmq-dev libboost-dev libeigen3-dev libfftw3-dev
  libprotobuf-dev protobuf-compiler nlohmann-json3-dev liblo-dev libsodium-dev
  libnats-dev nats-server
  libgtest-dev libbenchmark-dev
  python3 python3-numpy python3-scipy python3-sklearn python3-zmq python3-protobuf
  python3-matplotlib python3-cryptography openssl
  chromium nodejs npm
  clang libclang-rt-14-dev
)

missing=()
for p in "${PACKAGES[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done

# Node.js may come from elsewhere than Debian (the machine's own): a working node and npm count.
if command -v node >/dev/null && command -v npm >/dev/null; then
  missing=("${missing[@]/nodejs/}")
  missing=("${missing[@]/npm/}")
  read -r -a missing <<<"${missing[*]}"
fi

if [ ${#missing[@]} -ne 0 ]; then
  echo "kinespec setup: installing ${missing[*]}" >&2
  SUDO=""
  if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
  export DEBIAN_FRONTEND=noninteractive
  $SUDO apt-get update -q
  $SUDO apt-get install -y -q --no-install-recommends "${missing[@]}"
fi

# The browser test's driver (puppeteer-core: the DevTools protocol, no browser download), from
# the npm registry at the versions of tests/browser/package-lock.json.
browser_dir="$(dirname "$0")/../tests/browser"
if [ ! -f "$browser_dir/node_modules/puppeteer-core/package.json" ]; then
  echo "kinespec setup: npm ci in tests/browser" >&2
  (cd "$browser_dir" && npm ci --no-audit --no-fund --loglevel=error)
fi
