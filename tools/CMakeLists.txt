add_executable(kinespec
  main.cpp
  cli.cpp
  cmd_design.cpp
  cmd_spectrum.cpp
  cmd_features.cpp
  cmd_positions.cpp
  cmd_replay.cpp
  cmd_record.cpp
  cmd_generate.cpp
  cmd_node.cpp
  cmd_subscribe.cpp
  cmd_train.cpp
  cmd_evaluate.cpp
  cmd_dashboard.cpp
  labelled_set.cpp
  cmd_study.cpp
  clip_set.cpp
  node_options.cpp
  pipeline_options.cpp
  series_file.cpp
)
target_include_directories(kinespec PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(kinespec PRIVATE kinespec::dsp kinespec::mocap kinespec::stream kinespec::room
                      nlohmann_json::nlohmann_json)
target_compile_definitions(kinespec PRIVATE
  KINESPEC_DEFAULT_MODEL="${CMAKE_SOURCE_DIR}/models/cmu_default.json"
  KINESPEC_SOURCE_DIR="${CMAKE_SOURCE_DIR}"
  KINESPEC_VERSION="${PROJECT_VERSION}"
  KINESPEC_DASHBOARD_DIR="${CMAKE_SOURCE_DIR}/dashboard")
