#include "cli.hpp"

#include <cctype>
#include <charconv>
#include <cmath>
#include <fstream>
#include <utility>

namespace kinespec::cli {

void Args::load_config() {
  const auto path = value("config");
  if (!path) return;
  std::ifstream in(*path);
  if (!in) throw UsageError("--config " + *path + ": cannot open");
  std::vector<std::string> pre;
  std::string line;
  int n = 0;
  while (std::getline(in, line)) {
    ++n;
    const auto hash = line.find('#');
    if (hash != std::string::npos) line.erase(hash);
    auto trim = [](std::string x) {
      const auto b = x.find_first_not_of(" \t\r");
      if (b == std::string::npos) return std::string();
      return x.substr(b, x.find_last_not_of(" \t\r") - b + 1);
    };
    line = trim(line);
    if (line.empty()) continue;
    auto cut = line.find('=');
    if (cut == std::string::npos) cut = line.find_first_of(" \t");
    const std::string key = trim(line.substr(0, cut));
    const std::string val = cut == std::string::npos ? "true" : trim(line.substr(cut + 1));
    if (key.empty() || key[0] == '-' || val.empty())
      throw UsageError(*path + ":" + std::to_string(n) + ": expected 'key = value'");
    pre.push_back("--" + key);
    origin_["--" + key] = *path + ":" + std::to_string(n);
    if (val != "true") pre.push_back(val);
  }
  tokens_.insert(tokens_.begin(), pre.begin(), pre.end());
}

bool Args::help() {
  bool h = false;
  std::erase_if(tokens_, [&](const std::string& t) {
    if (t == "--help" || t == "-h") return h = true;
    return false;
  });
  return h;
}

bool Args::flag(const std::string& name) {
  const std::string key = "--" + name;
  bool found = false;
  std::erase_if(tokens_, [&](const std::string& t) {
    if (t == key) return found = true;
    return false;
  });
  return found;
}

std::vector<std::string> Args::values(const std::string& name) {
  const std::string key = "--" + name;
  std::vector<std::string> out;
  std::vector<std::string> rest;
  for (std::size_t i = 0; i < tokens_.size(); ++i) {
    const std::string& t = tokens_[i];
    if (t == key) {
      if (i + 1 >= tokens_.size()) throw UsageError(key + " needs a value");
      out.push_back(tokens_[++i]);
    } else if (t.rfind(key + "=", 0) == 0) {
      out.push_back(t.substr(key.size() + 1));
    } else {
      rest.push_back(t);
    }
  }
  tokens_ = std::move(rest);
  return out;
}

std::optional<std::string> Args::value(const std::string& name) {
  auto v = values(name);
  if (v.empty()) return std::nullopt;
  return v.back();
}

std::string Args::value_or(const std::string& name, const std::string& fallback) {
  return value(name).value_or(fallback);
}

std::string Args::required(const std::string& name) {
  auto v = value(name);
  if (!v) throw UsageError("--" + name + " is required");
  return *v;
}

double parse_double(const std::string& token, const std::string& what) {
  double v = 0;
  const char* end = token.data() + token.size();
  auto [p, ec] = std::from_chars(token.data(), end, v);
  if (ec != std::errc() || p != end || !std::isfinite(v)) {
    throw UsageError(what + ": '" + token + "' is not a finite number");
  }
  return v;
}

long long parse_integer(const std::string& token, const std::string& what) {
  long long v = 0;
  const char* end = token.data() + token.size();
  auto [p, ec] = std::from_chars(token.data(), end, v);
  if (ec != std::errc() || p != end) throw UsageError(what + ": '" + token + "' is not an integer");
  return v;
}

std::string Args::where(const std::string& key) const {
  const auto it = origin_.find(key);
  return it == origin_.end() ? "" : it->second + ": ";
}

std::optional<double> Args::number(const std::string& name) {
  auto v = value(name);
  if (!v) return std::nullopt;
  return parse_double(*v, where("--" + name) + "--" + name);
}

double Args::number_or(const std::string& name, double fallback) {
  return number(name).value_or(fallback);
}

std::optional<long long> Args::integer(const std::string& name) {
  auto v = value(name);
  if (!v) return std::nullopt;
  return parse_integer(*v, where("--" + name) + "--" + name);
}

long long Args::integer_or(const std::string& name, long long fallback) {
  return integer(name).value_or(fallback);
}

std::vector<std::string> Args::positionals() {
  for (const std::string& t : tokens_) {
    if (t.size() > 1 && t[0] == '-' && !(t.size() > 1 && (std::isdigit(t[1]) || t[1] == '.'))) {
      throw UsageError(where(t) + "unknown option '" + t + "'");
    }
  }
  return std::exchange(tokens_, {});
}

void Args::finish() {
  if (!tokens_.empty()) {
    const std::string& t = tokens_.front();
    throw UsageError(t.rfind("-", 0) == 0 ? where(t) + "unknown option '" + t + "'"
                                          : "unexpected argument '" + t + "'");
  }
}

}  // namespace kinespec::cli
