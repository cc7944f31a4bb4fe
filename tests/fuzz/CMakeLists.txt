# libFuzzer targets (clang): configure with -DKINESPEC_FUZZ=ON, which also builds every library
# with -fsanitize=fuzzer-no-link,address,undefined. scripts/fuzz.sh builds, seeds and runs them.
foreach(target routing peek bvh asf_amc kspec qtm natnet)
  add_executable(fuzz_${target} fuzz_${target}.cpp)
  target_link_libraries(fuzz_${target} PRIVATE kinespec::node kinespec::bridge)
  target_link_options(fuzz_${target} PRIVATE -fsanitize=fuzzer)
endforeach()
target_compile_definitions(fuzz_routing PRIVATE
  KINESPEC_DEFAULT_MODEL="${CMAKE_SOURCE_DIR}/models/cmu_default.json")
