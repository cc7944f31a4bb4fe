add_executable(bench_dsp bench_dsp.cpp)
target_link_libraries(bench_dsp PRIVATE kinespec::dsp benchmark::benchmark)
