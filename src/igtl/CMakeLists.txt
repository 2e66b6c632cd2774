find_package(Threads REQUIRED)

# Debian's libopenigtlink-dev 1.11 gives variables, not an imported target. Wrap them in an
# INTERFACE target so the module and the tests (which use its client classes) link it the
# same way. SYSTEM: its headers must not trip -Werror. Never include OpenIGTLink_USE_FILE:
# it adds -ftemplate-depth-50 to every C++ flag.
add_library(hybridtrack_openigtlink INTERFACE)
add_library(hybridtrack::openigtlink ALIAS hybridtrack_openigtlink)
target_include_directories(hybridtrack_openigtlink SYSTEM INTERFACE ${OpenIGTLink_INCLUDE_DIRS})
target_link_directories(hybridtrack_openigtlink INTERFACE ${OpenIGTLink_LIBRARY_DIRS})
target_link_libraries(hybridtrack_openigtlink INTERFACE ${OpenIGTLink_LIBRARIES} Threads::Threads)

hybridtrack_module(igtl
  SOURCES
    client_connection.cpp
    output_queue.cpp
    server.cpp
    server_options.cpp
    status_text.cpp
    wire.cpp
  PUBLIC_DEPS
    hybridtrack::core
  PRIVATE_DEPS
    fmt::fmt
    spdlog::spdlog
    Threads::Threads)
target_include_directories(hybridtrack_igtl SYSTEM PRIVATE ${OpenIGTLink_INCLUDE_DIRS})
target_link_directories(hybridtrack_igtl PRIVATE ${OpenIGTLink_LIBRARY_DIRS})
target_link_libraries(hybridtrack_igtl PRIVATE ${OpenIGTLink_LIBRARIES})
