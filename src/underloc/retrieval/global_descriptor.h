#pragma once
// The global descriptor stage (paper §IV-A): one vector per image, compared by L2 distance on
// unit vectors for exact top-K retrieval (retrieval/search.h).
//
// Pluggable: `GlobalDescriptor` is the interface, `GlobalOptions` its options, and a registry maps
// a name (`--global NAME`) to a factory. Built in: "vlad" (VLAD over the image's own local
// descriptors, vocabulary trained on the database). The onnx stage registers its presets
// (megaloc, megaloc-native, megaloc-colmap, mixvpr, cosplace, netvlad, cricavpr, custom) when
// ONNX Runtime is built in (onnx/register.h). PCA-whitening (retrieval/pca.h) composes with any of
// them; the index applies it after Describe.
//
// Life cycle inside an index: Create (from options) -> Train on the database's local features
// when Trainable() -> Save the trained state into the index folder -> Describe every image. A
// query reopens it with Load. Tag() names everything that changes the output (for learned models
// the model file's name and sha256), so an index and a query made differently are refused.
#include <Eigen/Core>
#include <filesystem>
#include <functional>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "underloc/features/features.h"
#include "underloc/io/image.h"
#include "underloc/retrieval/vlad.h"

namespace underloc {

// Options of a learned (ONNX) global model. Empty / zero fields keep the preset's values; the
// preset "custom" has none, so it needs a size (width x height, or multiple) at least.
struct GlobalModelFileOptions {
  std::string model_path;        // the .onnx file; empty: the one file <name>*.onnx in model_dir
  std::string model_dir;         // folder searched when model_path is empty (CLI --models)
  int width = 0, height = 0;     // fixed network input size, px (both or neither)
  int multiple = 0;              // > 0: input = working image size rounded to this multiple
  std::vector<float> mean;       // 3 values in channel order, after x / 255 (empty: preset's)
  std::vector<float> std;        // 3 values (> 0; empty: preset's)
  std::string channel_order;     // rgb | bgr (empty: preset's, rgb for custom)
  std::string output_name;       // graph output to read (empty: the first)
  int threads = 2;               // ONNX Runtime intra-op threads (>= 1)
  std::string provider = "cpu";  // cpu | cuda (cuda builds only)

  void Check() const;  // throws OptionError naming the field
  nlohmann::json ToJson() const;
  static GlobalModelFileOptions FromJson(const nlohmann::json& j);
};

struct GlobalOptions {
  std::string type = "vlad";     // a registered name, see GlobalDescriptorTypes()
  VladOptions vlad;              // type vlad
  GlobalModelFileOptions model;  // learned types

  void Check() const;  // throws OptionError naming the field
  nlohmann::json ToJson() const;
  // Inverse of ToJson; missing keys keep defaults, wrong types throw Error naming the field.
  static GlobalOptions FromJson(const nlohmann::json& j);
};

class GlobalDescriptor {
 public:
  virtual ~GlobalDescriptor() = default;
  virtual std::string Name() const = 0;  // the registry name, e.g. "vlad", "megaloc"
  // Everything that changes the output: options, and for learned models "model=<file>@<sha256>".
  virtual std::string Tag() const = 0;
  // True when Describe reads the image (learned models); false when only the local features.
  virtual bool UsesImage() const = 0;
  // Descriptor length (0 when only known after the first Describe, e.g. a model of dynamic D).
  virtual int Dim() const = 0;
  // Trainable descriptors learn from the database's local features before they can Describe.
  virtual bool Trainable() const { return false; }
  virtual void Train(const std::vector<const LocalFeatures*>& /*database*/) {}
  // The part of one image's local features that Train reads when the database has
  // `database_images` images: Train on these parts learns exactly what it learns on the whole
  // features, so the index holds only them in memory while it reads the database. Default: all.
  virtual LocalFeatures TrainingPart(const LocalFeatures& features, int /*database_images*/) const {
    return features;
  }
  // The trained state as files in an index folder; `provenance` is stored in them. Load returns
  // the stored provenance, or nullopt when the folder has no such state; throws Error naming the
  // file when it is corrupt. No-ops for untrained descriptors.
  virtual void Save(const std::filesystem::path& /*dir*/,
                    const nlohmann::json& /*provenance*/) const {}
  virtual std::optional<nlohmann::json> Load(const std::filesystem::path& /*dir*/) {
    return nlohmann::json::object();
  }
  // A unit-L2 vector (the zero vector when there is nothing to describe). `image` is the
  // preprocessed working image, `features` its local features. Thread-safe once trained.
  virtual Eigen::VectorXf Describe(const PreparedImage& image,
                                   const LocalFeatures& features) const = 0;
};

using GlobalDescriptorFactory =
    std::function<std::unique_ptr<GlobalDescriptor>(const GlobalOptions&)>;
// Registers a type (optional stages such as onnx do; "vlad" is always there). A later call with
// the same name replaces the factory.
void RegisterGlobalDescriptor(const std::string& type, GlobalDescriptorFactory factory);
std::vector<std::string> GlobalDescriptorTypes();
// Checks the options; throws OptionError naming the type and the known ones when it is unknown.
std::unique_ptr<GlobalDescriptor> CreateGlobalDescriptor(const GlobalOptions& options);

// Local descriptors as float rows (binary ones unpacked to 0/1 per bit), as VLAD consumes them.
cv::Mat DescriptorsAsFloat(const LocalFeatures& features);

// VLAD training sample: from every image the same share of `max_rows` descriptors, evenly spaced
// over its (score-sorted) keypoints; deterministic.
RowMatrixXf VladTrainingSample(const std::vector<const LocalFeatures*>& database, int max_rows);
// The keypoints of `features` (one image of `database_images`) that VladTrainingSample takes, as
// features of their own (a copy): the sample of these parts equals the sample of the whole ones.
LocalFeatures VladTrainingPart(const LocalFeatures& features, int database_images, int max_rows);

}  // namespace underloc
