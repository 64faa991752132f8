#include "underloc/pipeline/index.h"

#include <omp.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <atomic>
#include <cctype>
#include <cstdio>
#include <fstream>
#include <map>
#include <opencv2/core/utility.hpp>

#include "underloc/core/error.h"
#include "underloc/core/fs.h"
#include "underloc/core/progress.h"
#include "underloc/core/version.h"
#include "underloc/pipeline/thread_scope.h"

namespace underloc {
namespace fs = std::filesystem;

std::vector<ImageItem> ImageItemsFromFolder(const fs::path& dir, std::vector<fs::path>* skipped) {
  const auto listing = ListImages(dir);
  if (skipped) *skipped = listing.skipped;
  std::vector<ImageItem> items;
  for (const auto& p : listing.images) items.push_back({p.filename().string(), p});
  return items;
}

void IndexOptions::Check() const {
  preprocess.Check();
  features.Check();
  vlad.Check();
  pca.Check();
  if (threads < 1 || threads > 1024) throw OptionError("threads must be in [1, 1024]");
}

std::string IndexOptions::FeatureTag() const {
  return "features=" + features.Tag() + ";preprocess=" + preprocess.Tag();
}

std::string IndexOptions::ProducerTag() const {
  return FeatureTag() + ";global=" + vlad.Tag() + (pca.dim > 0 ? ";pca=" + pca.Tag() : "");
}

nlohmann::json IndexSummary::ToJson() const {
  nlohmann::json e = nlohmann::json::array();
  for (const auto& x : errors) e.push_back({{"key", x.key}, {"path", x.path}, {"error", x.error}});
  return {{"total", total},
          {"extracted", extracted},
          {"reused", reused},
          {"failed", failed},
          {"errors", e},
          {"timing_ms",
           {{"extract", extract_ms},
            {"vocabulary", vocabulary_ms},
            {"encode", encode_ms},
            {"total", total_ms}}}};
}

namespace {

// Deterministic from the key alone (sanitised key + hash of the key), so a killed first run that
// never wrote index.json still finds its finished files on rerun, whatever the listing order.
std::string FeatureFileName(const std::string& key) {
  std::string s;
  for (char c : key)
    s += (std::isalnum(static_cast<unsigned char>(c)) || c == '.' || c == '-') ? c : '_';
  const uint64_t h = Fnv1a64(key);
  char hex[17];
  std::snprintf(hex, sizeof(hex), "%016llx", static_cast<unsigned long long>(h));
  return s + "-" + std::string(hex, 8) + ".ulf";
}

nlohmann::json ProducerJson(const IndexOptions& o) {
  return {{"features", o.features.ToJson()},
          {"preprocess", o.preprocess.ToJson()},
          {"global", {{"type", "vlad"}, {"options", o.vlad.ToJson()}, {"pca", o.pca.ToJson()}}},
          {"producer_tag", o.ProducerTag()}};
}

IndexOptions OptionsFromManifest(const nlohmann::json& m) {
  IndexOptions o;
  const auto& f = m.at("producer").at("features");
  o.features.type = f.at("type");
  o.features.max_keypoints = f.at("max_keypoints");
  o.features.sift_contrast_threshold = f.at("sift_contrast_threshold");
  o.features.orb_fast_threshold = f.at("orb_fast_threshold");
  o.features.akaze_threshold = f.at("akaze_threshold");
  o.features.model_dir = f.value("model_dir", "");
  const auto& p = m.at("producer").at("preprocess");
  o.preprocess.max_long_side = p.at("max_long_side");
  o.preprocess.max_short_side = p.at("max_short_side");
  o.preprocess.allow_upscale = p.at("allow_upscale");
  o.preprocess.clahe = p.at("clahe");
  o.preprocess.clahe_clip = p.at("clahe_clip");
  o.preprocess.clahe_tiles = p.at("clahe_tiles");
  const auto& v = m.at("producer").at("global").at("options");
  o.vlad.num_clusters = v.at("num_clusters");
  o.vlad.power_norm = v.at("power_norm");
  o.vlad.intra_norm = v.at("intra_norm");
  o.vlad.max_training_descriptors = v.at("max_training_descriptors");
  o.vlad.kmeans_iterations = v.at("kmeans_iterations");
  o.vlad.seed = v.at("seed");
  if (m.at("producer").at("global").contains("pca")) {
    const auto& w = m.at("producer").at("global").at("pca");
    o.pca.dim = w.at("dim");
    o.pca.eps = w.at("eps");
    o.pca.whiten = w.at("whiten");
    o.pca.max_training_rows = w.at("max_training_rows");
  }
  return o;
}

void CheckSchema(const nlohmann::json& m, const fs::path& dir) {
  if (m.value("kind", "") != "underloc-index")
    throw Error(dir.string() + " is not an UnderLoc index (index.json has no kind=underloc-index)");
  const int v = m.value("schema_version", 0);
  if (v != kIndexSchema)
    throw Error("index " + dir.string() + " has schema version " + std::to_string(v) +
                ", this build (" + Version() + ") reads version " + std::to_string(kIndexSchema) +
                ": rebuild it with `underloc index`");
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

}  // namespace

Eigen::VectorXf GlobalDescriptor(const VladVocabulary& voc, const LocalFeatures& f) {
  return voc.Encode(DescriptorsAsFloat(f));
}

IndexSummary BuildIndex(const std::vector<ImageItem>& images, const fs::path& dir,
                        const IndexOptions& opt) {
  opt.Check();
  Stopwatch total;
  IndexSummary s;
  s.total = static_cast<int>(images.size());
  if (images.empty()) throw Error("no images to index");
  fs::create_directories(dir / "features");
  const fs::path manifest_path = dir / "index.json";
  const std::string tag = opt.ProducerTag();
  const std::string feature_tag = opt.FeatureTag();
  if (opt.pca.dim > 0 && opt.pca.dim >= static_cast<int>(images.size()))
    throw Error("--pca-dim " + std::to_string(opt.pca.dim) + " needs more than " +
                std::to_string(opt.pca.dim) + " database images, " + std::to_string(images.size()) +
                " given: lower --pca-dim or leave it at 0");

  // Refuse to mix with an existing index made differently.
  std::map<std::string, std::string> existing_files;  // key -> feature file
  if (fs::exists(manifest_path)) {
    const auto m = ReadJsonFile(manifest_path);
    CheckSchema(m, dir);
    const std::string have = m.at("producer").value("producer_tag", "");
    if (have != tag)
      throw Error("index " + dir.string() + " was built with [" + have + "], this run asks for [" +
                  tag + "]; use another --out folder or the same options");
    for (const auto& im : m.at("images")) existing_files[im.at("key")] = im.at("feature_file");
  }
  // Unique keys, deterministic feature file names.
  std::map<std::string, int> seen;
  for (const auto& it : images)
    if (seen[it.key]++) throw Error("duplicate image key in input: " + it.key);

  std::vector<std::string> files(images.size());
  std::vector<std::string> errors(images.size());
  std::vector<char> ok(images.size(), 0), reused(images.size(), 0);
  std::vector<uint64_t> hashes(images.size(), 0);
  for (std::size_t i = 0; i < images.size(); ++i) {
    auto e = existing_files.find(images[i].key);
    files[i] = e != existing_files.end() ? e->second : FeatureFileName(images[i].key);
  }

  Stopwatch sw;
  {
    Progress progress("index: features", images.size(), opt.quiet);
    std::atomic<bool> abort{false};
    std::string abort_msg;
    std::mutex mu;
    const ThreadScope threads(1, opt.threads);  // parallel over images instead of inside SIFT
#pragma omp parallel num_threads(opt.threads)
    {
      auto extractor = CreateFeatureExtractor(opt.features);
#pragma omp for schedule(dynamic, 1)
      for (std::size_t i = 0; i < images.size(); ++i) {
        if (abort) continue;
        const fs::path fpath = dir / "features" / files[i];
        try {
          if (fs::exists(fpath)) {
            hashes[i] = FileContentHash(images[i].path);
            nlohmann::json prov;
            ReadFeatureFile(fpath, &prov);  // validates the file completely
            // Files of older builds carry the whole producer tag, which starts with this one.
            const std::string have = prov.value("producer_tag", "");
            if (have != feature_tag && have.rfind(feature_tag + ";", 0) != 0)
              throw Error("feature file " + fpath.string() + " was made by [" + have +
                          "], expected [" + feature_tag + "]");
            reused[i] = 1;
          } else {
            const cv::Mat bgr = LoadImageBgr(images[i].path, &hashes[i]);
            const auto prepared = Preprocess(bgr, opt.preprocess);
            auto feats = extractor->Extract(prepared);
            SortByScore(&feats);
            for (int r = 0; r < feats.descriptors.rows && !feats.binary(); ++r)
              if (!cv::checkRange(feats.descriptors.row(r)))
                throw Error("non-finite descriptor from " + opt.features.type + " in " +
                            images[i].path.string());
            WriteFeatureFile(fpath, feats,
                             {{"producer_tag", feature_tag},
                              {"image", images[i].path.string()},
                              {"key", images[i].key},
                              {"underloc_version", Version()}});
          }
          ok[i] = 1;
        } catch (const std::exception& e) {
          errors[i] = e.what();
          if (opt.strict) {
            std::lock_guard lock(mu);
            abort = true;
            abort_msg = images[i].key + ": " + e.what();
          }
        }
#pragma omp critical(progress)
        progress.Tick();
      }
    }
    progress.Finish();
    if (abort) throw Error("strict mode: " + abort_msg);
  }
  s.extract_ms = sw.ElapsedMs();

  nlohmann::json manifest_images = nlohmann::json::array();
  nlohmann::json manifest_errors = nlohmann::json::array();
  std::vector<int> good;
  for (std::size_t i = 0; i < images.size(); ++i) {
    if (ok[i]) {
      good.push_back(static_cast<int>(i));
      (reused[i] ? s.reused : s.extracted)++;
      manifest_images.push_back({{"key", images[i].key},
                                 {"path", fs::absolute(images[i].path).string()},
                                 {"feature_file", files[i]},
                                 {"content_hash", hashes[i]}});
    } else {
      ++s.failed;
      s.errors.push_back({images[i].key, images[i].path.string(), errors[i]});
      manifest_errors.push_back(
          {{"key", images[i].key}, {"path", images[i].path.string()}, {"error", errors[i]}});
      spdlog::warn("skipped {}: {}", images[i].key, errors[i]);
    }
  }
  if (good.empty()) throw Error("no image could be indexed (first error: " + errors[0] + ")");

  // Vocabulary: sample descriptors evenly from every image, deterministic.
  sw.Reset();
  std::vector<LocalFeatures> feats(good.size());
#pragma omp parallel for num_threads(opt.threads) schedule(dynamic, 4)
  for (std::size_t g = 0; g < good.size(); ++g)
    feats[g] = ReadFeatureFile(dir / "features" / files[good[g]]);
  const int dim = feats[0].binary() ? feats[0].descriptors.cols * 8 : feats[0].descriptors.cols;
  Eigen::Index total_desc = 0;
  for (const auto& f : feats) total_desc += f.size();
  const Eigen::Index per_image = std::max<Eigen::Index>(
      1, (opt.vlad.max_training_descriptors + good.size() - 1) / good.size());
  RowMatrixXf train(std::min<Eigen::Index>(total_desc, per_image * good.size()), dim);
  Eigen::Index row = 0;
  for (const auto& f : feats) {
    const cv::Mat d = DescriptorsAsFloat(f);
    const Eigen::Index take = std::min<Eigen::Index>(d.rows, per_image);
    for (Eigen::Index j = 0; j < take; ++j) {
      // Evenly spaced rows: deterministic and spread over the image's keypoints.
      const int r = static_cast<int>(j * d.rows / take);
      train.row(row++) = Eigen::Map<const Eigen::RowVectorXf>(d.ptr<float>(r), dim);
    }
  }
  train.conservativeResize(row, dim);
  if (train.rows() < opt.vlad.num_clusters)
    throw Error("only " + std::to_string(train.rows()) + " local descriptors in the database, " +
                "fewer than the " + std::to_string(opt.vlad.num_clusters) +
                " VLAD clusters: index more (textured) images or lower --vlad-clusters");
  auto vocab_opts = opt.vlad;
  vocab_opts.max_training_descriptors =
      std::max<int>(opt.vlad.num_clusters, static_cast<int>(train.rows()));
  // k-means and PCA training (and OpenBLAS behind them) honour --threads.
  const ThreadScope threads(cv::getNumThreads(), opt.threads);
  const auto vocab = VladVocabulary::Train(train, vocab_opts);
  s.vocabulary_ms = sw.ElapsedMs();

  sw.Reset();
  RowMatrixXf global(good.size(), vocab.dim());
  std::vector<std::string> names(good.size());
#pragma omp parallel for num_threads(opt.threads) schedule(dynamic, 4)
  for (std::size_t g = 0; g < good.size(); ++g) {
    global.row(g) = GlobalDescriptor(vocab, feats[g]).transpose();
    names[g] = images[good[g]].key;
  }
  const nlohmann::json prov = {{"producer_tag", tag}, {"underloc_version", Version()}};
  if (opt.pca.dim > 0) {
    if (opt.pca.dim >= static_cast<int>(good.size()))
      throw Error("--pca-dim " + std::to_string(opt.pca.dim) + " needs more than " +
                  std::to_string(opt.pca.dim) + " database images, the index has " +
                  std::to_string(good.size()) + ": lower --pca-dim or leave it at 0");
    const auto pca = PcaWhitening::Train(global, opt.pca);
    global = pca.ApplyRows(global);
    pca.Write(dir / "pca.bin", prov);
  } else {
    fs::remove(dir / "pca.bin");  // left by an interrupted run with other options
  }
  s.encode_ms = sw.ElapsedMs();
  WriteMatrixFile(dir / "vocabulary.bin", vocab.centers(), {}, prov);
  WriteMatrixFile(dir / "global.bin", global, names, prov);

  nlohmann::json manifest = {{"kind", "underloc-index"},      {"schema_version", kIndexSchema},
                             {"underloc_version", Version()}, {"git_revision", GitRevision()},
                             {"producer", ProducerJson(opt)}, {"images", manifest_images},
                             {"errors", manifest_errors}};
  WriteJsonAtomic(manifest_path, manifest);  // last: the index is complete once this exists
  s.total_ms = total.ElapsedMs();
  return s;
}

Index Index::Open(const fs::path& dir) {
  const fs::path mp = dir / "index.json";
  if (!fs::exists(mp)) throw Error("no index at " + dir.string() + " (index.json missing)");
  Index idx;
  idx.dir_ = dir;
  idx.manifest_ = ReadJsonFile(mp);
  CheckSchema(idx.manifest_, dir);
  try {
    idx.options_ = OptionsFromManifest(idx.manifest_);
  } catch (const nlohmann::json::exception& e) {
    throw Error("index " + dir.string() +
                ": malformed producer section in index.json: " + e.what());
  }
  for (const auto& im : idx.manifest_.at("images")) {
    idx.keys_.push_back(im.at("key"));
    idx.paths_.push_back(im.at("path"));
    idx.feature_files_.push_back(im.at("feature_file"));
    idx.hashes_.push_back(im.value("content_hash", uint64_t{0}));
  }
  std::vector<std::string> names;
  nlohmann::json prov;
  idx.global_ = ReadMatrixFile(dir / "global.bin", &names, &prov);
  const std::string tag = idx.manifest_.at("producer").at("producer_tag");
  if (names != idx.keys_ || prov.value("producer_tag", "") != tag)
    throw Error("index " + dir.string() + ": global.bin does not belong to index.json (rebuild)");
  nlohmann::json vprov;
  auto centers = ReadMatrixFile(dir / "vocabulary.bin", nullptr, &vprov);
  if (vprov.value("producer_tag", "") != tag)
    throw Error("index " + dir.string() +
                ": vocabulary.bin does not belong to index.json (rebuild)");
  idx.vocabulary_ = VladVocabulary(std::move(centers), idx.options_.vlad);
  if (idx.options_.pca.dim > 0) {
    const fs::path pp = dir / "pca.bin";
    if (!fs::exists(pp))
      throw Error("index " + dir.string() + " was built with PCA-whitening but pca.bin is missing");
    nlohmann::json pprov;
    idx.pca_ = PcaWhitening::Read(pp, &pprov);
    if (pprov.value("producer_tag", "") != tag)
      throw Error("index " + dir.string() + ": pca.bin does not belong to index.json (rebuild)");
    if (idx.pca_.dim() != idx.options_.pca.dim || idx.pca_.input_dim() != idx.vocabulary_.dim() ||
        idx.pca_.dim() != idx.global_.cols())
      throw Error("index " + dir.string() + ": pca.bin does not belong to index.json (rebuild)");
  }
  return idx;
}

Eigen::VectorXf Index::Describe(const LocalFeatures& features) const {
  const Eigen::VectorXf v = GlobalDescriptor(vocabulary_, features);
  return pca_.dim() > 0 ? pca_.Apply(v) : v;
}

std::shared_ptr<const LocalFeatures> Index::Features(int i) const {
  {
    std::lock_guard lock(cache_->mu);
    auto it = cache_->map.find(i);
    if (it != cache_->map.end()) {
      cache_->order.splice(cache_->order.begin(), cache_->order, it->second.second);
      return it->second.first;
    }
  }
  auto f =
      std::make_shared<const LocalFeatures>(ReadFeatureFile(dir_ / "features" / feature_files_[i]));
  std::lock_guard lock(cache_->mu);
  if (cache_->map.count(i)) return cache_->map[i].first;
  cache_->order.push_front(i);
  cache_->map[i] = {f, cache_->order.begin()};
  if (cache_->map.size() > cache_->capacity) {
    cache_->map.erase(cache_->order.back());
    cache_->order.pop_back();
  }
  return f;
}

}  // namespace underloc
