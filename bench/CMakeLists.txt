# Google Benchmark suites, one executable per module; scripts/bench runs them all.
add_executable(registration_bench registration_bench.cpp)
target_link_libraries(registration_bench PRIVATE hybridtrack::registration benchmark::benchmark benchmark::benchmark_main)
hybridtrack_set_warnings(registration_bench)

add_executable(sim_bench sim_bench.cpp)
target_link_libraries(sim_bench PRIVATE hybridtrack::sim benchmark::benchmark benchmark::benchmark_main)
hybridtrack_set_warnings(sim_bench)

add_executable(field_bench field_bench.cpp)
target_link_libraries(field_bench PRIVATE hybridtrack::field benchmark::benchmark benchmark::benchmark_main)
hybridtrack_set_warnings(field_bench)

add_executable(detection_bench detection_bench.cpp)
target_link_libraries(detection_bench PRIVATE hybridtrack::detection benchmark::benchmark benchmark::benchmark_main)
hybridtrack_set_warnings(detection_bench)

add_executable(fusion_bench fusion_bench.cpp)
target_link_libraries(fusion_bench PRIVATE hybridtrack::fusion hybridtrack::simdevices hybridtrack::sim
                                           hybridtrack::field benchmark::benchmark benchmark::benchmark_main)
hybridtrack_set_warnings(fusion_bench)

add_executable(igtl_bench igtl_bench.cpp)
target_link_libraries(igtl_bench PRIVATE hybridtrack::igtl benchmark::benchmark benchmark::benchmark_main)
hybridtrack_set_warnings(igtl_bench)

add_executable(devices_bench devices_bench.cpp)
target_link_libraries(devices_bench PRIVATE hybridtrack::devices benchmark::benchmark benchmark::benchmark_main)
hybridtrack_set_warnings(devices_bench)
