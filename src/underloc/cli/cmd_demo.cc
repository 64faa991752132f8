// requires: underloc_workflows underloc_simulate underloc_change
// `underloc demo`: the main job on the embedded default, on a simulated two-visit survey.
#include <iostream>

#include "underloc/cli/command.h"
#include "underloc/cli/flags.h"
#include "underloc/workflows/demo.h"

namespace underloc::cli {
namespace {

CommandRegistrar reg(
    "demo",
    "Simulate a two-visit site, index visit 1, query visit 2, evaluate against the exact truth",
    [](CLI::App& app) {
      auto o = std::make_shared<workflows::DemoOptions>();
      app.add_option("--out", o->out, "Report folder")->default_val(o->out.string());
      app.add_option("--seed", o->seed, "Simulator seed")->default_val(o->seed);
      app.add_option("--preset", o->preset, "Simulator preset: easy | default | hard | typhoon")
          ->default_val(o->preset);
      app.add_option("--size-m", o->size_m, "Site side in metres")->default_val(o->size_m);
      app.add_option("--images-per-visit", o->images_per_visit, "Images per visit")
          ->default_val(o->images_per_visit);
      app.add_option("--radius-m", o->radius_m, "Localisation radius")->default_val(o->radius_m);
      app.add_option("--threads", o->threads, "Worker threads")->default_val(o->threads);
      app.add_option("--change-pairs", o->change_pairs, "Accepted pairs compared for change")
          ->default_val(o->change_pairs);
      app.add_flag("--quiet", o->quiet, "No progress output");
      app.add_option("--lens-distortion", o->lens_distortion,
                     "Simulated camera's lens distortion k1,k2,p1,p2,k3 (OpenCV model)")
          ->delimiter(',')
          ->expected(5);
      AddGlobalFlags(app, o->global);
      AddViewNormalizeFlags(app, o->preprocess);
      AddPcaFlags(app, o->pca);
      app.add_option("--models", o->global.model.model_dir,
                     "Folder with the learned global model's .onnx file");
      return [o]() {
        if (!o->global.model.model_path.empty())
          o->global.model.model_path =
              std::filesystem::absolute(o->global.model.model_path).string();
        const auto s = workflows::RunDemo(*o);
        std::cout << s["markdown"].get<std::string>();
        std::cout << "wrote " << o->out.string() << "/\n";
        return 0;
      };
    });

}  // namespace
}  // namespace underloc::cli
