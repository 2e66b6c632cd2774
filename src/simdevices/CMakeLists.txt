hybridtrack_module(simdevices
  SOURCES
    device_figures.cpp
    em_noise_model.cpp
    environment_change.cpp
    sim_session.cpp
    simulated_tracker.cpp
    emulator_source.cpp
    scenario_calibration.cpp
    scene_truth.cpp
  PUBLIC_DEPS
    hybridtrack::core
    hybridtrack::registration
    hybridtrack::detection
    hybridtrack::field
    hybridtrack::fusion
    hybridtrack::io
    hybridtrack::sim
    hybridtrack::devices
    hybridtrack::emulators
    hybridtrack::session  # scene_truth.hpp: a session::TruthSource
  PRIVATE_DEPS
    fmt::fmt
    nlohmann_json::nlohmann_json)
# Part of every calibration cache key: a new version never reads an older version's entries.
target_compile_definitions(hybridtrack_simdevices PRIVATE HYBRIDTRACK_VERSION="${PROJECT_VERSION}")
