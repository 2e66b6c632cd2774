# Shared settings for every hybridtrack target: warnings and the public include root.
function(hybridtrack_set_warnings target)
  target_compile_options(${target} PRIVATE -Wall -Wextra -Wpedantic -Wshadow
                                           -Wconversion -Wno-sign-conversion)
  if(HYBRIDTRACK_WARNINGS_AS_ERRORS)
    target_compile_options(${target} PRIVATE -Werror)
  endif()
endfunction()

# hybridtrack_module(<name> SOURCES ... PUBLIC_DEPS ... PRIVATE_DEPS ...): a library target
# `hybridtrack_<name>` with the alias `hybridtrack::<name>`. PUBLIC_DEPS: what the module's
# public headers (include/hybridtrack/<name>/) include, so its users get it too;
# PRIVATE_DEPS: what only its sources use. A user links what it includes itself.
function(hybridtrack_module name)
  cmake_parse_arguments(ARG "" "" "SOURCES;PUBLIC_DEPS;PRIVATE_DEPS;DEPS" ${ARGN})
  if(ARG_DEPS)
    message(FATAL_ERROR "hybridtrack_module(${name}): DEPS is gone; say PUBLIC_DEPS (included by a "
                        "public header) or PRIVATE_DEPS (used by the sources only)")
  endif()
  add_library(hybridtrack_${name} ${ARG_SOURCES})
  add_library(hybridtrack::${name} ALIAS hybridtrack_${name})
  target_include_directories(hybridtrack_${name} PUBLIC
    $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/include>)
  target_link_libraries(hybridtrack_${name} PUBLIC ${ARG_PUBLIC_DEPS})
  target_link_libraries(hybridtrack_${name} PRIVATE ${ARG_PRIVATE_DEPS})
  target_compile_features(hybridtrack_${name} PUBLIC cxx_std_23)
  hybridtrack_set_warnings(hybridtrack_${name})
endfunction()
