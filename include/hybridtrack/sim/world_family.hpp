#pragma once
/// A family of simulated operating rooms, one per world seed, for claims that hold beyond the
/// one scripted case they were tuned on. World N (`--scenario world:N`) is or-case's room
/// (its camera, emitter, table steel, tools and free-hand calibration sweep) with what
/// varies from case to case drawn from N:
///  - the stylus' navigation: stretches of 5-40 s of smooth random motion (amplitudes
///    30-110 mm per axis and 10-60 deg, shortest periods 0.5-2.5 s: up to about 440 mm/s and
///    150 deg/s over 40 worlds) with pauses of 0.5-5 s between half of them;
///  - the line of sight: the forearm blocks it after clear stretches of 2-30 s, for
///    0.3-3 s (70 %), 3-10 s (25 %) or 10-25 s (5 %);
///  - static steel near the site, present from the start so the calibration sees it: 0-4
///    retractors (rods 80-200 mm x 4-15 mm) or clamps (spheres of radius 8-25 mm), 150-300 mm
///    from the middle of the stylus' workspace in any direction and orientation, mu_r 50-1000
///    (log-uniform);
///  - the steel instrument brought in and out 0-3 times during navigation, 5-40 s each,
///    60-200 mm from the middle of the workspace.
/// Seeds are split: the train range (tune anything on it) and the disjoint test range
/// (only ever reported, never tuned on). The same seed gives the same world on every run.

#include <cstdint>
#include <optional>
#include <string_view>

#include "hybridtrack/core/error.hpp"
#include "hybridtrack/sim/scene.hpp"

namespace hybridtrack::sim {

/// Changes whenever the generator draws differently (a world's identity for caches).
inline constexpr int kWorldGeneratorVersion = 1;

/// World seeds to tune on.
inline constexpr std::uint64_t kTrainWorldFirst = 1, kTrainWorldLast = 999;
/// World seeds only to report on.
inline constexpr std::uint64_t kTestWorldFirst = 1000, kTestWorldLast = 1999;

enum class WorldSplit : std::uint8_t { Train, Test };

/// The range `world_seed` belongs to; none outside both.
[[nodiscard]] std::optional<WorldSplit> world_split(std::uint64_t world_seed);

/// "train" or "test".
[[nodiscard]] std::string_view to_string(WorldSplit split);

/// World `world_seed` (see the file comment), `duration_s` long (>= 120 s: the calibration
/// sweep and some navigation). Fails naming a seed outside both ranges or a short duration.
[[nodiscard]] Result<Scene> generate_world(std::uint64_t world_seed, double duration_s = 600.0);

/// The world seed of a scenario name "world:N"; none for other names. Fails (via the
/// optional's absence and `parse_world_name`'s error) on "world:" with no number.
[[nodiscard]] Result<std::optional<std::uint64_t>> parse_world_name(std::string_view name);

}  // namespace hybridtrack::sim
