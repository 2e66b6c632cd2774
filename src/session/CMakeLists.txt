# The session layer: what `run`, `replay` and `collect` share between the libraries and the
# CLI. It never links the simulator (docs/architecture.md, layering rule).
hybridtrack_module(session
  SOURCES
    bound_coverage.cpp
    calibration_steps.cpp
    collector.cpp
    device_session.cpp
    dwell_detector.cpp
    dwell_records_csv.cpp
    freehand_pairs.cpp
    pose_csv_writer.cpp
    pose_history.cpp
    pose_tally.cpp
    receive_jitter.cpp
    replay_samples.cpp
    run_config.cpp
    session_outputs.cpp
  PUBLIC_DEPS
    hybridtrack::core
    hybridtrack::field
    hybridtrack::fusion
    hybridtrack::igtl  # session_outputs.hpp: the server's options and figures
    hybridtrack::io    # session_outputs.hpp: the recording's header
    hybridtrack::registration  # calibration_steps.hpp: the clock alignment's report
  PRIVATE_DEPS
    fmt::fmt
    spdlog::spdlog)
