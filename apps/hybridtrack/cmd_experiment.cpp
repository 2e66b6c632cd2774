// `hybridtrack experiment NAME|all --out DIR`: the paper's tables and figures reproduced in
// the simulated world, with the paper's published values, the paper's method in our world
// and our best method side by side (experiment.hpp); REPORT.md links them all.
#include <fmt/format.h>

#include <chrono>
#include <ctime>
#include <map>
#include <mutex>
#include <set>
#include <thread>

#include "commands.hpp"
#include "experiment.hpp"
#include "hybridtrack/io/text_file.hpp"

namespace hybridtrack::app {

void ExperimentContext::add_section(const std::string& name, std::string markdown) const {
  std::lock_guard lock(*sections_mutex);
  (*sections)[name] = std::move(markdown);
}

ExperimentStep ExperimentContext::step(std::string label, std::vector<std::string> args) const {
  std::string file = label;
  for (char& ch : file) {
    if (!std::isalnum(static_cast<unsigned char>(ch)) && ch != '.') ch = '-';
  }
  return ExperimentStep{std::move(label), std::move(args), work_dir / "logs" / (file + ".log")};
}

Result<nlohmann::json> read_json_file(const std::filesystem::path& path) {
  auto text = io::read_text_file(path);
  if (!text) return std::unexpected(text.error());
  nlohmann::json j = nlohmann::json::parse(*text, nullptr, false);
  if (j.is_discarded()) return fail(ErrorCode::Parse, fmt::format("{}: not JSON", path.string()));
  return j;
}

namespace {

const std::vector<std::string> kNames{"table1", "table2", "table3", "fig5", "fig6", "guarantee"};

struct ExperimentArgs {
  std::string name;
  std::string out_dir;
  std::uint64_t seed = 1;
  bool quick = false;
  unsigned jobs = 0;
  bool quiet = false;
};

std::string utc_now() {
  const std::time_t t = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&t, &tm);
  char text[32];
  std::strftime(text, sizeof text, "%Y-%m-%dT%H:%M:%SZ", &tm);
  return text;
}

int run_experiment(const ExperimentArgs& a) {
  const auto start = std::chrono::steady_clock::now();
  if (a.out_dir.find_first_of("'\"\\") != std::string::npos) {
    fmt::print(stderr, "error: --out: '{}' has a quote or backslash (the plot scripts name it)\n", a.out_dir);
    return kExitUsage;
  }
  const std::set<std::string> want =
      a.name == "all" ? std::set<std::string>(kNames.begin(), kNames.end()) : std::set<std::string>{a.name};
  std::map<std::string, std::string> sections;
  std::mutex sections_mutex;
  ExperimentContext c;
  c.out_dir = std::filesystem::absolute(a.out_dir);
  c.work_dir = c.out_dir / "work";
  c.seed = a.seed;
  c.quick = a.quick;
  c.sections = &sections;
  c.sections_mutex = &sections_mutex;
  std::error_code ec;
  std::filesystem::create_directories(c.work_dir / "logs", ec);
  if (ec) {
    fmt::print(stderr, "error: --out: cannot create {}: {}\n", c.work_dir.string(), ec.message());
    return kExitInputError;
  }
  std::vector<ExperimentJob> jobs;
  add_accuracy_jobs(c, want.contains("table1"), want.contains("table3"), jobs);
  add_detection_jobs(c, want.contains("table2"), want.contains("fig5"), want.contains("fig6"), jobs);
  if (want.contains("guarantee")) add_guarantee_jobs(c, jobs);
  const unsigned workers = a.jobs > 0 ? a.jobs : std::max(1U, std::thread::hardware_concurrency());
  if (auto r = run_experiment_jobs(jobs, workers, !a.quiet); !r) {
    fmt::print(stderr, "error: {}\n", r.error().message);
    return kExitInputError;
  }
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();

  std::string report = "# hybridtrack experiments\n\n";
  report += fmt::format(
      "`hybridtrack experiment {} --seed {}{}`: hybridtrack {}, {}, {:.0f} s on {} worker{} "
      "(the commands each step ran and their logs are in `work/`).\n\n",
      a.name, a.seed, a.quick ? " --quick" : "", HYBRIDTRACK_VERSION, utc_now(), wall, workers,
      workers == 1 ? "" : "s");
  report += "| experiment | data |\n|---|---|\n";
  for (const std::string& n : kNames) {
    if (want.contains(n)) report += fmt::format("| [{0}](#{0}) | [{0}.json]({0}.json) |\n", n);
  }
  report += "\n";
  for (const std::string& n : kNames) {
    if (want.contains(n) && sections.contains(n)) report += fmt::format("<a id=\"{}\"></a>\n\n{}\n", n, sections[n]);
  }
  if (auto w = io::write_text_file_atomic(c.out_dir / "REPORT.md", report); !w) {
    fmt::print(stderr, "error: {}\n", w.error().message);
    return kExitInputError;
  }
  fmt::print("{}", report);
  fmt::print("\nwritten: {}/REPORT.md in {:.1f} s\n", c.out_dir.string(), wall);
  return kExitOk;
}

}  // namespace

void add_experiment_command(CLI::App& app, int& exit_code) {
  auto a = std::make_shared<ExperimentArgs>();
  auto* cmd = app.add_subcommand(
      "experiment", "Reproduce the paper's tables and figures beside our methods: JSON, Markdown, plots, REPORT.md");
  std::vector<std::string> names = kNames;
  names.push_back("all");
  cmd->add_option("name", a->name, "table1, table2, table3, fig5, fig6, guarantee or all")
      ->required()
      ->check(CLI::IsMember(names));
  cmd->add_option("--out", a->out_dir, "Output folder (created if missing)")->required();
  cmd->add_option("--seed", a->seed, "Noise seed of the first simulated run (others count up from it)");
  cmd->add_flag("--quick", a->quick, "Reduced sizes (tests): 1 seed x 120 s guarantee, a 90 s strip");
  cmd->add_option("--jobs", a->jobs, "Worker processes at once (default: the number of cores)")
      ->check(CLI::Range(1, 64));
  cmd->add_flag("--quiet", a->quiet, "No progress bar");
  cmd->callback([a, &exit_code] { exit_code = run_experiment(*a); });
}

}  // namespace hybridtrack::app
