find_package(Threads REQUIRED)

hybridtrack_module(fusion
  SOURCES
    arbitration.cpp
    engine.cpp
    engine_defaults.cpp
    pipeline.cpp
    em_bias.cpp
    em_input.cpp
    em_tool.cpp
    pose_filter.cpp
    tool_estimator.cpp
  PUBLIC_DEPS
    hybridtrack::core
    hybridtrack::detection
    hybridtrack::field
    Threads::Threads
  PRIVATE_DEPS
    hybridtrack::registration
    fmt::fmt)
