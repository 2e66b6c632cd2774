find_package(Threads REQUIRED)

hybridtrack_module(fusion
  SOURCES
    arbitration.cpp
    engine.cpp
    engine_defaults.cpp
    pipeline.cpp
    em_bias.cpp
    em_tool.cpp
    pose_filter.cpp
    tool_estimator.cpp
  DEPS
    hybridtrack::core
    hybridtrack::registration
    hybridtrack::detection
    hybridtrack::field
    Threads::Threads)
