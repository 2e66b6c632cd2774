hybridtrack_module(registration
  SOURCES
    pivot_calibration.cpp
    point_registration.cpp
    robust_registration.cpp
  DEPS
    hybridtrack::core)
