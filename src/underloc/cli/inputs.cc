#include "underloc/cli/inputs.h"

#include <fstream>
#include <sstream>

#include "underloc/cli/flags.h"
#include "underloc/core/error.h"

namespace underloc::cli {
namespace fs = std::filesystem;

namespace {
// rgb.csv (current: header "ts_rgb_0 (ns),path_rgb_0,...") or rgb.txt (legacy "ts rgb/file").
std::vector<ImageItem> ReadSequenceImages(const fs::path& seq) {
  std::vector<ImageItem> items;
  if (fs::exists(seq / "rgb.csv")) {
    std::ifstream in(seq / "rgb.csv");
    std::string line;
    std::getline(in, line);
    int col = -1, c = 0;
    std::stringstream hs(line);
    for (std::string h; std::getline(hs, h, ','); ++c)
      if (h.rfind("path_rgb", 0) == 0 && col < 0) col = c;
    if (col < 0) throw Error((seq / "rgb.csv").string() + ": header has no path_rgb_* column");
    int row = 1;
    while (std::getline(in, line)) {
      ++row;
      if (!line.empty() && line.back() == '\r') line.pop_back();
      if (line.empty()) continue;
      std::stringstream ls(line);
      std::string f;
      for (int i = 0; i <= col && std::getline(ls, f, ','); ++i) {
      }
      if (f.empty())
        throw Error((seq / "rgb.csv").string() + " row " + std::to_string(row) + ": no path");
      items.push_back({f, seq / f});
    }
  } else if (fs::exists(seq / "rgb.txt")) {
    std::ifstream in(seq / "rgb.txt");
    std::string line;
    while (std::getline(in, line)) {
      if (line.empty() || line[0] == '#') continue;
      std::stringstream ls(line);
      std::string ts, f;
      if (ls >> ts >> f) items.push_back({f, seq / f});
    }
  } else {
    throw Error("not a VSLAM-LAB sequence (no rgb.csv or rgb.txt): " + seq.string());
  }
  if (items.empty()) throw Error("sequence lists no images: " + seq.string());
  return items;
}
}  // namespace

std::vector<ImageItem> CollectImages(const std::string& images_dir, const std::string& sequence_dir,
                                     std::vector<fs::path>* skipped,
                                     PreprocessOptions* preprocess) {
  if (!images_dir.empty()) return ImageItemsFromFolder(images_dir, skipped);
  const fs::path seq = sequence_dir;
  if (fs::exists(seq / "calibration.yaml") && preprocess) {
    const auto calib = ReadCalibrationYaml((seq / "calibration.yaml").string());
    if (calib.HasDistortion()) preprocess->calibration = calib;
  }
  return ReadSequenceImages(seq);
}

}  // namespace underloc::cli
