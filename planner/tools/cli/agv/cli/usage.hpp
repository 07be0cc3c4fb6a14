#pragma once

// How the command-line tools (agv-plan, agv-devtool, agv-sim, agvd) word a CLI11 parse error:
// an argument nothing takes is named first, then a flag whose value is wrong or missing. One
// place, so that the four tools say the same thing the same way (their tests assert the words).
#include <CLI/CLI.hpp>
#include <cstdlib>
#include <string>

namespace agv::cli {

/// What differs between the tools' words.
struct Wording {
  bool subcommands = false;       ///< an unknown first word is "unknown subcommand 'X'"
  bool stray_is_option = false;   ///< every argument nothing takes is "unknown option X", as typed
  bool short_options = true;      ///< "-x" is an unknown option (else only "--x" is)
  bool negative_numbers = false;  ///< "-4" is a stray value, not an option
};

/// The message for a parse error of `app`; `first` is the first argument on the command line.
inline std::string usageMessage(const CLI::App& app, const CLI::ParseError& e, const std::string& first, const Wording& w) {
  if (w.subcommands && app.get_subcommands().empty() && !first.empty() && first[0] != '-') {
    return "unknown subcommand '" + first + "'";
  }
  for (const std::string& a : app.remaining(true)) {
    if (w.stray_is_option) return "unknown option " + a;
    char* end = nullptr;
    const bool number = (std::strtod(a.c_str(), &end), end != a.c_str() && *end == '\0');
    const bool dashed = w.short_options ? a.size() > 1 && a[0] == '-' : a.size() > 2 && a.rfind("--", 0) == 0;
    if (dashed && !(w.negative_numbers && number)) return "unknown option " + a.substr(0, a.find('='));
    return "unexpected argument '" + a + "'";
  }
  std::string what = e.what();
  const auto colon = what.find(": ");
  if (dynamic_cast<const CLI::ValidationError*>(&e) != nullptr && colon != std::string::npos) {
    return what.erase(colon, 1);  // "--count: must be ..." -> "--count must be ..."
  }
  if (dynamic_cast<const CLI::ArgumentMismatch*>(&e) != nullptr && colon != std::string::npos && what.size() > 8 &&
      what.compare(what.size() - 8, 8, " missing") == 0) {
    return "option " + what.substr(0, colon) + " needs a value";  // "--seed: 1 required N missing"
  }
  return what;
}

/// A CLI11 check of an integer in min..max, read as strtol reads the whole text (base 10); CLI11
/// converts the canonical decimal the check leaves. The message says "must be an integer in
/// MIN..MAX", and with `echo` the value that was given.
inline CLI::Validator integerIn(long min, long max, bool echo = false) {
  return CLI::Validator(
      [min, max, echo](std::string& v) -> std::string {
        char* end = nullptr;
        const long n = std::strtol(v.c_str(), &end, 10);
        if (v.empty() || *end != '\0' || n < min || n > max) {
          return "must be an integer in " + std::to_string(min) + ".." + std::to_string(max) + (echo ? ", got '" + v + "'" : "");
        }
        v = std::to_string(n);
        return {};
      },
      "");
}

/// A number above `above` and at most `max` (a rate, a time limit), echoing what was given.
inline CLI::Validator numberAbove(double above, double max) {
  return CLI::Validator(
      [above, max](std::string& v) -> std::string {
        char* end = nullptr;
        const double x = std::strtod(v.c_str(), &end);
        if (v.empty() || *end != '\0' || !(x > above && x <= max)) {
          return "must be a number above " + std::to_string(static_cast<long>(above)) + " and at most " +
                 std::to_string(static_cast<long>(max)) + ", got '" + v + "'";
        }
        return {};
      },
      "");
}

}  // namespace agv::cli
