find_package(Threads REQUIRED)  # bounded_queue.hpp: std::mutex, std::condition_variable

hybridtrack_module(core
  SOURCES
    error.cpp
    pose.cpp
    sample.cpp
    statistics.cpp
    tool_definition.cpp
    tracking_status.cpp
  PUBLIC_DEPS
    Eigen3::Eigen
    Threads::Threads
  PRIVATE_DEPS
    fmt::fmt)
