# The session layer: what `run`, `replay` and `collect` share between the libraries and the
# CLI. It never links the simulator (docs/architecture.md, layering rule).
hybridtrack_module(session
  SOURCES
    collector.cpp
    device_session.cpp
    dwell_detector.cpp
    dwell_records_csv.cpp
    replay_samples.cpp
    run_config.cpp
  PUBLIC_DEPS
    hybridtrack::core
    hybridtrack::field
    hybridtrack::fusion
  PRIVATE_DEPS
    hybridtrack::io
    fmt::fmt)
