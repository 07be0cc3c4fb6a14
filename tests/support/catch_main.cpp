// The main of every Catch2 test executable: Catch2's own, with two of its warnings always on.
// Catch2 2.x exits 0 when a name matches no test case (catch_discover_tests splits a name at ';'
// into two that match nothing) and passes a test case that asserts nothing. With NoTests and
// NoAssertions on, both fail, however the executable is run (ctest, by hand, a single case).
// The command line cannot carry both: Catch2 2.13 takes -w only once.
#define CATCH_CONFIG_RUNNER
#include <catch2/catch.hpp>

int main(int argc, char* argv[]) {
  Catch::Session session;
  if (const int status = session.applyCommandLine(argc, argv); status != 0) return status;
  auto& config = session.configData();
  config.warnings = static_cast<Catch::WarnAbout::What>(config.warnings | Catch::WarnAbout::NoAssertions |
                                                        Catch::WarnAbout::NoTests);
  return session.run();
}
