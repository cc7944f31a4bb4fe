#pragma once
/// \file simd.hpp
/// KINESPEC_CLONES: a loop's function built for AVX-512, AVX2 and baseline x86-64, the one the CPU
/// runs picked at load time (GCC's target_clones; other compilers build it once). For loops over
/// independent elements or fixed partial sums: nothing is reassociated, so each build computes
/// the same expression (the AVX-512 one may fuse a multiply and an add).

#if defined(__x86_64__) && defined(__GNUC__) && !defined(__clang__)
#define KINESPEC_CLONES __attribute__((target_clones("avx512f", "avx2", "default")))
#else
#define KINESPEC_CLONES
#endif
