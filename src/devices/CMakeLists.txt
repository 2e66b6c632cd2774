# Three parts, each a folder here and under include/hybridtrack/devices/: protocol (the
# capture-log reader and the Flock of Birds and NDI codecs and capture decoders), transport
# (serial, pty, TCP links) and drivers (the Tracker state machine, its runner thread and the
# device drivers). The emulators are a target of their own (src/emulators).
hybridtrack_module(devices
  SOURCES
    protocol/capture_log.cpp
    protocol/fob_protocol.cpp
    protocol/fob_command.cpp
    protocol/fob_examine.cpp
    protocol/fob_record.cpp
    protocol/fob_framer.cpp
    protocol/ndi_crc.cpp
    protocol/ndi_command.cpp
    protocol/ndi_replies.cpp
    protocol/ndi_text_tracking.cpp
    protocol/ndi_binary_tracking.cpp
    protocol/ndi_sample.cpp
    protocol/ndi_version.cpp
    protocol/fob_capture_decoder.cpp
    protocol/ndi_capture_decoder.cpp
    transport/fd_io.cpp
    transport/line_channel.cpp
    transport/transport.cpp
    transport/serial_transport.cpp
    transport/pty_pair.cpp
    transport/tcp_transport.cpp
    transport/tcp_listener.cpp
    drivers/tracker.cpp
    drivers/tracker_runner.cpp
    drivers/replay_tracker.cpp
    drivers/fob_tracker.cpp
    drivers/ndi_tracker.cpp
  PUBLIC_DEPS
    hybridtrack::core
    fmt::fmt  # include/hybridtrack/devices/protocol/ndi_fields.hpp includes <fmt/format.h>
  PRIVATE_DEPS
    hybridtrack::io
    spdlog::spdlog
    util)  # openpty
# Private headers of one part used by another (drivers/ndi_tracker.cpp: protocol/ndi_framing.hpp).
target_include_directories(hybridtrack_devices PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
