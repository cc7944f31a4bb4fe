#pragma once
// An invariant of a fuzz target: abort (a finding libFuzzer keeps) with what broke.
#include <cstdio>
#include <cstdlib>

inline void check(bool ok, const char* what) {
  if (!ok) {
    std::fprintf(stderr, "invariant broken: %s\n", what);
    std::abort();
  }
}
