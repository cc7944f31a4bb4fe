add_library(kinespec_dsp
  classifier.cpp
  clip_features.cpp
  embedding.cpp
  cluster.cpp
  bootstrap.cpp
  fft.cpp
  label_smoother.cpp
  filter_design.cpp
  motion.cpp
  offline_filter.cpp
  optimize.cpp
  pose.cpp
  resample.cpp
  sos_filter.cpp
  spectrum.cpp
  templates.cpp
  window_stats.cpp
)
add_library(kinespec::dsp ALIAS kinespec_dsp)
target_include_directories(kinespec_dsp PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/..)
target_link_libraries(kinespec_dsp PUBLIC Eigen3::Eigen PRIVATE PkgConfig::FFTW3)
# The dsp code never reads errno; without it GCC can vectorise sqrt in the spectrum loops.
target_compile_options(kinespec_dsp PRIVATE -fno-math-errno)
