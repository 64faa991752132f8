#include "underloc/change/mask_source.h"

#include "underloc/core/error.h"

namespace underloc::change {
namespace fs = std::filesystem;

void MaskSourceOptions::Check() const {
  if (name == "files") {
    if (kind == MaskKind::kLabels && class_table.empty()) {
      throw OptionError("MaskSourceOptions.class_table is required for label maps (kind labels)");
    }
  } else if (name == "classical") {
    classical.Check();
  } else if (name == "sam2") {
    amg.Check();
    if (!sam2_encoder || !sam2_decoder) {
      throw OptionError(
          "MaskSourceOptions: mask source 'sam2' needs a SAM2 image encoder and prompt decoder "
          "(ONNX models); none were given");
    }
  } else {
    throw OptionError("MaskSourceOptions.name '" + name +
                      "' unknown; allowed: files, classical, sam2");
  }
}

std::vector<std::string> MaskSource::Names() { return {"files", "classical", "sam2"}; }

std::unique_ptr<MaskSource> MaskSource::Create(const MaskSourceOptions& options) {
  options.Check();
  if (options.name == "files") {
    std::optional<ClassTable> table;
    if (!options.class_table.empty()) table = ReadClassTable(options.class_table);
    return std::make_unique<FilesMaskSource>(options.mask_dir, options.kind, table);
  }
  if (options.name == "classical") return std::make_unique<ClassicalMaskSource>(options.classical);
  return std::make_unique<Sam2MaskSource>(options.sam2_encoder, options.sam2_decoder, options.amg);
}

FilesMaskSource::FilesMaskSource(fs::path dir, MaskKind kind, std::optional<ClassTable> table)
    : dir_(std::move(dir)), kind_(kind), table_(std::move(table)) {
  if (kind_ == MaskKind::kLabels && !table_) {
    throw OptionError("FilesMaskSource: label maps need a class table");
  }
}

void FilesMaskSource::SetExplicit(const fs::path& image_path, const fs::path& mask_file) {
  explicit_[image_path.string()] = mask_file;
}

ImageMasks FilesMaskSource::Masks(const cv::Mat& bgr, const fs::path& image_path) {
  fs::path file;
  if (auto it = explicit_.find(image_path.string()); it != explicit_.end()) {
    file = it->second;
  } else {
    if (dir_.empty()) {
      throw Error("no mask file given for image " + image_path.string() +
                  " and no mask folder to look it up in");
    }
    file = FindMaskByStem(dir_, image_path);
  }
  return ReadMaskFile(file, kind_, bgr.size(), table_ ? &*table_ : nullptr);
}

ClassicalMaskSource::ClassicalMaskSource(ClassicalOptions options) : options_(options) {
  options_.Check();
}

ImageMasks ClassicalMaskSource::Masks(const cv::Mat& bgr, const fs::path&) {
  return SegmentClassical(bgr, options_);
}

Sam2MaskSource::Sam2MaskSource(std::shared_ptr<ImageEncoder> encoder,
                               std::shared_ptr<PromptDecoder> decoder, AmgOptions options)
    : encoder_(std::move(encoder)), decoder_(std::move(decoder)), options_(options) {
  options_.Check();
  if (!encoder_ || !decoder_) throw OptionError("Sam2MaskSource: encoder and decoder required");
}

ImageMasks Sam2MaskSource::Masks(const cv::Mat& bgr, const fs::path&) {
  AmgResult r = GenerateMasks(*encoder_, *decoder_, bgr, options_);
  last_stats_ = r.stats;
  return AmgToImageMasks(r, bgr.size());
}

}  // namespace underloc::change
