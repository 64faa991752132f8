#pragma once
// Segmentation masks of one image, as the change stage uses them, and the mask files that carry
// them. Conventions (owned here):
//  - Every mask has exactly the size of its image; masks are never resampled except by the
//    nearest-neighbour homography warp in change/compare.h.
//  - A merged (binary) mask is CV_8U with values 0 (background) and 255 (foreground).
//  - An instance map is CV_16U: 0 = no instance, 1..N = instance id (one id per instance).
//  - A class label map is CV_16U holding class ids of a ClassTable; the table names the
//    background class (the merged mask is "label != background_id").
#include <cstdint>
#include <filesystem>
#include <opencv2/core.hpp>
#include <optional>
#include <string>
#include <vector>

namespace underloc::change {

// One class of a label map.
struct ClassInfo {
  int id = 0;                     // value stored in the label map (0..65535)
  std::string name;               // e.g. "sand", "coral", "algae"
  cv::Vec3b colour_bgr{0, 0, 0};  // colour used to draw it and to decode colour-coded PNGs
};

// id -> name, colour. Read from CSV (header `id,name,r,g,b[,background]`) or YAML
// (`classes: [{id: 0, name: sand, colour: [r, g, b], background: true}, ...]`).
struct ClassTable {
  std::vector<ClassInfo> classes;  // unique ids, in file order
  int background_id = 0;           // class that is not "structure" in merged masks

  // Index into `classes` of `id`, or -1 when the id is not in the table.
  int IndexOf(int id) const;
  // Index of the class with exactly this colour, or -1.
  int IndexOfColour(const cv::Vec3b& colour_bgr) const;
  // Throws underloc::Error (naming `origin`) on duplicate/out-of-range ids or missing background.
  void Validate(const std::string& origin) const;
};

ClassTable ReadClassTable(const std::filesystem::path& path);

// What a mask file holds.
enum class MaskKind {
  kBinary,    // 8-bit, 1 channel; nonzero = foreground
  kInstance,  // 8- or 16-bit, 1 channel; 0 = none, each other value one instance
  kLabels,    // 8- or 16-bit 1-channel class ids, or 3-channel colours of the class table
};
MaskKind ParseMaskKind(const std::string& name);  // "binary" | "instance" | "labels"
std::string MaskKindName(MaskKind kind);

// The masks of one image. `merged` is always set; the other two are empty Mats when the source
// does not provide them.
struct ImageMasks {
  cv::Mat merged;                         // CV_8U 0/255, all instances / non-background classes
  cv::Mat instances;                      // CV_16U instance ids (empty when none)
  cv::Mat labels;                         // CV_16U class ids (empty when none)
  std::optional<ClassTable> class_table;  // set iff labels is set
  std::vector<float> instance_scores;     // optional per-instance score (index id-1), e.g. SAM IoU
  std::string source;                     // producer tag, e.g. "files:labels", "classical:slic"

  cv::Size size() const { return merged.size(); }
  bool HasLabels() const { return !labels.empty(); }
  bool HasInstances() const { return !instances.empty(); }
};

// The masks of a query/database pair.
struct MaskPair {
  ImageMasks query;
  ImageMasks db;
};

// Builds ImageMasks from one map. `what` names the origin for error messages.
ImageMasks MasksFromBinary(const cv::Mat& binary, const std::string& what);
ImageMasks MasksFromInstances(const cv::Mat& ids, const std::string& what);
ImageMasks MasksFromLabels(const cv::Mat& labels, const ClassTable& table, const std::string& what);

// Reads one mask file of `kind`. `expected_size` (when non-empty) must equal the file's size.
// `table` is required for kLabels. Throws underloc::Error naming the file when it is missing,
// unreadable, of the wrong type (depth/channels), of the wrong size, or holds ids/colours not in
// the class table.
ImageMasks ReadMaskFile(const std::filesystem::path& path, MaskKind kind,
                        cv::Size expected_size = {}, const ClassTable* table = nullptr);

// Finds the mask of `image_path` in `dir` by file stem: `dir/<stem>.{png,tif,tiff,pgm,pbm}`.
// Throws underloc::Error naming the expected path when none exists, and the candidates when
// several do.
std::filesystem::path FindMaskByStem(const std::filesystem::path& dir,
                                     const std::filesystem::path& image_path);

// Writes any image (a 0/255 mask, a 16-bit id map, a BGR picture) as PNG, atomically.
void WritePngAtomic(const std::filesystem::path& path, const cv::Mat& mask);

// Number of distinct nonzero ids of a CV_16U map.
int CountInstances(const cv::Mat& ids);

}  // namespace underloc::change
