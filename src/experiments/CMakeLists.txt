hybridtrack_module(experiments
  SOURCES
    detection_experiment.cpp
    detection_metrics.cpp
    scenario_calibration.cpp
  DEPS
    hybridtrack::core
    hybridtrack::detection
    hybridtrack::field
    hybridtrack::io
    hybridtrack::sim
    nlohmann_json::nlohmann_json)
# Part of every calibration cache key: a new version never reads an older version's entries.
target_compile_definitions(hybridtrack_experiments PRIVATE HYBRIDTRACK_VERSION="${PROJECT_VERSION}")
