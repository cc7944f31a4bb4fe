find_package(Boost 1.74 REQUIRED)
pkg_check_modules(LIBLO REQUIRED IMPORTED_TARGET liblo)
pkg_check_modules(SODIUM REQUIRED IMPORTED_TARGET libsodium)

# The rehearsal room: the dashboard server (Boost.Beast) and OSC out (liblo), a subscriber of
# the node like any other client.
add_library(kinespec_room
  dashboard.cpp
  http_session.cpp
  listener.cpp
  node_reader.cpp
  osc.cpp
  room_state.cpp
  shared_state.cpp
  teach_gate.cpp
  teach_relay.cpp
  update_json.cpp
  websocket_session.cpp
)
add_library(kinespec::room ALIAS kinespec_room)
target_include_directories(kinespec_room PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/..)
target_link_libraries(kinespec_room PUBLIC kinespec::learn kinespec::stream nlohmann_json::nlohmann_json
                      PRIVATE PkgConfig::LIBLO PkgConfig::SODIUM Boost::headers)
target_compile_definitions(kinespec_room PRIVATE KINESPEC_VERSION="${PROJECT_VERSION}")
