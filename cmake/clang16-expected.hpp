// Forced include (-include) of the clang 16 presets (fuzz, tidy): clang 16 reports
// __cpp_concepts as 201907L, so libstdc++ 12's <expected> leaves std::expected out (it asks
// for 202002L), although clang 16 compiles it. Raised here, in a system header, where
// redefining the macro draws no warning.
#pragma clang system_header
#undef __cpp_concepts
#define __cpp_concepts 202002L
