# The layering rule (docs/architecture.md): the hardware path (the libraries a run on real
# devices uses, and the session layer) never includes a header of the simulator, the
# simulated devices, the protocol emulators or the research code. Run as a CTest test:
#   cmake -DROOT=<source dir> -P cmake/CheckLayering.cmake
# It lists every offending include with its file and line and fails; the link rule is
# checked when the project is configured (hybridtrack_check_layering in the top CMakeLists).
set(hardware_path core registration io field detection fusion igtl devices session)
set(forbidden "hybridtrack/sim/" "hybridtrack/simdevices/" "hybridtrack/emulators/" "hybridtrack/experiments/")
set(offences "")
set(checked 0)
foreach(module IN LISTS hardware_path)
  file(GLOB_RECURSE files "${ROOT}/src/${module}/*.cpp" "${ROOT}/src/${module}/*.hpp"
                          "${ROOT}/include/hybridtrack/${module}/*.hpp")
  foreach(f IN LISTS files)
    math(EXPR checked "${checked} + 1")
    file(STRINGS "${f}" lines REGEX "^[ \t]*#[ \t]*include")
    foreach(line IN LISTS lines)
      foreach(bad IN LISTS forbidden)
        string(FIND "${line}" "${bad}" at)
        if(NOT at EQUAL -1)
          file(RELATIVE_PATH rel "${ROOT}" "${f}")
          string(APPEND offences "  ${rel}: ${line}\n")
        endif()
      endforeach()
    endforeach()
  endforeach()
endforeach()
if(checked LESS 100)
  message(FATAL_ERROR "layering: only ${checked} files found under ${ROOT}: wrong ROOT?")
endif()
if(offences)
  message(FATAL_ERROR "layering: the hardware path includes simulator headers:\n${offences}")
endif()
message(STATUS "layering: ${checked} files of the hardware path (${hardware_path}) include no simulator header")
