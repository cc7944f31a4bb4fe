find_package(cppzmq REQUIRED)
find_package(Boost 1.74 REQUIRED)
pkg_check_modules(SODIUM REQUIRED IMPORTED_TARGET libsodium)
# The wire and what carries it: the protocol's value types, UDP / ZeroMQ / NATS, keys,
# recordings and replay, names and files from outside. Below learn/ and node/.
# NATS between machines (docs/nats.md): Debian's libnats-dev, the C client
pkg_check_modules(NATS REQUIRED IMPORTED_TARGET libnats)

add_library(kinespec_stream
  log.cpp
  atomic_file.cpp
  nats.cpp
  nkeys.cpp
  control_client.cpp
  text.cpp
  crc32c.cpp
  curve.cpp
  datagram_keys.cpp
  recording.cpp
  replay.cpp
  settings.cpp
  transport.cpp
  update_source.cpp
  wire.cpp
)
add_library(kinespec::stream ALIAS kinespec_stream)
target_include_directories(kinespec_stream PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/..)
target_link_libraries(kinespec_stream PUBLIC kinespec::dsp kinespec::mocap kinespec::proto
                      cppzmq Boost::headers Threads::Threads PRIVATE nlohmann_json::nlohmann_json PkgConfig::SODIUM PkgConfig::NATS)
