#include "underloc/cli/inputs.h"

#include "underloc/core/error.h"
#include "underloc/datasets/open_dataset.h"

namespace underloc::cli {
namespace fs = std::filesystem;

std::vector<ImageItem> CollectImages(const std::string& images_dir, const std::string& sequence_dir,
                                     std::vector<fs::path>* skipped,
                                     PreprocessOptions* preprocess) {
  if (!images_dir.empty()) return ImageItemsFromFolder(images_dir, skipped);
  // Any layout the datasets stage reads (VSLAM-LAB current/legacy, VPR folders, COLMAP, CSV).
  const auto seq = datasets::OpenDataset(sequence_dir);
  if (seq.images.empty()) throw Error("dataset lists no images: " + sequence_dir);
  if (preprocess && seq.calibration && seq.calibration->HasDistortion()) {
    const auto& c = *seq.calibration;
    PinholeCalibration p;
    p.fx = c.fx, p.fy = c.fy, p.cx = c.cx, p.cy = c.cy;
    p.k1 = c.k1, p.k2 = c.k2, p.p1 = c.p1, p.p2 = c.p2, p.k3 = c.k3;
    p.width = c.width, p.height = c.height;
    preprocess->calibration = p;
  }
  std::vector<ImageItem> items;
  for (const auto& im : seq.images) items.push_back({im.name, im.path});
  return items;
}

}  // namespace underloc::cli
