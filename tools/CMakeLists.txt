add_executable(kinespec
  main.cpp
  cli.cpp
  cmd_design.cpp
  cmd_spectrum.cpp
  cmd_features.cpp
  cmd_positions.cpp
  cmd_profile.cpp
  cmd_model.cpp
  cmd_report.cpp
  cmd_replay.cpp
  cmd_record.cpp
  cmd_keygen.cpp
  cmd_bridge.cpp
  cmd_generate.cpp
  cmd_node.cpp
  cmd_subscribe.cpp
  cmd_train.cpp
  cmd_evaluate.cpp
  cmd_dashboard.cpp
  labelled_set.cpp
  cmd_study.cpp
  clip_arg.cpp
  live_options.cpp
  nats_options.cpp
  sink_options.cpp
  offline_options.cpp
  series_file.cpp
  resources.cpp
  pid_cache.cpp
  nats_free.cpp
)
target_include_directories(kinespec PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(kinespec PRIVATE kinespec::dsp kinespec::mocap kinespec::stream kinespec::learn kinespec::node kinespec::bridge kinespec::room
                      nlohmann_json::nlohmann_json)
target_compile_definitions(kinespec PRIVATE
  KINESPEC_SOURCE_DIR="${CMAKE_SOURCE_DIR}"
  KINESPEC_VERSION="${PROJECT_VERSION}")

# cmake --install: the program, and under share/kinespec what it finds beside itself
# (tools/resources.hpp): the model, the dashboard's page, the study's plot script, the wire
# format, the Python client with its generated module, an example systemd unit.
include(GNUInstallDirs)
install(TARGETS kinespec RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
set(KINESPEC_SHARE ${CMAKE_INSTALL_DATADIR}/kinespec)
install(FILES ${CMAKE_SOURCE_DIR}/models/cmu_default.json DESTINATION ${KINESPEC_SHARE}/models)
install(DIRECTORY ${CMAKE_SOURCE_DIR}/dashboard/ DESTINATION ${KINESPEC_SHARE}/dashboard)
install(FILES study_plots.py DESTINATION ${KINESPEC_SHARE})
install(FILES ${CMAKE_SOURCE_DIR}/proto/kinespec.proto ${CMAKE_SOURCE_DIR}/proto/README.md
        DESTINATION ${KINESPEC_SHARE}/proto)
install(PROGRAMS python_subscriber.py DESTINATION ${KINESPEC_SHARE}/python)
install(FILES ${CMAKE_BINARY_DIR}/python/kinespec_pb2.py DESTINATION ${KINESPEC_SHARE}/python)
install(FILES ${CMAKE_SOURCE_DIR}/scripts/kinespec-node.service DESTINATION ${KINESPEC_SHARE}/systemd)
