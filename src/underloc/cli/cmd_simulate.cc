// requires: underloc_simulate
// `underloc simulate`: write a synthetic underwater survey with exact ground truth.
#include <spdlog/spdlog.h>

#include <iostream>
#include <memory>
#include <optional>

#include "underloc/cli/command.h"
#include "underloc/core/error.h"
#include "underloc/simulate/options.h"
#include "underloc/simulate/simulator.h"

namespace {

struct SimulateArgs {
  std::string out;
  std::string preset;
  std::string config;
  std::optional<std::uint64_t> seed;
  std::optional<int> visits;
  std::optional<double> size_m;
  std::optional<int> images_per_visit;
  std::optional<std::string> texture_dir;
  bool print_config = false;
  bool quiet = false;
};

underloc::cli::CommandRegistrar reg(
    "simulate",
    "Write a synthetic underwater survey (V visits of one site, VSLAM-LAB layout) with exact "
    "ground truth: homographies, positions, change masks",
    [](CLI::App& app) {
      auto a = std::make_shared<SimulateArgs>();
      app.add_option("--out", a->out, "Output folder (missing, empty or an earlier simulation)")
          ->required();
      app.add_option("--seed", a->seed, "Master seed (default 1)");
      app.add_option("--preset", a->preset, "Preset: easy | default | hard | typhoon");
      app.add_option("--config", a->config, "YAML file of options applied on top of the preset")
          ->check(CLI::ExistingFile);
      app.add_option("--visits", a->visits, "Number of visits, 1..4 (default 2)");
      app.add_option("--size-m", a->size_m, "Side of the square site in metres (default 12)");
      app.add_option("--images-per-visit", a->images_per_visit, "Images per visit (default 60)");
      app.add_option("--texture-dir", a->texture_dir,
                     "Folder of real photos used as colony textures (optional)");
      app.add_flag("--print-config", a->print_config,
                   "Print the final options as JSON and exit without simulating");
      app.add_flag("-q,--quiet", a->quiet, "No progress line");
      return [a]() -> int {
        using namespace underloc::simulate;
        SimulatorOptions o = LoadSimulatorOptions(a->preset, a->config);
        if (a->seed) o.seed = *a->seed;
        if (a->visits) o.site.visits = *a->visits;
        if (a->size_m) o.site.size_m = *a->size_m;
        if (a->images_per_visit) o.site.images_per_visit = *a->images_per_visit;
        if (a->texture_dir) o.seafloor.texture_dir = *a->texture_dir;
        o.Check();
        if (a->print_config) {
          std::cout << ToJson(o).dump(2) << "\n";
          return 0;
        }
        const SimulateStats s = Simulate(o, a->out, a->quiet);
        spdlog::info(
            "simulate: {} visits, {} images, map {}x{} px at {:.2f} mm/px{}, in {:.1f} s (maps "
            "{:.1f} s, images {:.1f} s) -> {}",
            s.visits, s.images, s.map_size.width, s.map_size.height, s.metres_per_px * 1000,
            s.resolution_capped ? " (capped by map.max_megapixels)" : "", s.total_ms / 1000,
            s.map_ms / 1000, s.render_ms / 1000, a->out);
        spdlog::debug("simulate: sand {:.2f} s, objects {:.2f} s, truth masks/writes {:.2f} s",
                      s.sand_ms / 1000, s.objects_ms / 1000, s.truth_write_ms / 1000);
        return 0;
      };
    });

}  // namespace
