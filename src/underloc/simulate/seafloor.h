#pragma once
// Seafloor map of the simulator: sand with ripples, rocks, coral/sponge colonies and algae patches
// painted as textured blobs, and their change from visit to visit.
//
// The map is a north-up image of the seafloor plane (see MapGeometry in survey.h), BGR 8-bit
// holding the albedo (sRGB-encoded). Every visit has its own map (the seafloor changes), its own
// class map (Label values below) and object-id map; a pixel has changed since visit 1 when its
// class or its object differs from visit 1's.
#include <array>
#include <cstdint>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "underloc/simulate/options.h"
#include "underloc/simulate/survey.h"

namespace underloc::simulate {

// Class values written to truth/visit_<v>/labels.png.
enum Label : std::uint8_t {
  kSand = 0,      // bare sand (with ripples)
  kRock = 1,      // rock
  kColony = 2,    // live coral/sponge colony
  kAlgae = 3,     // algae patch
  kBleached = 4,  // bleached colony (colour loss)
  kRubble = 5,    // rubble left by a broken/removed colony
};
// Names indexed by Label value.
const std::vector<std::string>& LabelNames();

enum class BlobKind { kRock, kAlgae, kColony };

struct Blob {
  int id = 0;  // 1.. (0 = bare sand)
  BlobKind kind = BlobKind::kColony;
  cv::Point2d centre_m;
  double radius_m = 0.1;  // base radius; outline r(theta) = radius (1 + sum of harmonics)
  std::array<double, 4> harm_amp{};  // amplitudes of harmonics 2..5
  std::array<double, 4> harm_phase{};
  std::array<double, 4> harm_cos{}, harm_sin{};  // cos/sin of harm_phase
  std::uint64_t seed = 0;                        // texture seed
  int style = 0;         // texture style (colonies: 0 meander, 1 polyps, 2 sponge, 3 branching)
  int photo = -1;        // index of the photo used as texture, -1 = procedural
  cv::Vec3f colour;      // base colour, BGR 0..255 (sRGB)
  int appear_visit = 1;  // first visit the blob exists in (new algae patches appear later)
};

struct BlobState {
  bool present = true;    // exists in this visit
  bool bleached = false;  // colony bleached
  bool rubble = false;    // colony broken: drawn as rubble
  double scale = 1.0;     // radius multiplier (growth/shrinkage/spread)
};

struct ChangeCounts {
  int bleached = 0, removed = 0, rubble = 0, grown = 0, shrunk = 0, algae_spread = 0, algae_new = 0;
};

struct Seafloor {
  MapGeometry geom;
  std::vector<Blob> blobs;                     // in drawing order: rocks, algae, colonies
  std::vector<std::vector<BlobState>> states;  // [visit - 1][blob index]
  std::vector<ChangeCounts> changes;  // [visit - 1], counts of changes since the last visit
  double ripple_direction_rad = 0;
  std::uint64_t sand_seed = 0;
};

// Places all objects and draws their per-visit states. `num_photos` photos are available as
// colony textures (0 = procedural only).
Seafloor PlanSeafloor(const SimulatorOptions& options, const MapGeometry& geom, std::uint64_t seed,
                      int num_photos);

// The sand layer (identical in every visit): BGR 8-bit, geom.height_px x geom.width_px.
cv::Mat RenderSand(const Seafloor& seafloor, const SimulatorOptions& options);

// The map of one visit (1-based) painted on a copy of `sand`: albedo (CV_8UC3), class map (CV_8U,
// Label values) and object ids (CV_16U, 0 = sand).
void RenderVisitMap(const Seafloor& seafloor, int visit, const cv::Mat& sand,
                    const std::vector<cv::Mat>& photos, cv::Mat& bgr, cv::Mat& labels,
                    cv::Mat& ids);

}  // namespace underloc::simulate
