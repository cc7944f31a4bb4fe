add_executable(bench_dsp bench_dsp.cpp)
target_link_libraries(bench_dsp PRIVATE kinespec::dsp benchmark::benchmark)

get_filename_component(KINESPEC_DEFAULT_CMU_DIR "${CMAKE_SOURCE_DIR}/../shared/cmu" ABSOLUTE)
add_executable(bench_mocap bench_mocap.cpp)
target_link_libraries(bench_mocap PRIVATE kinespec::mocap benchmark::benchmark)
target_compile_definitions(bench_mocap PRIVATE KINESPEC_DEFAULT_CMU_DIR="${KINESPEC_DEFAULT_CMU_DIR}")

# (its NATS messages freed as the kinespec program frees them: tools/nats_free.cpp)
add_executable(load_node load_node.cpp ${CMAKE_SOURCE_DIR}/tools/nats_free.cpp)
target_link_libraries(load_node PRIVATE kinespec::learn)
target_compile_definitions(load_node PRIVATE KINESPEC_DEFAULT_CMU_DIR="${KINESPEC_DEFAULT_CMU_DIR}"
  KINESPEC_NATS_DIR="${PROJECT_SOURCE_DIR}/docs/nats"
  KINESPEC_NATS_TLS_SCRIPT="${PROJECT_SOURCE_DIR}/scripts/nats_tls.sh")

add_executable(bench_node bench_node.cpp)
target_link_libraries(bench_node PRIVATE kinespec::node benchmark::benchmark)
target_compile_definitions(bench_node PRIVATE KINESPEC_DEFAULT_CMU_DIR="${KINESPEC_DEFAULT_CMU_DIR}"
  KINESPEC_DEFAULT_MODEL="${CMAKE_SOURCE_DIR}/models/cmu_default.json")
