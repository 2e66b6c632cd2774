find_package(ZLIB REQUIRED)  # crc32 of calibration files

hybridtrack_module(field
  SOURCES
    calibrate.cpp
    calibration_file.cpp
    cross_validation.cpp
    em_corrector.cpp
    grid_lut.cpp
    jitter_law_fit.cpp
    local_error_map.cpp
    motion_jitter.cpp
    model_json.cpp
    polynomial_model.cpp
    rbf_model.cpp
  PUBLIC_DEPS
    hybridtrack::core
    hybridtrack::io
    nlohmann_json::nlohmann_json
  PRIVATE_DEPS
    hybridtrack::registration
    fmt::fmt
    ZLIB::ZLIB)
