# The session layer: what `run`, `replay` and `collect` share between the libraries and the
# CLI. It never links the simulator (docs/architecture.md, layering rule).
hybridtrack_module(session
  SOURCES
    collector.cpp
    dwell_detector.cpp
    run_config.cpp
  DEPS
    hybridtrack::core
    hybridtrack::io)
target_link_libraries(hybridtrack_session PRIVATE fmt::fmt)
