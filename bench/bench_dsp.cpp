// Benchmarks of the per-frame and per-update work of the live pipeline.
//   cmake -S . -B build -DCMAKE_BUILD_TYPE=Release -DKINESPEC_BUILD_BENCH=ON
//   cmake --build build --target bench_dsp && build/bench/bench_dsp
#include <benchmark/benchmark.h>

#include <cmath>
#include <vector>

#include "dsp/filter_design.hpp"
#include "dsp/sos_filter.hpp"
#include "dsp/spectrum.hpp"

namespace kd = kinespec::dsp;

// One 48-channel frame (16 joints x 3 axes) through a causal low-pass cascade.
static void BM_FilterFrame48(benchmark::State& state) {
  const auto kind = state.range(0) == 0 ? kd::FilterKind::butterworth : kd::FilterKind::chebyshev1;
  const int order = static_cast<int>(state.range(1));
  kd::SosFilterBank bank(kd::design({kind, order, 6.0, 120.0, 0.5}), 48);
  // 256 precomputed frames, cycled, so the loop measures the filter and not the input.
  std::vector<double> frames(256 * 48), out(48);
  for (std::size_t i = 0; i < frames.size(); ++i)
    frames[i] = std::sin(0.01 * double(i / 48) + double(i % 48));
  std::size_t f = 0;
  for (auto _ : state) {
    bank.process(std::span<const double>(frames).subspan(48 * f, 48), out);
    f = (f + 1) & 255;
    benchmark::DoNotOptimize(out.data());
    benchmark::ClobberMemory();
  }
  state.SetLabel(std::string(kd::to_string(kind)) + " order " + std::to_string(order));
}
BENCHMARK(BM_FilterFrame48)->Args({0, 4})->Args({1, 4})->Args({0, 10});

// One feature update: Hann window of 480 samples, 2048-point FFT, PSD, q1 and qc.
static void BM_FeatureUpdate(benchmark::State& state) {
  const std::size_t n = static_cast<std::size_t>(state.range(0));
  std::vector<double> v(n);
  for (std::size_t i = 0; i < n; ++i) v[i] = 1.0 + std::sin(0.1 * double(i)) + 0.01 * double(i % 5);
  kd::SpectrumAnalyzer an(n, 1.0 / 120.0, {2.0, 3.0});
  for (auto _ : state) {
    const auto f = an.features(v);
    benchmark::DoNotOptimize(f);
  }
  state.SetLabel("N=" + std::to_string(n) + " N_ZP=" + std::to_string(an.n_zp()));
}
BENCHMARK(BM_FeatureUpdate)->Arg(480)->Arg(2048);

// The PSD alone (window, FFT, |V|^2), to see what q1 and qc add.
static void BM_PsdOnly(benchmark::State& state) {
  std::vector<double> v(480);
  for (std::size_t i = 0; i < v.size(); ++i) v[i] = 1.0 + std::sin(0.1 * double(i));
  kd::SpectrumAnalyzer an(v.size(), 1.0 / 120.0);
  for (auto _ : state) benchmark::DoNotOptimize(an.psd(v).data());
}
BENCHMARK(BM_PsdOnly);

// The FFT alone, for comparison.
static void BM_RealFft2048(benchmark::State& state) {
  kd::RealFft fft(2048);
  for (std::size_t i = 0; i < 2048; ++i) fft.input()[i] = std::sin(0.1 * double(i));
  for (auto _ : state) {
    fft.execute();
    benchmark::DoNotOptimize(fft.output().data());
  }
}
BENCHMARK(BM_RealFft2048);

BENCHMARK_MAIN();
