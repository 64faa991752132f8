#pragma once
// Where the masks of an image come from, behind one interface selected by name:
//   "files"     masks/label maps from a folder, matched to images by file stem
//               (or one explicit file per image, see FilesMaskSource::SetExplicit)
//   "classical" SLIC superpixels grouped into structure vs background (change/classical.h)
//   "sam2"      SAM2 automatic mask generator (change/amg.h) over an ImageEncoder and a
//               PromptDecoder given in the options (the ONNX Runtime models of issue 5)
#include <filesystem>
#include <map>
#include <memory>
#include <opencv2/core.hpp>
#include <optional>
#include <string>
#include <vector>

#include "underloc/change/amg.h"
#include "underloc/change/classical.h"
#include "underloc/change/masks.h"

namespace underloc::change {

struct MaskSourceOptions {
  std::string name = "classical";  // "files" | "classical" | "sam2"
  // files
  std::filesystem::path mask_dir;     // folder with <image stem>.png masks
  MaskKind kind = MaskKind::kBinary;  // what the files hold
  std::filesystem::path class_table;  // CSV/YAML class table, required for kind = labels
  // classical
  ClassicalOptions classical;
  // sam2
  AmgOptions amg;
  std::shared_ptr<ImageEncoder> sam2_encoder;   // required for "sam2"
  std::shared_ptr<PromptDecoder> sam2_decoder;  // required for "sam2"

  void Check() const;
};

class MaskSource {
 public:
  virtual ~MaskSource() = default;
  // Masks of `bgr`; `image_path` identifies the image (file sources match by its stem). The
  // returned masks have the image's size.
  virtual ImageMasks Masks(const cv::Mat& bgr, const std::filesystem::path& image_path) = 0;
  // Producer tag written into artefacts, e.g. "files:labels", "classical:slic", "sam2:amg".
  virtual std::string Name() const = 0;

  // Factory: throws OptionError for an unknown name or missing inputs.
  static std::unique_ptr<MaskSource> Create(const MaskSourceOptions& options);
  // Names Create accepts.
  static std::vector<std::string> Names();
};

class FilesMaskSource : public MaskSource {
 public:
  FilesMaskSource(std::filesystem::path dir, MaskKind kind, std::optional<ClassTable> table);
  // Uses `mask_file` for the image `image_path` instead of looking it up by stem.
  void SetExplicit(const std::filesystem::path& image_path, const std::filesystem::path& mask_file);
  ImageMasks Masks(const cv::Mat& bgr, const std::filesystem::path& image_path) override;
  std::string Name() const override { return "files:" + MaskKindName(kind_); }

 private:
  std::filesystem::path dir_;
  MaskKind kind_;
  std::optional<ClassTable> table_;
  std::map<std::string, std::filesystem::path> explicit_;
};

class ClassicalMaskSource : public MaskSource {
 public:
  explicit ClassicalMaskSource(ClassicalOptions options);
  ImageMasks Masks(const cv::Mat& bgr, const std::filesystem::path& image_path) override;
  std::string Name() const override { return "classical:slic"; }

 private:
  ClassicalOptions options_;
};

class Sam2MaskSource : public MaskSource {
 public:
  Sam2MaskSource(std::shared_ptr<ImageEncoder> encoder, std::shared_ptr<PromptDecoder> decoder,
                 AmgOptions options);
  ImageMasks Masks(const cv::Mat& bgr, const std::filesystem::path& image_path) override;
  std::string Name() const override { return "sam2:amg"; }
  const AmgStats& LastStats() const { return last_stats_; }

 private:
  std::shared_ptr<ImageEncoder> encoder_;
  std::shared_ptr<PromptDecoder> decoder_;
  AmgOptions options_;
  AmgStats last_stats_;
};

}  // namespace underloc::change
