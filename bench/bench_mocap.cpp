// BVH parse + forward kinematics throughput on the largest clip of ../shared/cmu.
//   build/bench/bench_mocap [--benchmark_filter=...]   (KINESPEC_CMU_DIR overrides the folder)
#include <benchmark/benchmark.h>

#include <cstdlib>
#include <string>

#include "mocap/readers.hpp"
#include "mocap/skeleton.hpp"

namespace km = kinespec::mocap;

static std::string largest_clip() {
  const char* env = std::getenv("KINESPEC_CMU_DIR");
  return std::string(env ? env : KINESPEC_DEFAULT_CMU_DIR) + "/indian/94_04.bvh";  // 4.0 MB
}

static void BM_BvhParseAndFk(benchmark::State& state) {
  const std::string path = largest_clip();
  std::size_t joint_frames = 0;
  for (auto _ : state) {
    const km::Clip c = km::read_bvh(path);
    km::Pose pose;
    const std::size_t nch = c.skeleton.channel_count();
    for (std::size_t f = 0; f < c.frames; ++f) {
      km::forward_kinematics(c.skeleton, c.values.data() + f * nch, pose);
      benchmark::DoNotOptimize(pose.positions.data());
    }
    joint_frames += c.frames * c.skeleton.joints.size();
  }
  state.counters["joint_frames_per_s"] =
      benchmark::Counter(double(joint_frames), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_BvhParseAndFk)->Unit(benchmark::kMillisecond);

static void BM_BvhParseOnly(benchmark::State& state) {
  const std::string path = largest_clip();
  for (auto _ : state) benchmark::DoNotOptimize(km::read_bvh(path).values.data());
}
BENCHMARK(BM_BvhParseOnly)->Unit(benchmark::kMillisecond);

BENCHMARK_MAIN();
