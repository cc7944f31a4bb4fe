# Bridges from capture systems' streaming protocols to kinespec streams (the node learns no
# vendor format: a bridge sends it kinespec's own frames).
add_library(kinespec_bridge
  natnet.cpp
  bridge_loop.cpp
  natnet_bridge.cpp
  qtm.cpp
  qtm_bridge.cpp
  sender.cpp
  skeleton_stream.cpp
  stream_ids.cpp
)
add_library(kinespec::bridge ALIAS kinespec_bridge)
target_include_directories(kinespec_bridge PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/..)
target_link_libraries(kinespec_bridge PUBLIC kinespec::stream)
