#!/usr/bin/env bash
# Sets up and runs every test: bootstrap, a Release build with warnings as errors and its ctest
# suite, the browser UI's tests (node unit tests, playwright-core in Debian's chromium), the same
# C++ tests built with AddressSanitizer and UndefinedBehaviorSanitizer, then a bounded libFuzzer
# run of every wire decoder, seeded with the real recordings.
# Usage: scripts/test.sh [--no-sanitizers] [--no-fuzz]   (AGV_FUZZ_SECONDS=N per target, default 20)
set -euo pipefail
cd "$(dirname "$0")/.."

sanitizers=1
fuzz=1
for arg in "$@"; do
  case "$arg" in
    --no-sanitizers) sanitizers=0 ;;
    --no-fuzz) fuzz=0 ;;
    -h|--help) sed -n '2,6p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) echo "test.sh: unknown argument '$arg'" >&2; exit 2 ;;
  esac
done

scripts/bootstrap.sh
jobs=$(nproc)

echo "== Release build and tests (build/)"
cmake -S . -B build -G Ninja -DCMAKE_BUILD_TYPE=Release -DAGV_WARNINGS_AS_ERRORS=ON >/dev/null
cmake --build build -j "$jobs"
ctest --test-dir build -j "$jobs" --output-on-failure --no-tests=error
echo "== browser UI tests (tests/web/)"
scripts/test-web.sh

if ((sanitizers)); then
  echo "== AddressSanitizer + UBSan build and tests (build-asan/)"
  cmake -S . -B build-asan -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DAGV_WARNINGS_AS_ERRORS=ON \
        -DAGV_SANITIZE=address,undefined >/dev/null
  cmake --build build-asan -j "$jobs"
  ASAN_OPTIONS=detect_leaks=1:abort_on_error=1 UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1 \
    ctest --test-dir build-asan -j "$jobs" --output-on-failure --no-tests=error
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
      { tail -40 "build-fuzz/$target.log"; echo "== $target found a crash"; exit 1; }
    echo "$target: $(grep -m1 '^Done' "build-fuzz/$target.log")"
  done
fi
echo "== all tests passed"
