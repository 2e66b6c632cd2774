# The shipped scenarios are embedded in the library so `--scenario NAME` works anywhere.
set(HYBRIDTRACK_SCENARIO_FILES
  ${PROJECT_SOURCE_DIR}/configs/scenarios/or-case.toml
  ${PROJECT_SOURCE_DIR}/configs/scenarios/paper-lab.toml)
set(embedded_header ${CMAKE_CURRENT_BINARY_DIR}/generated/embedded_scenarios.hpp)
add_custom_command(
  OUTPUT ${embedded_header}
  COMMAND ${CMAKE_COMMAND} -DOUT=${embedded_header} "-DFILES=${HYBRIDTRACK_SCENARIO_FILES}"
          -P ${PROJECT_SOURCE_DIR}/cmake/EmbedScenarios.cmake
  DEPENDS ${HYBRIDTRACK_SCENARIO_FILES} ${PROJECT_SOURCE_DIR}/cmake/EmbedScenarios.cmake
  COMMENT "Embedding scenarios"
  VERBATIM)

hybridtrack_module(sim
  SOURCES
    em_field.cpp
    em_solver.cpp
    occluders.cpp
    optical_tracker.cpp
    scenarios.cpp
    scene_file.cpp
    simulation_files.cpp
    trajectory.cpp
    world.cpp
    world_family.cpp
    ${embedded_header}
  PUBLIC_DEPS
    hybridtrack::core
  PRIVATE_DEPS
    hybridtrack::registration
    hybridtrack::io
    fmt::fmt
    tomlplusplus::tomlplusplus)
target_include_directories(hybridtrack_sim PRIVATE ${CMAKE_CURRENT_BINARY_DIR}/generated)
