#include "underloc/retrieval/global_descriptor.h"

#include <algorithm>
#include <map>
#include <mutex>

#include "underloc/core/error.h"
#include "underloc/core/json_fields.h"

namespace underloc {
namespace fs = std::filesystem;

namespace {

std::vector<float> FloatList(const JsonFields& f, const std::string& key) {
  const nlohmann::json* v = f.Find(key);
  if (!v) return {};
  if (!v->is_array()) f.Fail(key, "an array of numbers", *v);
  std::vector<float> out;
  for (const auto& x : *v) {
    if (!x.is_number()) f.Fail(key, "an array of numbers", *v);
    out.push_back(x.get<float>());
  }
  return out;
}

}  // namespace

void GlobalModelFileOptions::Check() const {
  if ((width > 0) != (height > 0))
    throw OptionError("global model: width and height must be given together");
  if (width < 0 || height < 0 || width > 8192 || height > 8192)
    throw OptionError("global model: width and height must be in [1, 8192]");
  if (multiple < 0 || multiple > 1024)
    throw OptionError("global model: multiple must be in [1, 1024]");
  if (multiple > 0 && width > 0)
    throw OptionError("global model: give either width/height or multiple, not both");
  if (!mean.empty() && mean.size() != 3)
    throw OptionError("global model: mean needs 3 values, got " + std::to_string(mean.size()));
  if (!std.empty() && std.size() != 3)
    throw OptionError("global model: std needs 3 values, got " + std::to_string(std.size()));
  for (float s : std)
    if (!(s > 0)) throw OptionError("global model: std values must be > 0");
  if (!channel_order.empty() && channel_order != "rgb" && channel_order != "bgr")
    throw OptionError("global model: channel order must be rgb or bgr, got '" + channel_order +
                      "'");
  if (threads < 1 || threads > 1024)
    throw OptionError("global model: threads must be in [1, 1024]");
  if (provider != "cpu" && provider != "cuda")
    throw OptionError("global model: provider must be cpu or cuda, got '" + provider + "'");
}

nlohmann::json GlobalModelFileOptions::ToJson() const {
  return {{"model_path", model_path},
          {"model_dir", model_dir},
          {"width", width},
          {"height", height},
          {"multiple", multiple},
          {"mean", mean},
          {"std", std},
          {"channel_order", channel_order},
          {"output_name", output_name},
          {"threads", threads},
          {"provider", provider}};
}

GlobalModelFileOptions GlobalModelFileOptions::FromJson(const nlohmann::json& j) {
  GlobalModelFileOptions o;
  const JsonFields f(j, "global.model");
  f.Get("model_path", o.model_path);
  f.Get("model_dir", o.model_dir);
  f.Get("width", o.width);
  f.Get("height", o.height);
  f.Get("multiple", o.multiple);
  o.mean = FloatList(f, "mean");
  o.std = FloatList(f, "std");
  f.Get("channel_order", o.channel_order);
  f.Get("output_name", o.output_name);
  f.Get("threads", o.threads);
  f.Get("provider", o.provider);
  o.Check();
  return o;
}

void GlobalOptions::Check() const {
  if (type.empty()) throw OptionError("global.type must not be empty");
  if (type == "vlad")
    vlad.Check();
  else
    model.Check();
}

nlohmann::json GlobalOptions::ToJson() const {
  nlohmann::json j = {{"type", type}};
  if (type == "vlad")
    j["vlad"] = vlad.ToJson();
  else
    j["model"] = model.ToJson();
  return j;
}

GlobalOptions GlobalOptions::FromJson(const nlohmann::json& j) {
  GlobalOptions o;
  const JsonFields f(j, "global");
  f.Get("type", o.type);
  if (const auto* v = f.Find("vlad")) o.vlad = VladOptions::FromJson(*v);
  if (const auto* m = f.Find("model")) o.model = GlobalModelFileOptions::FromJson(*m);
  o.Check();
  return o;
}

cv::Mat DescriptorsAsFloat(const LocalFeatures& f) {
  if (!f.binary()) return f.descriptors;
  cv::Mat out(f.descriptors.rows, f.descriptors.cols * 8, CV_32F);
  for (int i = 0; i < f.descriptors.rows; ++i) {
    const uchar* r = f.descriptors.ptr<uchar>(i);
    float* o = out.ptr<float>(i);
    for (int j = 0; j < f.descriptors.cols * 8; ++j) o[j] = (r[j / 8] >> (j % 8)) & 1 ? 1.f : 0.f;
  }
  return out;
}

namespace {
// Descriptors VladTrainingSample takes from each of `n` images.
Eigen::Index VladRowsPerImage(Eigen::Index n, int max_rows) {
  return std::max<Eigen::Index>(1, (max_rows + n - 1) / n);
}
// The j-th of `take` rows VladTrainingSample takes of `rows`: evenly spaced over the keypoints.
int VladSampleRow(Eigen::Index j, Eigen::Index rows, Eigen::Index take) {
  return static_cast<int>(j * rows / take);
}
}  // namespace

LocalFeatures VladTrainingPart(const LocalFeatures& f, int database_images, int max_rows) {
  const Eigen::Index take =
      std::min<Eigen::Index>(f.size(), VladRowsPerImage(std::max(1, database_images), max_rows));
  LocalFeatures part;
  part.type = f.type;
  part.frame = f.frame;
  part.descriptors.create(static_cast<int>(take), f.descriptors.cols, f.descriptors.type());
  for (Eigen::Index j = 0; j < take; ++j) {
    const int r = VladSampleRow(j, f.size(), take);
    part.keypoints.push_back(f.keypoints[r]);
    part.scores.push_back(f.scores[r]);
    f.descriptors.row(r).copyTo(part.descriptors.row(static_cast<int>(j)));
  }
  return part;
}

RowMatrixXf VladTrainingSample(const std::vector<const LocalFeatures*>& db, int max_rows) {
  if (db.empty()) throw Error("VLAD training: no database image");
  const LocalFeatures& f0 = *db[0];
  const int dim = f0.binary() ? f0.descriptors.cols * 8 : f0.descriptors.cols;
  Eigen::Index total = 0;
  for (const auto* f : db) total += f->size();
  const auto n = static_cast<Eigen::Index>(db.size());
  const Eigen::Index per_image = VladRowsPerImage(n, max_rows);
  RowMatrixXf train(std::min<Eigen::Index>(total, per_image * n), dim);
  Eigen::Index row = 0;
  for (const auto* f : db) {
    if (f->size() == 0) continue;
    const cv::Mat d = DescriptorsAsFloat(*f);
    if (d.cols != dim)
      throw Error("VLAD training: database images have descriptors of different lengths (" +
                  std::to_string(d.cols) + " and " + std::to_string(dim) + ")");
    const Eigen::Index take = std::min<Eigen::Index>(d.rows, per_image);
    for (Eigen::Index j = 0; j < take; ++j) {
      const int r = VladSampleRow(j, d.rows, take);
      train.row(row++) = Eigen::Map<const Eigen::RowVectorXf>(d.ptr<float>(r), dim);
    }
  }
  train.conservativeResize(row, dim);
  return train;
}

namespace {

class VladGlobal final : public GlobalDescriptor {
 public:
  explicit VladGlobal(const VladOptions& o) : options_(o) {}
  std::string Name() const override { return "vlad"; }
  std::string Tag() const override { return options_.Tag(); }
  bool UsesImage() const override { return false; }
  int Dim() const override { return vocabulary_.dim(); }
  bool Trainable() const override { return true; }

