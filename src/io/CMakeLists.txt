hybridtrack_module(io
  SOURCES
    calibration_csv.cpp
    csv_table.cpp
    text_file.cpp
    plus_sequence.cpp
    sequence_text.cpp
    sequence_writer.cpp
    recording.cpp
    recording_reader.cpp
    plus_import.cpp
    point_pairs_csv.cpp
    pose_series.cpp
    sensor_recording_csv.cpp
    ndi_track_export.cpp
    device_csv.cpp
    body_file.cpp
    toml_text.cpp
    tool_file.cpp
  DEPS
    hybridtrack::core
    nlohmann_json::nlohmann_json)
# PUBLIC: include/hybridtrack/io/toml_text.hpp includes <toml++/toml.h>.
target_link_libraries(hybridtrack_io PUBLIC tomlplusplus::tomlplusplus)
