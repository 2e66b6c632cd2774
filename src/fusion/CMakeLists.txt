hybridtrack_module(fusion
  SOURCES
    arbitration.cpp
  DEPS
    hybridtrack::core)
