# The live node: its inputs, shards of streams and their threads, the control socket, teaching
# and model swaps, the recording, status. Above learn/ and stream/.
add_library(kinespec_node
  colocation.cpp
  control.cpp
  inputs.cpp
  model_switch.cpp
  recorder.cpp
  signed_input.cpp
  node.cpp
  shard.cpp
  shard_runner.cpp
)
add_library(kinespec::node ALIAS kinespec_node)
target_include_directories(kinespec_node PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/..)
target_link_libraries(kinespec_node PUBLIC kinespec::learn kinespec::stream
                      PRIVATE nlohmann_json::nlohmann_json)
