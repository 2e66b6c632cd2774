hybridtrack_module(io
  SOURCES
    calibration_csv.cpp
    csv_table.cpp
    text_file.cpp
    plus_sequence.cpp
    point_pairs_csv.cpp
    pose_series.cpp
    sensor_recording_csv.cpp
    body_file.cpp
    run_config.cpp
  DEPS
    hybridtrack::core
    nlohmann_json::nlohmann_json)
target_link_libraries(hybridtrack_io PRIVATE tomlplusplus::tomlplusplus)
