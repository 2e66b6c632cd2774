// gnuplot for `hybridtrack experiment`: one script, a PNG and an SVG.
#include <fmt/format.h>
#include <sys/wait.h>

#include <cmath>
#include <cstdlib>

#include "experiment.hpp"
#include "hybridtrack/io/text_file.hpp"

namespace hybridtrack::app {

Result<void> gnuplot(const std::filesystem::path& dir, const std::string& name, const std::string& script, int width,
                     int height) {
  const std::filesystem::path gp = dir / (name + ".gp");
  if (auto w = io::write_text_file_atomic(gp, script); !w) return w;
  for (const std::string kind : {"png", "svg"}) {
    const std::string terminal = kind == "png" ? fmt::format("pngcairo size {},{} noenhanced font ',10'", width, height)
                                               : fmt::format("svg size {},{} noenhanced font ',10'", width, height);
    const std::filesystem::path image = dir / fmt::format("{}.{}", name, kind);
    const std::string cmd = fmt::format("gnuplot -e \"set terminal {}; set output '{}'\" '{}' 2>'{}.log'", terminal,
                                        image.string(), gp.string(), (dir / name).string());
    const int rc = std::system(cmd.c_str());  // our own script, paths of our own output folder
    if (rc != 0) {
      const int code = WIFEXITED(rc) ? WEXITSTATUS(rc) : -1;
      return fail(ErrorCode::Io, fmt::format("gnuplot failed on {} (exit {}{}; see {}.log)", gp.string(), code,
                                             code == 127 ? ": gnuplot is not installed (Debian: gnuplot-nox)" : "",
                                             (dir / name).string()));
    }
  }
  std::error_code ec;
  std::filesystem::remove(dir / (name + ".log"), ec);
  return {};
}

std::string mean_sd(double mean, double sd) {
  if (!std::isfinite(mean)) return "-";
  return std::isfinite(sd) ? fmt::format("{:.2f} ± {:.2f}", mean, sd) : fmt::format("{:.2f}", mean);
}

}  // namespace hybridtrack::app
