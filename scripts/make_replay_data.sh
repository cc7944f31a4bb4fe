#!/usr/bin/env bash
# Regenerates replay_data/rehearsal.kspec: a synthetic 3-performer session made entirely by
# kinespec itself. `kinespec generate` writes three BVH clips (styles sway, punch, walk; see
# `kinespec generate --help`), `kinespec replay` streams them concurrently over loopback UDP at
# their real pace, and `kinespec record` records what arrives. Takes about 22 seconds.
set -euo pipefail
cd "$(dirname "$0")/.."
K=${KINESPEC:-build/tools/kinespec}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
"$K" generate --style sway  --duration 20 --rate-hz 60 --seed 11 -o "$tmp/dancer_a.bvh"
"$K" generate --style punch --duration 20 --rate-hz 60 --seed 12 -o "$tmp/boxer_b.bvh"
"$K" generate --style walk  --duration 20 --rate-hz 60 --seed 13 -o "$tmp/walker_c.bvh"
port=$(/usr/bin/python3 -c 'import socket; s=socket.socket(socket.AF_INET, socket.SOCK_DGRAM); s.bind(("127.0.0.1",0)); print(s.getsockname()[1])')
"$K" record --udp "127.0.0.1:$port" -o "$tmp/rehearsal.kspec" 2> "$tmp/record.log" &
rec=$!
sleep 0.5
"$K" replay "$tmp/dancer_a.bvh" "$tmp/boxer_b.bvh" "$tmp/walker_c.bvh" --udp "127.0.0.1:$port" --quiet
sleep 0.5
kill -INT $rec
wait $rec
cat "$tmp/record.log" >&2
mkdir -p replay_data
cp "$tmp/rehearsal.kspec" replay_data/rehearsal.kspec
echo "wrote replay_data/rehearsal.kspec" >&2
