add_executable(hybridtrack
  cmd_bench.cpp
  cmd_calibrate.cpp
  cmd_correct.cpp
  cmd_decode.cpp
  cmd_detect.cpp
  cmd_emulate.cpp
  cmd_detect_recording.cpp
  detect_report.cpp
  cmd_evaluate.cpp
  cmd_handeye.cpp
  cmd_pivot.cpp
  cmd_register.cpp
  cmd_replay.cpp
  cmd_run.cpp
  cmd_simulate.cpp
  json_output.cpp
  main.cpp
  run_devices.cpp
  run_setup.cpp
  session_feed.cpp
  session_outputs.cpp
  startup_calibration.cpp
  validators.cpp)
add_executable(hybridtrack::app ALIAS hybridtrack)
target_link_libraries(hybridtrack PRIVATE
  hybridtrack::core
  hybridtrack::registration
  hybridtrack::field
  hybridtrack::io
  hybridtrack::sim
  hybridtrack::detection
  hybridtrack::experiments
  hybridtrack::fusion
  hybridtrack::igtl
  hybridtrack::devices
  CLI11::CLI11
  nlohmann_json::nlohmann_json
  fmt::fmt
  spdlog::spdlog)
target_compile_definitions(hybridtrack PRIVATE HYBRIDTRACK_VERSION="${PROJECT_VERSION}")
hybridtrack_set_warnings(hybridtrack)
set_target_properties(hybridtrack PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR})
