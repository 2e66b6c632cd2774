find_package(GTest REQUIRED)
include(GoogleTest)

# Real recordings from other projects live in ../shared/realdata beside the checkout;
# tests that read them skip when it is absent.
set(HYBRIDTRACK_REALDATA_DIR "${PROJECT_SOURCE_DIR}/../shared/realdata" CACHE PATH
    "Folder of real tracker recordings (tests skip when it does not exist)")

# hybridtrack_test(<name> SOURCES ... DEPS ...): one GoogleTest executable whose test
# cases are registered with CTest one by one.
function(hybridtrack_test name)
  cmake_parse_arguments(ARG "" "" "SOURCES;DEPS;PROPERTIES" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE ${ARG_DEPS} GTest::gtest GTest::gmock GTest::gtest_main)
  target_include_directories(${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  target_compile_definitions(${name} PRIVATE
    HYBRIDTRACK_REALDATA_DIR="${HYBRIDTRACK_REALDATA_DIR}"
    HYBRIDTRACK_TEST_DATA_DIR="${CMAKE_CURRENT_SOURCE_DIR}/data")
  hybridtrack_set_warnings(${name})
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES ${ARG_PROPERTIES})
endfunction()

hybridtrack_test(core_test
  SOURCES core/pose_test.cpp core/tracking_status_test.cpp core/statistics_test.cpp core/bounded_queue_test.cpp
  DEPS hybridtrack::core)

hybridtrack_test(registration_test
  SOURCES registration/point_registration_test.cpp
          registration/robust_registration_test.cpp
          registration/pivot_calibration_test.cpp
          registration/hand_eye_test.cpp
          registration/offset_search_test.cpp
          registration/temporal_calibration_test.cpp
          registration/clock_alignment_test.cpp
          registration/registered_time_offset_test.cpp
  DEPS hybridtrack::registration)

hybridtrack_test(field_test
  SOURCES field/grid_lut_test.cpp field/polynomial_model_test.cpp field/rbf_model_test.cpp
          field/cross_validation_test.cpp field/model_json_test.cpp field/calibration_file_test.cpp
          field/em_corrector_test.cpp field/calibrate_test.cpp field/jitter_law_fit_test.cpp field/motion_jitter_test.cpp
          field/local_error_map_test.cpp
  DEPS hybridtrack::field)

hybridtrack_test(detection_test
  SOURCES support/allocation_probe.cpp
          detection/pair_distance_detector_test.cpp detection/shape_detector_test.cpp
          detection/optical_cross_check_detector_test.cpp detection/device_quality_detector_test.cpp
          detection/temporal_detector_test.cpp detection/combined_detector_test.cpp
          detection/detector_set_test.cpp
  DEPS hybridtrack::detection hybridtrack::registration)

# The hardware path includes no simulator header (cmake/CheckLayering.cmake).
add_test(NAME Layering.HardwarePathIncludesNoSimulatorHeader
  COMMAND ${CMAKE_COMMAND} -DROOT=${PROJECT_SOURCE_DIR} -P ${PROJECT_SOURCE_DIR}/cmake/CheckLayering.cmake)

hybridtrack_test(session_test
  SOURCES session/collector_test.cpp session/run_config_test.cpp session/device_session_test.cpp
          session/pose_tally_test.cpp session/session_outputs_test.cpp session/calibration_steps_test.cpp
          session/receive_jitter_test.cpp session/pose_history_test.cpp support/allocation_probe.cpp
  DEPS hybridtrack::session hybridtrack::io fmt::fmt)
target_compile_definitions(session_test PRIVATE HYBRIDTRACK_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

hybridtrack_test(fusion_test
  SOURCES fusion/arbitration_test.cpp fusion/pose_filter_test.cpp fusion/em_bias_test.cpp
          fusion/em_tool_test.cpp fusion/tool_estimator_test.cpp fusion/engine_test.cpp
          fusion/pipeline_test.cpp fusion/em_input_test.cpp
  DEPS hybridtrack::fusion hybridtrack::field hybridtrack::detection)

hybridtrack_test(io_test
  SOURCES io/csv_table_test.cpp io/plus_sequence_test.cpp io/point_pairs_csv_test.cpp
          io/pose_series_test.cpp io/calibration_csv_test.cpp io/sensor_recording_csv_test.cpp
          io/body_file_test.cpp io/tool_file_test.cpp io/plus_device_test.cpp
          io/sequence_writer_test.cpp io/recording_test.cpp io/ndi_track_export_test.cpp io/device_csv_test.cpp
          support/allocation_probe.cpp
  DEPS hybridtrack::io fmt::fmt)
target_compile_definitions(io_test PRIVATE HYBRIDTRACK_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

hybridtrack_test(cli_test
  SOURCES integration/cli_test.cpp integration/calibration_cli_test.cpp integration/detect_cli_test.cpp
          integration/run_cli_test.cpp integration/serve_cli_test.cpp integration/decode_cli_test.cpp
          integration/worlds_cli_test.cpp
  DEPS hybridtrack::io hybridtrack::igtl hybridtrack::openigtlink hybridtrack::experiments nlohmann_json::nlohmann_json
       fmt::fmt)
target_compile_definitions(cli_test PRIVATE HYBRIDTRACK_EXE="$<TARGET_FILE:hybridtrack>"
                                            HYBRIDTRACK_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(cli_test hybridtrack)

# The real-tracker workflow on emulated trackers: per EM tracker, a fixture runs the
# emulators on the or-case calibration session, `collect` and `calibrate-session` (about a
# minute, in real time), and hardware_test runs on the session folder it wrote.
set(HYBRIDTRACK_EMULATED_DIR "${CMAKE_CURRENT_BINARY_DIR}/emulated-sessions")
foreach(em fob ndi-aurora)
  add_test(NAME emulated_calibration_${em}
    COMMAND bash ${PROJECT_SOURCE_DIR}/scripts/emulated-hardware --em ${em} --session ${HYBRIDTRACK_EMULATED_DIR}/${em}
            --links ${HYBRIDTRACK_EMULATED_DIR}/${em}-links --exe $<TARGET_FILE:hybridtrack> calibrate)
  set_tests_properties(emulated_calibration_${em} PROPERTIES FIXTURES_SETUP emulated_sessions TIMEOUT 300)
endforeach()
hybridtrack_test(hardware_test
  SOURCES integration/hardware_cli_test.cpp
  DEPS nlohmann_json::nlohmann_json
  PROPERTIES FIXTURES_REQUIRED emulated_sessions ENVIRONMENT HYBRIDTRACK_EMULATED_DIR=${HYBRIDTRACK_EMULATED_DIR})
target_compile_definitions(hardware_test PRIVATE HYBRIDTRACK_EXE="$<TARGET_FILE:hybridtrack>"
                                                 HYBRIDTRACK_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(hardware_test hybridtrack)


hybridtrack_test(sim_test
  SOURCES sim/em_field_test.cpp sim/em_solver_test.cpp sim/occluders_test.cpp sim/optical_tracker_test.cpp
          sim/scene_file_test.cpp sim/trajectory_test.cpp sim/world_test.cpp sim/temporal_offset_test.cpp
          sim/world_family_test.cpp
  DEPS hybridtrack::sim hybridtrack::registration fmt::fmt)
target_compile_definitions(sim_test PRIVATE HYBRIDTRACK_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

# Whole-scenario runs: slower (about 10-20 s each in release), so a target of their own.
# One `paper-lab` run, written by a CTest fixture, is shared by every test that reads it.
set(HYBRIDTRACK_PAPER_LAB_DIR "${CMAKE_CURRENT_BINARY_DIR}/paper-lab-run")
add_test(NAME paper_lab_simulation
  COMMAND hybridtrack simulate --scenario paper-lab --out ${HYBRIDTRACK_PAPER_LAB_DIR} --quiet)
set_tests_properties(paper_lab_simulation PROPERTIES FIXTURES_SETUP paper_lab TIMEOUT 300)
hybridtrack_test(scenario_test
  SOURCES sim/scenario_ranges_test.cpp sim/simulation_files_test.cpp
  DEPS hybridtrack::sim hybridtrack::io hybridtrack::registration
  PROPERTIES FIXTURES_REQUIRED paper_lab ENVIRONMENT HYBRIDTRACK_PAPER_LAB_DIR=${HYBRIDTRACK_PAPER_LAB_DIR})
add_dependencies(scenario_test hybridtrack)

# The detection experiments of `paper-lab` (the paper's Table 2, Figs. 5-6) and `or-case`
# (the issue's targets): one `hybridtrack detect` run each (about 20-30 s in release),
# written by fixtures and checked by detection_scenario_test.
set(HYBRIDTRACK_DETECT_DIR "${CMAKE_CURRENT_BINARY_DIR}/detect-runs")
add_test(NAME paper_lab_detection
  COMMAND hybridtrack detect --scenario paper-lab --out ${HYBRIDTRACK_DETECT_DIR}/paper-lab --quiet)
add_test(NAME or_case_detection
  COMMAND hybridtrack detect --scenario or-case --out ${HYBRIDTRACK_DETECT_DIR}/or-case --quiet)
set_tests_properties(paper_lab_detection or_case_detection PROPERTIES FIXTURES_SETUP detection_runs TIMEOUT 600)
hybridtrack_test(detection_scenario_test
  SOURCES integration/detection_scenario_test.cpp
  DEPS nlohmann_json::nlohmann_json
  PROPERTIES FIXTURES_REQUIRED detection_runs ENVIRONMENT HYBRIDTRACK_DETECT_DIR=${HYBRIDTRACK_DETECT_DIR})
add_dependencies(detection_scenario_test hybridtrack)

# The experiment suite (`hybridtrack experiment all --quick`, about 30 s), written by a
# fixture and checked against its documented keys and the paper's ranges.
set(HYBRIDTRACK_EXPERIMENT_DIR "${CMAKE_CURRENT_BINARY_DIR}/experiment-run")
add_test(NAME experiment_suite
  COMMAND hybridtrack experiment all --quick --quiet --out ${HYBRIDTRACK_EXPERIMENT_DIR})
set_tests_properties(experiment_suite PROPERTIES FIXTURES_SETUP experiment_run TIMEOUT 900)
hybridtrack_test(experiment_test
  SOURCES integration/experiment_test.cpp
  DEPS nlohmann_json::nlohmann_json
  PROPERTIES FIXTURES_REQUIRED experiment_run ENVIRONMENT HYBRIDTRACK_EXPERIMENT_DIR=${HYBRIDTRACK_EXPERIMENT_DIR})
target_compile_definitions(experiment_test PRIVATE HYBRIDTRACK_EXE="$<TARGET_FILE:hybridtrack>")
add_dependencies(experiment_test hybridtrack)

hybridtrack_test(experiments_test
  SOURCES experiments/detection_metrics_test.cpp experiments/detection_experiment_test.cpp
          experiments/guarantee_test.cpp experiments/safety_invariant_test.cpp experiments/world_guarantee_test.cpp
          experiments/corrupting_faults_test.cpp
  DEPS hybridtrack::experiments hybridtrack::simdevices hybridtrack::sim)

hybridtrack_test(simdevices_test
  SOURCES simdevices/scenario_calibration_test.cpp simdevices/sim_session_test.cpp
          simdevices/em_noise_model_test.cpp simdevices/simulated_tracker_test.cpp
  DEPS hybridtrack::simdevices fmt::fmt)

hybridtrack_test(igtl_test
  SOURCES igtl/wire_test.cpp igtl/server_test.cpp igtl/server_fault_test.cpp support/allocation_probe.cpp
  DEPS hybridtrack::igtl hybridtrack::openigtlink spdlog::spdlog)

hybridtrack_test(fob_driver_test
  SOURCES
    emulators/fob_emulator_test.cpp
    devices/fob_tracker_test.cpp
    support/allocation_probe.cpp
  DEPS
    hybridtrack::devices
    hybridtrack::emulators)

hybridtrack_test(ndi_driver_test
  SOURCES
    emulators/ndi_emulator_test.cpp
    devices/ndi_tracker_test.cpp
    support/allocation_probe.cpp
  DEPS
    hybridtrack::devices
    hybridtrack::emulators)

hybridtrack_test(devices_test
  SOURCES
    devices/capture_log_test.cpp
    devices/fob_protocol_test.cpp
    devices/ndi_protocol_test.cpp
    devices/ndi_version_test.cpp
    devices/ndi_capture_test.cpp
    devices/capture_decoder_test.cpp
    devices/transport_test.cpp
    devices/tracker_test.cpp
    emulators/emulator_test.cpp
    devices/tracker_runner_test.cpp
    devices/replay_tracker_test.cpp
    support/allocation_probe.cpp
  DEPS
    hybridtrack::devices
    hybridtrack::emulators
    fmt::fmt)
