find_package(Boost 1.74 REQUIRED)  # Boost.Math quantiles (header-only)

hybridtrack_module(detection
  SOURCES
    body_snapshot.cpp
    combined_detector.cpp
    detector_set.cpp
    noise_model.cpp
    device_quality_detector.cpp
    optical_cross_check_detector.cpp
    pair_distance_detector.cpp
    shape_detector.cpp
    temporal_detector.cpp
  PUBLIC_DEPS
    hybridtrack::core
    Boost::headers
  PRIVATE_DEPS
    hybridtrack::registration
    fmt::fmt)
