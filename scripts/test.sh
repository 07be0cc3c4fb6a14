#!/usr/bin/env bash
# Sets up and runs every test: bootstrap, a Release build with warnings as errors and its ctest
# suite, the browser UI's tests (node unit tests, playwright-core in Debian's chromium), the same
# C++ tests built with AddressSanitizer and UndefinedBehaviorSanitizer, then a bounded libFuzzer
# run of every wire decoder, seeded with the real recordings. Ends with one line per suite and the
# totals; an entry that passed without running a check makes the run red (scripts/test-summary.py).
# Usage: scripts/test.sh [--no-sanitizers] [--no-fuzz]   (AGV_FUZZ_SECONDS=N per target, default 20)
set -euo pipefail
cd "$(dirname "$0")/.."

sanitizers=1
fuzz=1
for arg in "$@"; do
  case "$arg" in
    --no-sanitizers) sanitizers=0 ;;
    --no-fuzz) fuzz=0 ;;
    -h|--help) sed -n '2,8p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) echo "test.sh: unknown argument '$arg'" >&2; exit 2 ;;
  esac
done

scripts/bootstrap.sh
jobs=$(nproc)
started=$SECONDS
summary=$(mktemp)
# The summary, also after a failure (what ran until then).
print_summary() {
  local status=$?
  echo "== summary"
  cat "$summary"
  awk -v s=$((SECONDS - started)) -v st="$status" '
    { entries += $3; if ($5 ~ /^[0-9]+$/) checks += $5; if ($0 !~ / ok$/) bad++ }
    END { printf "total: %d entries, %d checks, %d suites not ok, %d s: %s\n", entries, checks, bad, s,
                 (st == 0 && bad == 0) ? "all passed" : "FAILED" }' "$summary"
  rm -f "$summary"
}
trap print_summary EXIT

# run_ctest LABEL DIR: every entry of DIR, then its lines of the summary (red on an empty entry).
run_ctest() {
  local label=$1 dir=$2 status=0
  rm -f "$dir/ctest-junit.xml"
  ctest --test-dir "$dir" -j "$jobs" --output-on-failure --no-tests=error --output-junit "$PWD/$dir/ctest-junit.xml" \
        --test-output-size-passed 65536 --test-output-truncation head || status=1
  scripts/test-summary.py "$label" "$dir/ctest-junit.xml" >>"$summary" || status=1
  return $status
}

echo "== Release build and tests (build/)"
cmake -S . -B build -G Ninja -DCMAKE_BUILD_TYPE=Release -DAGV_WARNINGS_AS_ERRORS=ON >/dev/null
cmake --build build -j "$jobs"
run_ctest Release build
echo "== browser UI tests (tests/web/)"
web_started=$SECONDS
scripts/test-web.sh 2>&1 | tee build/test-web.log
awk -v s=$((SECONDS - web_started)) '
  /^# tests / { tests += $3 } /^# pass / { pass += $3 } /^# fail / { fail += $3 }
  END { printf "%-8s %-12s %4d entries %9s checks %8.1f s  %s\n", "web", "ui", tests, "-", s,
               (fail == 0 && tests > 0 && pass == tests) ? "ok" : "FAILED " fail }' build/test-web.log >>"$summary"
grep -q ' ok$' <(tail -n 1 "$summary")

if ((sanitizers)); then
  echo "== AddressSanitizer + UBSan build and tests (build-asan/)"
  cmake -S . -B build-asan -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DAGV_WARNINGS_AS_ERRORS=ON \
        -DAGV_SANITIZE=address,undefined >/dev/null
  cmake --build build-asan -j "$jobs"
  ASAN_OPTIONS=detect_leaks=1:abort_on_error=1 UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1 \
    run_ctest ASan build-asan
fi
if ((fuzz)); then
  seconds=${AGV_FUZZ_SECONDS:-20}
  echo "== fuzzing the wire decoders for ${seconds} s each (build-fuzz/)"
  CC=clang CXX=clang++ cmake -S . -B build-fuzz -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo \
        -DAGV_BUILD_TESTS=OFF -DAGV_BUILD_TOOLS=OFF -DAGV_BUILD_FUZZERS=ON \
        -DAGV_SANITIZE=address,undefined,fuzzer-no-link >/dev/null
  cmake --build build-fuzz -j "$jobs" --target sopas_fuzz nav200_fuzz
  data=../shared/data/sick
  for capture in "$data"/*.json; do
    build/bin/agv-devtool capture-extract "$capture" "build-fuzz/seeds/sopas/$(basename "$capture" .json)" >/dev/null
  done
  for target in sopas_fuzz nav200_fuzz; do
    mkdir -p "build-fuzz/corpus/$target"
    seeds=()
    [[ $target == sopas_fuzz ]] && seeds=(build-fuzz/seeds/sopas/*)
    build-fuzz/bin/$target -max_total_time="$seconds" -max_len=4096 -print_final_stats=1 \
      "build-fuzz/corpus/$target" "${seeds[@]}" 2>"build-fuzz/$target.log" ||
      { tail -40 "build-fuzz/$target.log"; echo "== $target found a crash"; \
        printf '%-8s %-12s %4d entries %9s checks %8d s  FAILED: a crash\n' fuzz "$target" 1 - "$seconds" >>"$summary"; exit 1; }
    echo "$target: $(grep -m1 '^Done' "build-fuzz/$target.log")"
    runs=$(grep -m1 '^Done' "build-fuzz/$target.log" | awk '{print $2}')
    printf '%-8s %-12s %4d entries %9s checks %8d s  %s runs, ok\n' fuzz "$target" 1 - "$seconds" "${runs:-0}" >>"$summary"
  done
fi
