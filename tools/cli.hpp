#pragma once
/// \file cli.hpp
/// Minimal command-line parsing for the kinespec subcommands: `--name VALUE`, `--name=VALUE`,
/// flags and positionals. Options are looked up by the command; anything left unclaimed is a
/// usage error.

#include <map>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

namespace kinespec::cli {

/// A usage mistake: printed with a pointer to --help, exit status 2.
struct UsageError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

class Args {
 public:
  explicit Args(std::vector<std::string> tokens) : tokens_(std::move(tokens)) {}

  /// Treats the short option `short_name` (e.g. "-o") as `--long_name`.
  void alias(const std::string& short_name, const std::string& long_name) {
    for (auto& t : tokens_)
      if (t == short_name) t = "--" + long_name;
  }
  /// If `--config FILE` is present, reads FILE (one `key = value` or `key value` per line, `#`
  /// comments; `key = true` for a flag) and puts its options before the command line's, so the
  /// command line wins. Throws UsageError naming FILE:LINE on a malformed line.
  void load_config();
  /// True if --help or -h was given.
  [[nodiscard]] bool help();
  /// Removes and returns whether `--name` was present.
  [[nodiscard]] bool flag(const std::string& name);
  /// Removes and returns the value of `--name V` / `--name=V` (the last one if repeated).
  [[nodiscard]] std::optional<std::string> value(const std::string& name);
  /// Every value of a repeatable option, in order.
  [[nodiscard]] std::vector<std::string> values(const std::string& name);
  [[nodiscard]] std::string value_or(const std::string& name, const std::string& fallback);
  [[nodiscard]] std::optional<double> number(const std::string& name);
  [[nodiscard]] double number_or(const std::string& name, double fallback);
  [[nodiscard]] std::optional<long long> integer(const std::string& name);
  [[nodiscard]] long long integer_or(const std::string& name, long long fallback);
  [[nodiscard]] std::string required(const std::string& name);
  /// The remaining tokens; throws UsageError if one of them looks like an unknown option.
  [[nodiscard]] std::vector<std::string> positionals();
  /// The tokens as they are now, untouched.
  [[nodiscard]] const std::vector<std::string>& positionals_raw() const { return tokens_; }
  /// Throws UsageError if anything is left.
  void finish();
  /// "FILE:LINE: " if option `key` ("--name") came from the --config file, else "".
  [[nodiscard]] std::string where(const std::string& key) const;

 private:
  std::vector<std::string> tokens_;
  std::map<std::string, std::string> origin_;  // config option -> "FILE:LINE"
};

/// Parses a whole token as a double / integer, or throws UsageError naming `what`.
[[nodiscard]] double parse_double(const std::string& token, const std::string& what);
[[nodiscard]] long long parse_integer(const std::string& token, const std::string& what);

}  // namespace kinespec::cli
