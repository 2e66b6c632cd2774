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
///    from the middle of the stylus' workspace in any direction and orientation (generator 2:
///    moved out where that is too near a sensor or the emitter, see below), mu_r 50-1000
///    (log-uniform);
///  - the steel instrument brought in and out 0-3 times during navigation, 5-40 s each,
///    60-200 mm from the middle of the workspace.
/// Generator 2 keeps all of that (drawn as before: the same seed gives the same navigation,
/// occlusions, instrument visits and far steel as generator 1) and adds, from a separate
/// stream of the seed, the imperfections of real rooms and devices:
///  - optical tracker: stated latency 20 ms (`OpticalTrackerConfig::stated_latency_s`, what
///    a user is told); true latency = stated + normal(0, 4 ms) clipped to +-10 ms; host
///    jitter uniform [0, j) with j drawn in 0-3 ms;
///  - EM device: true latency 5-40 ms; jitter j in 0-5 ms; field noise x0.7-1.8 of or-case's
///    (0.35-0.9 mm at 305 mm); Student-t noise tails with 3-30 degrees of freedom
///    (log-uniform), Gaussian in 30 % of worlds; interference bursts in 40 % of worlds
///    (0.2-2 per minute, 0.2-2 s long, noise x5-20); coil gain drift of -0.003..+0.003 per
///    hour per coil;
///  - a bent stylus marker in 30 % of worlds: one LED (any of the 16) 0.3-1.5 mm off its
///    design position in any direction, while the tracker fits the design geometry;
///  - the patient reference moves besides the table: breathing in half of the worlds (a
///    sine of amplitude 0.5-3 mm, half the peak-to-peak excursion, at 0.15-0.35 Hz, within
///    30 deg of vertical), and 0-2 bumps during navigation (after the sweep's 62 s + 5 s and
///    10 s before the end, not during the table tilt): a 2-15 mm shift in any direction over
///    0.3 s that stays (an event each); it gives no free-hand calibration pairs
///    (`ToolSpec::freehand_pairs`: nobody moves it to calibrate);
///  - close steel with short-range structure: 0-4 more static pieces (rods 60-200 x 3-12 mm,
///    spheres of radius 5-20 mm, mu_r 50-1000 log-uniform) whose closest approach to any EM
///    sensor's path over the scene is drawn log-uniform in 30-200 mm (placed from a point of
///    the stylus sensors' path before 120 s and pushed out until its closest approach is the
///    drawn one within 1 mm; else, or within 50 mm of the emitter, placed again up to 20
///    times, then left out), present from the start so the calibration sees them;
///  - clearance: no static piece (generator 1's far steel included) has its surface within
///    30 mm of a sensor's path or 50 mm of the emitter; generator 1 could put one on the
///    emitter, so such a piece is moved out, as few mm as it takes.
/// Seeds are split: the train range (tune anything on it) and the disjoint test range
/// (only ever reported, never tuned on). The same seed gives the same world on every run.

#include <cstdint>
#include <optional>
#include <string_view>

#include "hybridtrack/core/error.hpp"
#include "hybridtrack/sim/scene.hpp"

namespace hybridtrack::sim {

/// Changes whenever the generator draws differently (a world's identity for caches).
inline constexpr int kWorldGeneratorVersion = 2;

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

/// Distance from `p_world` to the surface of the static distorter `steel` as it sits at
/// t = 0 (world frame, mm; negative inside): for a sphere |p - c| - radius, for a rod the
/// distance to its axis segment less half its diameter.
[[nodiscard]] double steel_surface_distance_mm(const DistorterSpec& steel, const Eigen::Vector3d& p_world);

/// The world seed of a scenario name "world:N"; none for other names. Fails (via the
/// optional's absence and `parse_world_name`'s error) on "world:" with no number.
[[nodiscard]] Result<std::optional<std::uint64_t>> parse_world_name(std::string_view name);

}  // namespace hybridtrack::sim
