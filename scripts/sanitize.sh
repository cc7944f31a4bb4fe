#!/usr/bin/env bash
# The sanitizer pass of CI: everything built with clang, AddressSanitizer and
# UndefinedBehaviorSanitizer (build-fuzz/, -DKINESPEC_FUZZ=ON), the test suite run under them,
# and a short run of every fuzz target (KINESPEC_FUZZ_SECONDS each, default 30).
# Left out of the sanitized test run, and run in the Release build by scripts/test.sh: the 60 s
# replay timing test (timing), and the tests that bound the node's RSS (an ASan binary idles at
# ~170 MB and keeps freed memory in quarantine, so their bounds do not apply to it). The labels
# test runs without the parts that read leave-one-take-out (40 trainings: 270-430 s under ASan on
# 2 cores, the longest test of the pass); its leave-one-subject-out run goes through the same code.
# The cross-studio test (25 trainings of both studios' clips) is left out too: the few-shot test
# trains and scores through the same code.
set -euo pipefail
cd "$(dirname "$0")/.."
B=${KINESPEC_FUZZ_BUILD:-build-fuzz}
export KINESPEC_FUZZ_BUILD=$B
CXX=clang++ cmake -S . -B "$B" -DCMAKE_BUILD_TYPE=RelWithDebInfo -DKINESPEC_FUZZ=ON >/dev/null
cmake --build "$B" -j "$(nproc)" 2>&1 | grep -E "error|warning" || true
cmake --build "$B" -j "$(nproc)" >/dev/null  # fails the script if the build failed
export ASAN_OPTIONS=abort_on_error=1:detect_leaks=1
export KINESPEC_SANITIZED=1  # (tests that exhaust file descriptors skip themselves: see dashboard_test)
export UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1
ctest --test-dir "$B" --output-on-failure -j "$(nproc)" --timeout 900 \
  -E '^(replay_timing_60s|nats_cluster|operations|labels|cross_studio|Node\.AnalyzerMemoryIsBoundedWhateverTheRates|Node\.WorstCaseMemoryWithinTheReadmeFormula)$'
# side by side (one core each): operations, but for its RSS bound
# (HostileSenders.test_huge_zeromq_messages_are_refused), and labels, but for what reads
# leave-one-take-out (its floors, scikit-learn's figures and the two-format agreement: the same
# figures as in the Release run)
/usr/bin/python3 tests/operations_test.py "$B/tools/kinespec" SilentTraps RecordWhileMonitoring \
  HostileSenders.test_protobuf_log_lines_do_not_flood Recorder ModelControl &
OPERATIONS=$!
/usr/bin/python3 tests/labels_test.py "$B/tools/kinespec" models/cmu_default.json \
  Evaluate.test_still_and_training_note Evaluate.test_rates_from_manifest_and_at_rate \
  Evaluate.test_old_model_and_bad_options_refused Evaluate.test_tempo_copies_are_the_clips_at_other_rates \
  Evaluate.test_profile_option_maps_every_clip
wait "$OPERATIONS"  # (its exit status fails the script under set -e)
scripts/fuzz.sh "${KINESPEC_FUZZ_SECONDS:-30}"
