#!/usr/bin/env bash
# The main job on its built-in default: a kinespec node, the shipped 3-performer session
# (replay_data/rehearsal.kspec) replayed into it over UDP at its real pace, and the live labels
# printed by `kinespec subscribe`. Builds first if needed; ends by itself after ~25 s.
set -euo pipefail
cd "$(dirname "$0")/.."
BUILD_DIR=${KINESPEC_BUILD_DIR:-build}
K="$BUILD_DIR/tools/kinespec"
if [ ! -x "$K" ]; then
  scripts/setup.sh
  cmake -S . -B "$BUILD_DIR" -DCMAKE_BUILD_TYPE=Release >/dev/null
  cmake --build "$BUILD_DIR" -j "$(nproc)" --target kinespec
fi
free_port() {
  /usr/bin/python3 -c "import socket; s=socket.socket(socket.AF_INET, socket.$1); s.bind(('127.0.0.1',0)); print(s.getsockname()[1])"
}
UDP="127.0.0.1:$(free_port SOCK_DGRAM)"
PUB="tcp://127.0.0.1:$(free_port SOCK_STREAM)"
"$K" node --udp "$UDP" --pub "$PUB" --log-level warn --duration 26 &
node=$!
trap 'kill $node 2>/dev/null || true' EXIT
sleep 0.5
"$K" subscribe "$PUB" --duration 24 &
sub=$!
sleep 1
echo "demo: replaying replay_data/rehearsal.kspec (synthetic: dancer_a sways, boxer_b punches, walker_c walks) into $UDP" >&2
"$K" replay replay_data/rehearsal.kspec --udp "$UDP" --quiet
wait $sub
kill -INT $node 2>/dev/null || true
wait $node 2>/dev/null || true
trap - EXIT
