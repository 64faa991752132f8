#pragma once
// Synthetic underwater survey with exact ground truth (docs/simulator.md).
//
//   SimulatorOptions o = PresetOptions("default");   // or LoadSimulatorOptions(preset, yaml)
//   o.site.images_per_visit = 40;
//   Simulate(o, "out/site");                          // writes everything below
//   SurveyTruth t = LoadSurveyTruth("out/site");      // see truth.h
//
// Output layout (DIR = out_dir):
//   DIR/visit_<v>/rgb_0/<000000>.jpg     images (png with output.image_format: png)
//   DIR/visit_<v>/rgb.csv                `ts_rgb_0 (ns),path_rgb_0` (paths relative to visit_<v>/)
//   DIR/visit_<v>/groundtruth.csv        `ts (ns),tx (m),ty (m),tz (m),qx,qy,qz,qw`: camera centre
//                                        (tz = altitude) and camera->world rotation
//   DIR/visit_<v>/nav.csv                `ts (ns),tx (m),ty (m),tz (m),heading (rad),pitch (rad),
//                                        roll (rad),altitude (m)`: noisy navigation (compass
//                                        bias and noise on the heading of the image's up)
//   DIR/visit_<v>/calibration.yaml       VSLAM-LAB YAML 1.2 `cameras:` list
//   DIR/truth/manifest.json              schema, generator, seed, preset, all options, map
//   transform,
//                                        camera, label table, per-visit plan/optics/changes
//   DIR/truth/homographies.json          per image: exact H map pixel -> image pixel, pose, nav
//   DIR/truth/visit_<v>/labels.png       class map in map pixels (Label values, seafloor.h)
//   DIR/truth/visit_<v>/objects.png      object ids in map pixels (16-bit PNG, 0 = sand; one id
//                                         per rock, algae patch or colony, the same in every visit)
//   DIR/truth/visit_<v>/change_mask.png  255 where the seafloor changed since visit 1 (map pixels)
//   DIR/truth/visit_<v>/map_preview.jpg  downscaled map (map.png at full size if write_full_maps)
// Deterministic: the same options (seed included) give byte-identical files for the same build,
// whatever the number of threads.
#include <filesystem>
#include <opencv2/core.hpp>

#include "underloc/simulate/options.h"

namespace underloc::simulate {

struct SimulateStats {
  int visits = 0;
  int images = 0;                  // images written in all visits
  cv::Size map_size;               // map pixels
  double metres_per_px = 0;        // map pixel size actually used (after the megapixel cap)
  bool resolution_capped = false;  // true when map.max_megapixels enlarged the pixel size
  double map_ms = 0;               // time generating maps, labels and change masks (all below)
  double sand_ms = 0;              //   the sand layer (once)
  double objects_ms = 0;           //   painting objects (every visit)
  double truth_write_ms = 0;       //   change masks and writing labels/masks/previews
  double render_ms = 0;            // time rendering and writing images
  double total_ms = 0;
};

// Checks the options and writes the survey into out_dir. out_dir must be missing, empty, or hold an
// earlier simulator output (whose visit_* and truth folders are then replaced); anything else is
// refused with underloc::Error. `quiet` hides the progress line.
SimulateStats Simulate(const SimulatorOptions& options, const std::filesystem::path& out_dir,
                       bool quiet = true);

}  // namespace underloc::simulate