  LocalFeatures TrainingPart(const LocalFeatures& f, int database_images) const override {
    return VladTrainingPart(f, database_images, options_.max_training_descriptors);
  }

  void Train(const std::vector<const LocalFeatures*>& db) override {
    const RowMatrixXf train = VladTrainingSample(db, options_.max_training_descriptors);
    if (train.rows() < options_.num_clusters)
      throw Error("only " + std::to_string(train.rows()) + " local descriptors in the database, " +
                  "fewer than the " + std::to_string(options_.num_clusters) +
                  " VLAD clusters: index more (textured) images or lower --vlad-clusters");
    // The sample above is the training set: no further random subsampling.
    VladOptions o = options_;
    o.max_training_descriptors = std::max<int>(o.num_clusters, static_cast<int>(train.rows()));
    vocabulary_ = VladVocabulary(VladVocabulary::Train(train, o).centers(), options_);
  }

  void Save(const fs::path& dir, const nlohmann::json& provenance) const override {
    WriteMatrixFile(dir / kFile, vocabulary_.centers(), {}, provenance);
  }

  std::optional<nlohmann::json> Load(const fs::path& dir) override {
    if (!fs::exists(dir / kFile)) return std::nullopt;
    nlohmann::json prov;
    auto centers = ReadMatrixFile(dir / kFile, nullptr, &prov);
    if (centers.rows() != options_.num_clusters)
      throw Error((dir / kFile).string() + " holds " + std::to_string(centers.rows()) +
                  " centres, the options ask for " + std::to_string(options_.num_clusters));
    vocabulary_ = VladVocabulary(std::move(centers), options_);
    return prov;
  }

  Eigen::VectorXf Describe(const PreparedImage&, const LocalFeatures& f) const override {
    if (vocabulary_.dim() == 0) throw Error("VLAD: the vocabulary is not trained or loaded");
    return vocabulary_.Encode(DescriptorsAsFloat(f));
  }

 private:
  static constexpr const char* kFile = "vocabulary.bin";
  VladOptions options_;
  VladVocabulary vocabulary_;
};

struct Registry {
  std::mutex mu;
  std::map<std::string, GlobalDescriptorFactory> factories;
  Registry() {
    factories["vlad"] = [](const GlobalOptions& o) {
      return std::unique_ptr<GlobalDescriptor>(new VladGlobal(o.vlad));
    };
  }
};

Registry& GetRegistry() {
  static Registry r;
  return r;
}

}  // namespace

void RegisterGlobalDescriptor(const std::string& type, GlobalDescriptorFactory factory) {
  auto& r = GetRegistry();
  std::lock_guard lock(r.mu);
  r.factories[type] = std::move(factory);
}

std::vector<std::string> GlobalDescriptorTypes() {
  auto& r = GetRegistry();
  std::lock_guard lock(r.mu);
  std::vector<std::string> out;
  for (const auto& [k, v] : r.factories) out.push_back(k);
  return out;
}

std::unique_ptr<GlobalDescriptor> CreateGlobalDescriptor(const GlobalOptions& options) {
  options.Check();
  GlobalDescriptorFactory f;
  {
    auto& r = GetRegistry();
    std::lock_guard lock(r.mu);
    auto it = r.factories.find(options.type);
    if (it != r.factories.end()) f = it->second;
  }
  if (!f) {
    std::string known;
    for (const auto& t : GlobalDescriptorTypes()) known += (known.empty() ? "" : ", ") + t;
    throw OptionError("global descriptor '" + options.type + "' is unknown; known: " + known +
                      " (learned models need a build with ONNX Runtime)");
  }
  return f(options);
}

}  // namespace underloc
