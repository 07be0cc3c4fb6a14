#!/usr/bin/env bash
# The guard against Catch2 entries that run nothing (tests/support/catch_main.cpp), tried on a probe
# executable: a case that asserts passes; a case without an assertion, a name that matches no case
# (one half of a name that catch_discover_tests split at ';') and a ctest entry made of such a half
# all fail; and scripts/test-summary.py fails a ctest report with an entry that ran no check.
# Usage: catch_guard_test.sh PROBE REPO_ROOT
set -uo pipefail
probe=$(realpath "${1:?usage: catch_guard_test.sh PROBE REPO_ROOT}")
root=${2:?usage: catch_guard_test.sh PROBE REPO_ROOT}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
passes=0
failures=0
check() {
  if eval "$2"; then passes=$((passes + 1)); else echo "FAIL: $1"; failures=$((failures + 1)); fi
}

"$probe" "a case that asserts" >"$tmp/ok.out" 2>&1
check "a case that asserts passes" "[[ $? -eq 0 ]] && grep -q 'All tests passed (1 assertion in 1 test case)' '$tmp/ok.out'"
"$probe" "a case that asserts nothing" >"$tmp/none.out" 2>&1
check "a case without an assertion fails" "[[ $? -ne 0 ]] && grep -q 'No assertions in test case' '$tmp/none.out'"
"$probe" "a name with" >"$tmp/half.out" 2>&1
check "a name that matches no case fails" "[[ $? -ne 0 ]] && grep -q 'No test cases matched' '$tmp/half.out'"
"$probe" "a name with; a semicolon" >"$tmp/whole.out" 2>&1
check "the whole name, given as one argument, runs" "[[ $? -eq 0 ]]"

# The same through ctest, as catch_discover_tests registers a split name: the entry is red.
cat >"$tmp/CTestTestfile.cmake" <<CMAKE
add_test([==[probe:a name with]==] "$probe" [==[a name with]==])
add_test([==[probe:a case that asserts]==] "$probe" [==[a case that asserts]==])
CMAKE
ctest --test-dir "$tmp" >"$tmp/ctest.out" 2>&1
check "ctest is red on the split entry" "[[ $? -ne 0 ]] && grep -q '50% tests passed, 1 tests failed out of 2' '$tmp/ctest.out'"

# The summary of the test command reads the counts the entries report; none, or zero, is red.
report() {  # report FILE OUTPUT...: a JUnit report of passed entries with these outputs
  { echo '<testsuite>'
    local i=0
    for out in "${@:2}"; do
      i=$((i + 1))
      echo "<testcase name=\"probe: entry $i\" time=\"0.1\" status=\"run\"><system-out>$out</system-out></testcase>"
    done
    echo '</testsuite>'; } >"$1"
}
report "$tmp/good.xml" "All tests passed (3 assertions in 1 test case)" "12 passed, 0 failed"
"$root/scripts/test-summary.py" Probe "$tmp/good.xml" >"$tmp/good.out" 2>&1
check "a report where every entry ran checks is ok" "[[ $? -eq 0 ]] && grep -Eq 'probe +2 entries +15 checks .* ok$' '$tmp/good.out'"
report "$tmp/empty.xml" "All tests passed (3 assertions in 1 test case)" "probe: started, nothing checked"
"$root/scripts/test-summary.py" Probe "$tmp/empty.xml" >"$tmp/empty.out" 2>&1
check "an entry that reports no checks is red" "[[ $? -eq 1 ]] && grep -q \"'probe: entry 2' passed without running a check\" '$tmp/empty.out'"
report "$tmp/zero.xml" "0 passed, 0 failed"
"$root/scripts/test-summary.py" Probe "$tmp/zero.xml" >/dev/null 2>&1
check "an entry that reports zero checks is red" "[[ $? -eq 1 ]]"

echo "$passes passed, $failures failed"
((failures == 0))
