#!/usr/bin/env bash
# Builds the libFuzzer targets (clang, ASan + UBSan; tree build-fuzz/), writes their seed
# corpora with kinespec's own tools (tests/fuzz/make_seeds.py) and runs each target for SECONDS
# (default 30), printing the executions it reached. Exit status 1 on a finding; the input that
# found it is kept in build-fuzz/findings/.
#   scripts/fuzz.sh [SECONDS] [TARGET...]      targets: routing peek bvh asf_amc kspec qtm natnet
set -euo pipefail
cd "$(dirname "$0")/.."
SECONDS_EACH=${1:-30}
shift || true
TARGETS=("$@")
[ ${#TARGETS[@]} -eq 0 ] && TARGETS=(routing peek bvh asf_amc kspec qtm natnet)
B=${KINESPEC_FUZZ_BUILD:-build-fuzz}
if [ ! -f "$B/CMakeCache.txt" ]; then
  CXX=clang++ cmake -S . -B "$B" -DCMAKE_BUILD_TYPE=RelWithDebInfo -DKINESPEC_FUZZ=ON >/dev/null
fi
cmake --build "$B" -j"$(nproc)" --target kinespec $(printf 'fuzz_%s ' "${TARGETS[@]}") >/dev/null
mkdir -p "$B/findings"
if [ ! -d "$B/corpus/natnet" ]; then
  ASAN_OPTIONS=detect_leaks=0 /usr/bin/python3 tests/fuzz/make_seeds.py "$B/tools/kinespec" "$B/corpus"
fi
status=0
for t in "${TARGETS[@]}"; do
  log="$B/findings/$t.log"
  if "$B/tests/fuzz/fuzz_$t" "$B/corpus/$t" -max_total_time="$SECONDS_EACH" -rss_limit_mb=2048 \
       -max_len=65536 -timeout=10 -print_final_stats=1 -artifact_prefix="$B/findings/$t-" \
       >"$log" 2>&1; then
    execs=$(grep -o 'stat::number_of_executed_units: *[0-9]*' "$log" | grep -o '[0-9]*$' || echo "?")
    echo "fuzz_$t: $execs executions in ${SECONDS_EACH} s, no finding (corpus $(ls "$B/corpus/$t" | wc -l) inputs)"
  else
    echo "fuzz_$t: FINDING (see $log and $B/findings/$t-*)"
    tail -40 "$log"
    status=1
  fi
done
exit $status
