# Shared settings for every hybridtrack target: warnings and the public include root.
function(hybridtrack_set_warnings target)
  target_compile_options(${target} PRIVATE -Wall -Wextra -Wpedantic -Wshadow
                                           -Wconversion -Wno-sign-conversion)
  if(HYBRIDTRACK_WARNINGS_AS_ERRORS)
    target_compile_options(${target} PRIVATE -Werror)
  endif()
endfunction()

# hybridtrack_module(<name> SOURCES ... DEPS ...): a library target
# `hybridtrack_<name>` with the alias `hybridtrack::<name>`.
function(hybridtrack_module name)
  cmake_parse_arguments(ARG "" "" "SOURCES;DEPS" ${ARGN})
  add_library(hybridtrack_${name} ${ARG_SOURCES})
  add_library(hybridtrack::${name} ALIAS hybridtrack_${name})
  target_include_directories(hybridtrack_${name} PUBLIC
    $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/include>)
  target_link_libraries(hybridtrack_${name} PUBLIC ${ARG_DEPS})
  target_compile_features(hybridtrack_${name} PUBLIC cxx_std_23)
  hybridtrack_set_warnings(hybridtrack_${name})
endfunction()
