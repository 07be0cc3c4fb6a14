// Test cases for tests/tools/catch_guard_test.sh, which checks that our Catch2 main fails an entry
// that runs nothing. Not registered with ctest: two of these fail on purpose.
#include <catch2/catch.hpp>

TEST_CASE("a case that asserts", "[probe]") { CHECK(1 + 1 == 2); }

TEST_CASE("a case that asserts nothing", "[probe]") {}

// catch_discover_tests would register this as two entries, "a name with" and "a semicolon".
TEST_CASE("a name with; a semicolon", "[probe]") { CHECK(true); }
