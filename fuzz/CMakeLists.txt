# libFuzzer targets, one per parser (clang 16 only: the fuzz preset builds everything with
# -fsanitize=fuzzer-no-link,address,undefined; scripts/fuzz runs them).
function(hybridtrack_fuzz name)
  add_executable(${name} ${name}.cpp)
  target_link_libraries(${name} PRIVATE ${ARGN})
  target_link_options(${name} PRIVATE -fsanitize=fuzzer)
endfunction()

hybridtrack_fuzz(fob_records_fuzz hybridtrack::devices)
hybridtrack_fuzz(ndi_reply_fuzz hybridtrack::devices)
hybridtrack_fuzz(capture_log_fuzz hybridtrack::devices)
hybridtrack_fuzz(igtl_message_fuzz hybridtrack::igtl)
hybridtrack_fuzz(plus_sequence_fuzz hybridtrack::io)
hybridtrack_fuzz(csv_fuzz hybridtrack::io)
hybridtrack_fuzz(run_config_fuzz hybridtrack::session)
hybridtrack_fuzz(body_file_fuzz hybridtrack::io)
hybridtrack_fuzz(calibration_file_fuzz hybridtrack::field nlohmann_json::nlohmann_json)
hybridtrack_fuzz(scene_file_fuzz hybridtrack::sim)
hybridtrack_fuzz(tool_file_fuzz hybridtrack::io)
hybridtrack_fuzz(ndi_track_fuzz hybridtrack::io)
hybridtrack_fuzz(device_csv_fuzz hybridtrack::io)

# The binary seeds of fuzz/corpus, from the project's encoders (scripts/fuzz --seed).
add_executable(make_corpus make_corpus.cpp)
target_link_libraries(make_corpus PRIVATE hybridtrack::devices hybridtrack::igtl fmt::fmt)
