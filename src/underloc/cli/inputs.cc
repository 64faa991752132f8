#include "underloc/cli/inputs.h"

#include "underloc/core/error.h"
#include "underloc/datasets/open_dataset.h"
#include "underloc/workflows/bench.h"

namespace underloc::cli {
namespace fs = std::filesystem;

std::vector<ImageItem> CollectImages(const std::string& images_dir, const std::string& sequence_dir,
                                     std::vector<fs::path>* skipped,
                                     PreprocessOptions* preprocess) {
  if (!images_dir.empty()) return ImageItemsFromFolder(images_dir, skipped);
  // Any layout the datasets stage reads (VSLAM-LAB current/legacy, VPR folders, COLMAP, CSV).
  const auto seq = datasets::OpenDataset(sequence_dir);
  if (seq.images.empty()) throw Error("dataset lists no images: " + sequence_dir);
  if (preprocess && seq.calibration && seq.calibration->HasDistortion())
    preprocess->calibration = seq.calibration;
  return workflows::SequenceItems(seq);
}

}  // namespace underloc::cli
