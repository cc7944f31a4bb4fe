add_executable(kinespec
  main.cpp
  cli.cpp
  cmd_design.cpp
  cmd_spectrum.cpp
  series_file.cpp
)
target_include_directories(kinespec PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(kinespec PRIVATE kinespec::dsp nlohmann_json::nlohmann_json)
