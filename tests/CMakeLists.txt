include(GoogleTest)

add_executable(dsp_tests dsp_filter_test.cpp dsp_spectrum_test.cpp dsp_cluster_test.cpp dsp_optimize_test.cpp
  dsp_label_test.cpp dsp_templates_test.cpp)
target_link_libraries(dsp_tests PRIVATE kinespec::dsp GTest::gtest_main)
target_compile_definitions(dsp_tests PRIVATE
  KINESPEC_TEST_REFERENCE_DIR="${CMAKE_CURRENT_SOURCE_DIR}/reference")
gtest_discover_tests(dsp_tests DISCOVERY_TIMEOUT 60)

# Command-line tests: real processes checked against scipy/numpy, run with Debian's python3.
set(KINESPEC_PYTHON /usr/bin/python3 CACHE FILEPATH "Python with Debian's numpy/scipy/sklearn")
add_test(NAME cli_dsp COMMAND ${KINESPEC_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/cli_dsp_test.py
         $<TARGET_FILE:kinespec>)

get_filename_component(KINESPEC_DEFAULT_CMU_DIR "${CMAKE_SOURCE_DIR}/../shared/cmu" ABSOLUTE)
get_filename_component(KINESPEC_DEFAULT_BANDAI_DIR "${CMAKE_SOURCE_DIR}/../shared/bandai-1" ABSOLUTE)
add_executable(mocap_tests mocap_test.cpp skeleton_map_test.cpp)
target_link_libraries(mocap_tests PRIVATE kinespec::mocap GTest::gtest_main)
target_compile_definitions(mocap_tests PRIVATE KINESPEC_DEFAULT_CMU_DIR="${KINESPEC_DEFAULT_CMU_DIR}"
  KINESPEC_DEFAULT_BANDAI_DIR="${KINESPEC_DEFAULT_BANDAI_DIR}")
gtest_discover_tests(mocap_tests DISCOVERY_TIMEOUT 60)

add_test(NAME mocap_fk COMMAND ${KINESPEC_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/mocap_fk_test.py
         $<TARGET_FILE:kinespec>)

add_test(NAME replay_record COMMAND ${KINESPEC_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/replay_record_test.py
         $<TARGET_FILE:kinespec> ${CMAKE_BINARY_DIR}/python)
add_test(NAME replay_timing_60s COMMAND ${KINESPEC_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/replay_record_test.py
         $<TARGET_FILE:kinespec> ${CMAKE_BINARY_DIR}/python --timing)
set_tests_properties(replay_timing_60s PROPERTIES TIMEOUT 180)

add_executable(room_tests osc_test.cpp room_state_test.cpp teach_gate_test.cpp)
target_link_libraries(room_tests PRIVATE kinespec::room GTest::gtest_main)
gtest_discover_tests(room_tests DISCOVERY_TIMEOUT 60)

add_executable(bridge_tests bridge_unit_test.cpp)
target_link_libraries(bridge_tests PRIVATE kinespec::bridge GTest::gtest_main)
get_filename_component(KINESPEC_DEFAULT_PROTOCOLS_DIR "${CMAKE_SOURCE_DIR}/../shared/protocols" ABSOLUTE)
target_compile_definitions(bridge_tests PRIVATE KINESPEC_DEFAULT_PROTOCOLS_DIR="${KINESPEC_DEFAULT_PROTOCOLS_DIR}")
gtest_discover_tests(bridge_tests DISCOVERY_TIMEOUT 60)

add_executable(node_tests node_test.cpp colocation_test.cpp shard_test.cpp teaching_test.cpp nats_unit_test.cpp pid_cache_test.cpp
  nats_free_test.cpp ${CMAKE_SOURCE_DIR}/tools/nats_free.cpp
  ${CMAKE_SOURCE_DIR}/tools/pid_cache.cpp)
target_link_libraries(node_tests PRIVATE kinespec::node GTest::gtest_main)
target_compile_definitions(node_tests PRIVATE KINESPEC_DEFAULT_CMU_DIR="${KINESPEC_DEFAULT_CMU_DIR}"
  KINESPEC_DEFAULT_BANDAI_DIR="${KINESPEC_DEFAULT_BANDAI_DIR}"
  KINESPEC_DEFAULT_MODEL="${CMAKE_SOURCE_DIR}/models/cmu_default.json")
gtest_discover_tests(node_tests DISCOVERY_TIMEOUT 60)
add_test(NAME node_e2e COMMAND ${KINESPEC_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/node_e2e_test.py
         $<TARGET_FILE:kinespec> ${CMAKE_BINARY_DIR}/python)
set_tests_properties(node_e2e PROPERTIES TIMEOUT 240)
add_test(NAME study COMMAND ${KINESPEC_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/study_test.py $<TARGET_FILE:kinespec>)
set_tests_properties(study PROPERTIES TIMEOUT 300)
add_test(NAME labels COMMAND ${KINESPEC_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/labels_test.py
         $<TARGET_FILE:kinespec> ${CMAKE_SOURCE_DIR}/models/cmu_default.json)
# (under ASan on the 2-core VM it takes 270-400 s; in Release about 25)
set_tests_properties(labels PROPERTIES TIMEOUT 900)
# teaching from a few examples: bandai-1's ten contents from 2 styles, scored on the others
add_test(NAME few_shot COMMAND ${KINESPEC_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/few_shot_test.py $<TARGET_FILE:kinespec>)
set_tests_properties(few_shot PROPERTIES TIMEOUT 600)
add_test(NAME cross_studio COMMAND ${KINESPEC_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/cross_studio_test.py
         $<TARGET_FILE:kinespec> ${PROJECT_SOURCE_DIR}/models/cmu_default.json)
set_tests_properties(cross_studio PROPERTIES TIMEOUT 600)
add_test(NAME operations COMMAND ${KINESPEC_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/operations_test.py $<TARGET_FILE:kinespec>)
set_tests_properties(operations PROPERTIES TIMEOUT 180)
add_test(NAME dashboard COMMAND ${KINESPEC_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/dashboard_test.py $<TARGET_FILE:kinespec>
         ${CMAKE_BINARY_DIR}/dashboard.png)
set_tests_properties(dashboard PROPERTIES TIMEOUT 180)
add_test(NAME report COMMAND ${KINESPEC_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/report_test.py $<TARGET_FILE:kinespec>)
set_tests_properties(report PROPERTIES TIMEOUT 180)
add_test(NAME teach COMMAND ${KINESPEC_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/teach_test.py $<TARGET_FILE:kinespec>
         ${CMAKE_BINARY_DIR}/teach.png)
set_tests_properties(teach PROPERTIES TIMEOUT 240)
# past one machine: nats-server processes started by the test (docs/nats/*.conf)
add_test(NAME nats_servers COMMAND ${KINESPEC_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/nats_test.py
         $<TARGET_FILE:kinespec> OneServer Readers LeafNode Restart Doors)
set_tests_properties(nats_servers PROPERTIES TIMEOUT 180)
# (alone: it times a failover and counts every frame of 60 performers at 120 Hz)
add_test(NAME nats_cluster COMMAND ${KINESPEC_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/nats_test.py
         $<TARGET_FILE:kinespec> Cluster)
set_tests_properties(nats_cluster PROPERTIES TIMEOUT 180 RUN_SERIAL TRUE)
add_test(NAME install COMMAND ${KINESPEC_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/install_test.py ${CMAKE_BINARY_DIR})
set_tests_properties(install PROPERTIES TIMEOUT 120)

# stream/ parts without sockets: recordings, sequence numbers, signed datagrams
add_executable(stream_tests recording_test.cpp sequence_test.cpp replay_window_test.cpp evaluation_test.cpp
  settings_test.cpp)
target_link_libraries(stream_tests PRIVATE kinespec::learn GTest::gtest_main)
gtest_discover_tests(stream_tests DISCOVERY_TIMEOUT 60)
# the bridge tests in two halves that run side by side (about 60 s each in Release, twice that
# under ASan)
add_test(NAME bridge_qtm COMMAND ${KINESPEC_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/bridge_test.py
         $<TARGET_FILE:kinespec> ${CMAKE_BINARY_DIR}/python QtmBridge QtmRtFacts)
add_test(NAME bridge_natnet COMMAND ${KINESPEC_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/bridge_test.py
         $<TARGET_FILE:kinespec> ${CMAKE_BINARY_DIR}/python NatNetBridge)
set_tests_properties(bridge_qtm bridge_natnet PROPERTIES TIMEOUT 400)
add_test(NAME security COMMAND ${KINESPEC_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/security_test.py
         $<TARGET_FILE:kinespec> ${CMAKE_BINARY_DIR}/python)
set_tests_properties(security PROPERTIES TIMEOUT 180)

# The longest tests first (seconds in Release on the 2-core VM), so that ctest -j2 does not end
# on one of them alone: a fresh clone has no timing of its own to schedule by.
set_tests_properties(bridge_qtm bridge_natnet PROPERTIES COST 80)
set_tests_properties(replay_timing_60s PROPERTIES COST 62)
set_tests_properties(nats_servers PROPERTIES COST 55)
set_tests_properties(operations PROPERTIES COST 44)
set_tests_properties(teach PROPERTIES COST 38)
set_tests_properties(nats_cluster PROPERTIES COST 36)
set_tests_properties(security PROPERTIES COST 34)
set_tests_properties(dashboard PROPERTIES COST 27)
set_tests_properties(report PROPERTIES COST 20)
set_tests_properties(node_e2e PROPERTIES COST 19)
set_tests_properties(labels cross_studio study PROPERTIES COST 15)
