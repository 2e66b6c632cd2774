hybridtrack_module(experiments
  SOURCES
    detection_experiment.cpp
    detection_metrics.cpp
    guarantee.cpp
    sim_session.cpp
    simulated_tracker.cpp
    emulator_source.cpp
    scenario_calibration.cpp
  DEPS
    hybridtrack::core
    hybridtrack::registration
    hybridtrack::detection
    hybridtrack::field
    hybridtrack::fusion
    hybridtrack::io
    hybridtrack::sim
    hybridtrack::devices
    nlohmann_json::nlohmann_json)
# Part of every calibration cache key: a new version never reads an older version's entries.
target_compile_definitions(hybridtrack_experiments PRIVATE HYBRIDTRACK_VERSION="${PROJECT_VERSION}")
