add_library(kinespec_mocap
  asf_amc.cpp
  bvh.cpp
  detect_profile.cpp
  feature_input.cpp
  profile.cpp
  skeleton_map.cpp
  skeleton.cpp
)
add_library(kinespec::mocap ALIAS kinespec_mocap)
target_include_directories(kinespec_mocap PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/..)
target_link_libraries(kinespec_mocap PUBLIC kinespec::dsp Eigen3::Eigen)
