# The protocol emulators (Flock of Birds, NDI Polaris and Aurora) on a pty or TCP: for tests,
# `hybridtrack emulate` and the simulated devices; not part of the production devices library.
hybridtrack_module(emulators
  SOURCES
    emulator.cpp
    fob_emulator.cpp
    ndi_emulator.cpp
  PUBLIC_DEPS
    hybridtrack::core
    hybridtrack::devices
  PRIVATE_DEPS
    fmt::fmt)
