# The learning side: the per-performer pipeline, the model and its labelling, training,
# folders of labelled clips and the offline study (METHOD.md section 6),
# teaching, evaluation, the report. Above stream/ (recordings, the wire's value types), below
# node/ (which runs the pipelines) and room/.
pkg_check_modules(SODIUM REQUIRED IMPORTED_TARGET libsodium)

add_library(kinespec_learn
  clip_set.cpp
  evaluation.cpp
  model.cpp
  performer.cpp
  report.cpp
  study.cpp
  study_report.cpp
  teaching.cpp
  training.cpp
)
add_library(kinespec::learn ALIAS kinespec_learn)
target_include_directories(kinespec_learn PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/..)
target_link_libraries(kinespec_learn PUBLIC kinespec::stream kinespec::dsp kinespec::mocap
                      PRIVATE nlohmann_json::nlohmann_json PkgConfig::SODIUM)
