#include "underloc/pipeline/index.h"

#include <omp.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <atomic>
#include <cctype>
#include <cstdio>
#include <fstream>
#include <map>
#include <numeric>
#include <opencv2/core/utility.hpp>
#include <optional>

#include "underloc/core/atomic_file.h"
#include "underloc/core/error.h"
#include "underloc/core/file_lock.h"
#include "underloc/core/fs.h"
#include "underloc/core/json_fields.h"
#include "underloc/core/progress.h"
#include "underloc/core/thread_scope.h"
#include "underloc/core/version.h"
#include "underloc/pipeline/registration.h"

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
  global.Check();
  pca.Check();
  search.Check();
  if (threads < 1 || threads > 1024) throw OptionError("threads must be in [1, 1024]");
  if (encode_block_rows < 1 || encode_block_rows > (1 << 20))
    throw OptionError("encode_block_rows must be in [1, 1048576]");
  if (shards < 1 || shards > 100000) throw OptionError("shards must be in [1, 100000]");
  if (shard < 0 || shard >= shards)
    throw OptionError("shard must be in [0, shards), got " + std::to_string(shard) + "/" +
                      std::to_string(shards));
  if (full_resolution_keypoints < 16 || full_resolution_keypoints > 100000)
    throw OptionError("full_resolution_keypoints must be in [16, 100000]");
  if (keep_full_resolution_features && !FullResolutionSupported(features.type))
    throw OptionError(
        "keep_full_resolution_features: the final registration uses "
        "full-resolution features of the classical extractors only (sift, rootsift, "
        "orb, akaze), not " +
        features.type);
}

nlohmann::json IndexOptions::ToJson() const {
  return {{"preprocess", preprocess.ToJson()},
          {"features", features.ToJson()},
          {"global", global.ToJson()},
          {"pca", pca.ToJson()},
          {"search", search.ToJson()},
          {"keep_full_resolution_features", keep_full_resolution_features},
          {"full_resolution_keypoints", full_resolution_keypoints}};
}

IndexOptions IndexOptions::FromJson(const nlohmann::json& j) {
  IndexOptions o;
  const JsonFields f(j, "index");
  if (const auto* v = f.Find("preprocess")) o.preprocess = PreprocessOptions::FromJson(*v);
  if (const auto* v = f.Find("features")) o.features = FeatureOptions::FromJson(*v);
  if (const auto* v = f.Find("global")) o.global = GlobalOptions::FromJson(*v);
  if (const auto* v = f.Find("pca")) o.pca = PcaWhiteningOptions::FromJson(*v);
  if (const auto* v = f.Find("search")) o.search = SearchOptions::FromJson(*v);
  f.Get("keep_full_resolution_features", o.keep_full_resolution_features);
  f.Get("full_resolution_keypoints", o.full_resolution_keypoints);
  o.Check();
  return o;
}

ProducerTags MakeProducerTags(const IndexOptions& o, const FeatureExtractor& extractor,
                              const GlobalDescriptor& global) {
  ProducerTags t;
  t.features =
      "features=" + ExtractorTag(extractor, o.features) + ";preprocess=" + o.preprocess.Tag();
  t.global = global.Tag();
  t.producer = t.features + ";global=" + t.global + (o.pca.dim > 0 ? ";pca=" + o.pca.Tag() : "");
  return t;
}

nlohmann::json IndexSummary::ToJson() const {
  nlohmann::json e = nlohmann::json::array();
  for (const auto& x : errors) e.push_back({{"key", x.key}, {"path", x.path}, {"error", x.error}});
  return {
      {"total", total},
      {"extracted", extracted},
      {"reused", reused},
      {"failed", failed},
      {"errors", e},
      {"warnings", warnings},
      {"normalize", normalize},
      {"timing_ms",
       {{"extract", extract_ms}, {"train", train_ms}, {"encode", encode_ms}, {"total", total_ms}}}};
}

namespace {

// The content_hash of an index.json image or a feature file's provenance (0 when absent). Read
// only as what the index writes, an unsigned integer: converting another number to uint64_t is
// undefined when it is out of range.
uint64_t StoredContentHash(const nlohmann::json& j, const std::string& what) {
  const nlohmann::json hash = j.value("content_hash", nlohmann::json(uint64_t{0}));
  if (!hash.is_number_unsigned())
    throw Error(what + ": content_hash " + hash.dump() + " is not an unsigned integer");
  return hash.get<uint64_t>();
}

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

// The full-resolution feature file of a feature file: "<name>.full.ulf" for "<name>.ulf".
std::string FullFeatureFileName(const std::string& feature_file) {
  return fs::path(feature_file).replace_extension(".full.ulf").string();
}

// "a;b;c" vs "a;x;c" -> "b -> x": the parts of two producer tags that differ.
std::string TagDifference(const std::string& have, const std::string& want) {
  auto split = [](const std::string& t) {
    std::vector<std::string> parts;
    std::size_t b = 0;
    while (b <= t.size()) {
      const std::size_t e = std::min(t.find(';', b), t.size());
      parts.push_back(t.substr(b, e - b));
      b = e + 1;
    }
    return parts;
  };
  const auto a = split(have), w = split(want);
  std::string out;
  for (std::size_t i = 0; i < std::max(a.size(), w.size()); ++i) {
    const std::string x = i < a.size() ? a[i] : "", y = i < w.size() ? w[i] : "";
    if (x != y)
      out += (out.empty() ? "" : "; ") + (x.empty() ? "(none)" : x) + " vs " +
             (y.empty() ? "(none)" : y);
  }
  return out;
}

// Identity of the images a training/encoding stage saw: their keys and contents, in order.
std::string TrainingSet(const std::string& feature_tag, const std::vector<std::string>& keys,
                        const std::vector<uint64_t>& hashes) {
  std::string s = feature_tag;
  for (std::size_t i = 0; i < keys.size(); ++i)
    s += '\n' + keys[i] + '\t' + std::to_string(hashes[i]);
  char hex[17];
  std::snprintf(hex, sizeof(hex), "%016llx", static_cast<unsigned long long>(Fnv1a64(s)));
  return hex;
}

bool SameProducer(const std::optional<nlohmann::json>& prov, const std::string& tag,
                  const std::string& training_set) {
  return prov && prov->is_object() && prov->value("producer_tag", "") == tag &&
         prov->value("training_set", "") == training_set;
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

// Takes the index folder's lock (IDX/index.lock): exclusive for a run that writes the shared
// artefacts, shared for runs that write only their own feature files (shards). Under the
// exclusive lock the temporaries of killed runs are removed: nothing reads them, and no other
// writer can own one.
std::unique_ptr<FileLock> LockIndexFolder(const fs::path& dir, bool shared) {
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec) throw Error("cannot create index folder " + dir.string() + ": " + ec.message());
  auto lock = std::make_unique<FileLock>(
      dir / "index.lock", shared ? FileLock::Mode::kShared : FileLock::Mode::kExclusive, "index");
  if (!shared) {
    for (const fs::path& d : {dir, dir / "features", dir / "shards"}) {
      if (!fs::is_directory(d)) continue;
      for (const auto& e : fs::directory_iterator(d))
        if (IsAtomicWriteTemporary(e.path()) || e.path().extension() == ".tmp")
          fs::remove(e.path(), ec);
    }
  }
  return lock;
}

IndexSummary BuildIndexUnlocked(const std::vector<ImageItem>& images, const fs::path& dir,
                                const IndexOptions& opt);

}  // namespace

std::string MissingNavWarning(const std::vector<std::string>& keys, std::size_t total,
                              const std::string& what) {
  if (keys.empty()) return {};
  std::string w = std::to_string(keys.size()) + " of " + std::to_string(total) + " images " + what;
  w += ": ";
  for (std::size_t i = 0; i < keys.size() && i < 5; ++i) w.append(i ? ", " : "").append(keys[i]);
  if (keys.size() > 5) w += ", ...";
  return w;
}

PreprocessOptions ResolveViewNormalization(const std::vector<ImageItem>& images,
                                           PreprocessOptions p,
                                           std::vector<std::string>* warnings) {
  if (p.normalize == "none") return p;
  std::vector<std::string> no_heading, no_altitude;
  std::vector<double> altitudes;
  for (const auto& it : images) {
    const bool h = it.nav && it.nav->heading_rad && std::isfinite(*it.nav->heading_rad);
    const bool a = it.nav && it.nav->altitude_m && std::isfinite(*it.nav->altitude_m) &&
                   *it.nav->altitude_m > 0;
    if (!h) no_heading.push_back(it.key);
    if (a)
      altitudes.push_back(*it.nav->altitude_m);
    else
      no_altitude.push_back(it.key);
  }
  if (p.normalize == "auto") {
    if (no_heading.size() == images.size()) {
      p.normalize = "none";
      return p;
    }
    p.normalize = "nav";
  }
  if (p.normalize_altitude_m == 0) {
    if (altitudes.empty()) {
      p.normalize_altitude_m = -1;
    } else {
      auto mid = altitudes.begin() + static_cast<std::ptrdiff_t>(altitudes.size() / 2);
      std::nth_element(altitudes.begin(), mid, altitudes.end());
      // Rounded to the millimetre: the value is part of the index's producer tag.
      p.normalize_altitude_m = std::max(0.001, std::round(*mid * 1000) / 1000);
    }
  }
  if (warnings) {
    if (auto w = MissingNavWarning(no_heading, images.size(), "have no heading (not rotated)");
        !w.empty())
      warnings->push_back(w);
    if (p.normalize_altitude_m > 0)
      if (auto w = MissingNavWarning(no_altitude, images.size(), "have no altitude (not rescaled)");
          !w.empty())
        warnings->push_back(w);
  }
  return p;
}

IndexSummary BuildIndex(const std::vector<ImageItem>& images, const fs::path& dir,
                        const IndexOptions& options) {
  options.Check();
  if (images.empty()) throw Error("no images to index");
  IndexOptions opt = options;
  std::vector<std::string> warnings;
  opt.preprocess = ResolveViewNormalization(images, options.preprocess, &warnings);
  const auto lock = LockIndexFolder(dir, opt.features_only || opt.shards > 1);
  IndexSummary s = BuildIndexUnlocked(images, dir, opt);
  s.warnings.insert(s.warnings.begin(), warnings.begin(), warnings.end());
  s.normalize = opt.preprocess.normalize;
  return s;
}

namespace {
IndexSummary BuildIndexUnlocked(const std::vector<ImageItem>& images, const fs::path& dir,
                                const IndexOptions& opt) {
  Stopwatch total;
  IndexSummary s;
  s.total = static_cast<int>(images.size());
  if (images.empty()) throw Error("no images to index");
  if (opt.pca.dim > 0 && opt.pca.dim >= static_cast<int>(images.size()))
    throw Error("--pca-dim " + std::to_string(opt.pca.dim) + " needs more than " +
                std::to_string(opt.pca.dim) + " database images, " + std::to_string(images.size()) +
                " given: lower --pca-dim or leave it at 0");
  const auto descriptor = CreateGlobalDescriptor(opt.global);
  // The first extractor gives the producer tag and then serves worker 0, so a learned model is
  // not loaded once more just for its tag.
  std::unique_ptr<FeatureExtractor> first_extractor = CreateFeatureExtractor(opt.features);
  const ProducerTags tags = MakeProducerTags(opt, *first_extractor, *descriptor);
  fs::create_directories(dir / "features");
  const fs::path manifest_path = dir / "index.json";

  // Refuse to mix with an existing index made differently.
  std::map<std::string, std::string> existing_files;  // key -> feature file
  std::map<std::string, uint64_t> existing_hashes;    // key -> content hash when indexed
  if (fs::exists(manifest_path)) {
    const auto m = ReadJsonFile(manifest_path);
    CheckSchema(m, dir);
    const std::string have = m.at("producer").value("producer_tag", "");
    if (have != tags.producer)
      throw Error("index " + dir.string() + " was built with other options (" +
                  TagDifference(have, tags.producer) + " [index vs this run]); use another --out " +
                  "folder or the same options");
    for (const auto& im : m.at("images")) {
      existing_files[im.at("key")] = im.at("feature_file");
      existing_hashes[im.at("key")] = StoredContentHash(
          im, manifest_path.string() + ": image \"" + im.at("key").get<std::string>() + "\"");
    }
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

  // Full-resolution feature files carry the working features' tag and their keypoint budget.
  const std::string full_tag =
      tags.features + ";full_resolution_keypoints=" + std::to_string(opt.full_resolution_keypoints);

  // This run's slice of the images (all of them unless sharded).
  const bool features_only = opt.features_only || opt.shards > 1;
  const std::size_t lo = images.size() * static_cast<std::size_t>(opt.shard) / opt.shards;
  const std::size_t hi = images.size() * static_cast<std::size_t>(opt.shard + 1) / opt.shards;

  // Stage 1, extract: one feature file per image (skipped per image when it exists).
  Stopwatch sw;
  {
    Progress progress("index: features", hi - lo, opt.quiet);
    std::atomic<bool> abort{false};
    std::string abort_msg;
    std::mutex mu;
    const ThreadScope threads(1, opt.threads);  // parallel over images instead of inside SIFT
#pragma omp parallel num_threads(opt.threads)
    {
      std::unique_ptr<FeatureExtractor> extractor;
#pragma omp for schedule(dynamic, 1)
      for (std::size_t i = lo; i < hi; ++i) {
        if (abort) continue;
        const fs::path fpath = dir / "features" / files[i];
        try {
          bool reuse = false;
          if (fs::exists(fpath)) {
            hashes[i] = FileContentHash(images[i].path);
            nlohmann::json prov;
            ReadFeatureFile(fpath, &prov);  // validates the file completely
            // Files of older builds carry the whole producer tag, which starts with this one.
            const std::string have = prov.value("producer_tag", "");
            if (have != tags.features && have.rfind(tags.features + ";", 0) != 0)
              throw Error("feature file " + fpath.string() + " was made by [" + have +
                          "], expected [" + tags.features + "]");
            // An image replaced under the same key is extracted again.
            uint64_t was = StoredContentHash(prov, "feature file " + fpath.string());
            if (auto e = existing_hashes.find(images[i].key); e != existing_hashes.end())
              was = e->second;
            reuse = was == 0 || was == hashes[i];
          }
          cv::Mat bgr;
          if (reuse) {
            reused[i] = 1;
          } else {
            if (!extractor)
              extractor = omp_get_thread_num() == 0 ? std::move(first_extractor)
                                                    : CreateFeatureExtractor(opt.features);
            bgr = LoadImageBgr(images[i].path, &hashes[i]);
            const auto prepared = Preprocess(bgr, opt.preprocess, images[i].nav);
            auto feats = ExtractFeatures(*extractor, prepared);
            SortByScore(&feats);
            for (int r = 0; r < feats.descriptors.rows && !feats.binary(); ++r)
              if (!cv::checkRange(feats.descriptors.row(r)))
                throw Error("non-finite descriptor from " + opt.features.type + " in " +
                            images[i].path.string());
            WriteFeatureFile(fpath, feats,
                             {{"producer_tag", tags.features},
                              {"content_hash", hashes[i]},
                              {"image", images[i].path.string()},
                              {"key", images[i].key},
                              {"underloc_version", Version()}});
          }
          if (opt.keep_full_resolution_features) {
            // Reused only when made with this budget from this image's content.
            const fs::path full_path = dir / "features" / FullFeatureFileName(files[i]);
            bool have_full = false;
            if (fs::exists(full_path)) {
              nlohmann::json prov;
              ReadFeatureFile(full_path, &prov);
              have_full =
                  prov.value("producer_tag", "") == full_tag &&
                  StoredContentHash(prov, "feature file " + full_path.string()) == hashes[i];
            }
            if (!have_full) {
              if (bgr.empty()) bgr = LoadImageBgr(images[i].path);
              WriteFeatureFile(full_path,
                               FullResolutionFeatures(FullResolutionImage(bgr, opt.preprocess),
                                                      opt.features, opt.full_resolution_keypoints),
                               {{"producer_tag", full_tag},
                                {"content_hash", hashes[i]},
                                {"image", images[i].path.string()},
                                {"key", images[i].key},
                                {"underloc_version", Version()}});
              reused[i] = 0;
            }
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
  if (features_only) {
    // A shard's own report: what it covered and what failed; no file another shard writes.
    nlohmann::json done = nlohmann::json::array(), failed = nlohmann::json::array();
    for (std::size_t i = lo; i < hi; ++i) {
      if (ok[i]) {
        (reused[i] ? s.reused : s.extracted)++;
        nlohmann::json im = {{"key", images[i].key}, {"feature_file", files[i]}};
        if (opt.keep_full_resolution_features)
          im["full_resolution_feature_file"] = FullFeatureFileName(files[i]);
        done.push_back(std::move(im));
      } else {
        ++s.failed;
        s.errors.push_back({images[i].key, images[i].path.string(), errors[i]});
        failed.push_back({{"key", images[i].key}, {"error", errors[i]}});
        spdlog::warn("skipped {}: {}", images[i].key, errors[i]);
      }
    }
    s.total = static_cast<int>(hi - lo);
    s.skipped_stages = {"train", "encode", "manifest"};
    const nlohmann::json report = {
        {"schema", "underloc.index_shard/1"}, {"shard", opt.shard}, {"shards", opt.shards},
        {"images_total", images.size()},      {"first", lo},        {"end", hi},
        {"features_tag", tags.features},      {"images", done},     {"errors", failed},
        {"underloc_version", Version()}};
    fs::create_directories(dir / "shards");
    WriteJsonAtomic(
        dir / "shards" /
            ("shard-" + std::to_string(opt.shard) + "-of-" + std::to_string(opt.shards) + ".json"),
        report);
    s.total_ms = total.ElapsedMs();
    return s;
  }

  nlohmann::json manifest_images = nlohmann::json::array();
  nlohmann::json manifest_errors = nlohmann::json::array();
  std::vector<int> good;
  std::vector<std::string> names;
  std::vector<uint64_t> good_hashes;
  for (std::size_t i = 0; i < images.size(); ++i) {
    if (ok[i]) {
      good.push_back(static_cast<int>(i));
      names.push_back(images[i].key);
      good_hashes.push_back(hashes[i]);
      (reused[i] ? s.reused : s.extracted)++;
      nlohmann::json im = {{"key", images[i].key},
                           {"path", fs::absolute(images[i].path).string()},
                           {"feature_file", files[i]},
                           {"content_hash", hashes[i]}};
      if (opt.keep_full_resolution_features)
        im["full_resolution_feature_file"] = FullFeatureFileName(files[i]);
      manifest_images.push_back(std::move(im));
    } else {
      ++s.failed;
      s.errors.push_back({images[i].key, images[i].path.string(), errors[i]});
      manifest_errors.push_back(
          {{"key", images[i].key}, {"path", images[i].path.string()}, {"error", errors[i]}});
      spdlog::warn("skipped {}: {}", images[i].key, errors[i]);
    }
  }
  if (good.empty()) throw Error("no image could be indexed (first error: " + errors[0] + ")");
  const std::string training_set = TrainingSet(tags.features, names, good_hashes);
  const std::string global_stage_tag = tags.features + ";global=" + tags.global;
  const nlohmann::json global_prov = {{"producer_tag", global_stage_tag},
                                      {"training_set", training_set},
                                      {"underloc_version", Version()}};
  const nlohmann::json prov = {{"producer_tag", tags.producer},
                               {"training_set", training_set},
                               {"underloc_version", Version()}};

  // The database's local features are read from their files where a stage needs them, never all
  // held at once: memory stays bounded by the vocabulary's training sample and global.bin.
  const auto read_features = [&](std::size_t g) {
    return ReadFeatureFile(dir / "features" / files[good[g]]);
  };
  // Training and encoding (and OpenBLAS behind them) honour --threads.
  const ThreadScope threads(cv::getNumThreads(), opt.threads);

  // Stage 2, train: the global descriptor's state (skipped when vocabulary.bin matches).
  sw.Reset();
  if (descriptor->Trainable()) {
    if (SameProducer(descriptor->Load(dir), global_stage_tag, training_set)) {
      s.skipped_stages.push_back("train");
    } else {
      // Only the part of every image the training reads (e.g. VLAD's sample) is kept.
      std::vector<LocalFeatures> parts(good.size());
      const int n = static_cast<int>(good.size());
#pragma omp parallel for num_threads(opt.threads) schedule(dynamic, 4)
      for (std::size_t g = 0; g < good.size(); ++g)
        parts[g] = descriptor->TrainingPart(read_features(g), n);
      std::vector<const LocalFeatures*> ptrs;
      for (const auto& f : parts) ptrs.push_back(&f);
      descriptor->Train(ptrs);
      descriptor->Save(dir, global_prov);
    }
  }
  s.train_ms = sw.ElapsedMs();

  // Stage 3, encode: global.bin (and pca.bin), skipped when both match.
  sw.Reset();
  bool encoded = false;
  if (fs::exists(dir / "global.bin") && (opt.pca.dim == 0 || fs::exists(dir / "pca.bin"))) {
    try {
      std::vector<std::string> have_names;
      nlohmann::json have;
      MappedMatrixFile::Open(dir / "global.bin", &have_names, &have);  // reads the header only
      nlohmann::json pca_have = prov;
      if (opt.pca.dim > 0) PcaWhitening::Read(dir / "pca.bin", &pca_have);
      encoded = have_names == names && SameProducer(have, tags.producer, training_set) &&
                SameProducer(pca_have, tags.producer, training_set);
    } catch (const Error&) {
      encoded = false;  // unreadable (e.g. of another build): encode again
    }
  }
  if (encoded) {
    s.skipped_stages.push_back("encode");
  } else {
    const bool pca = opt.pca.dim > 0;
    if (pca && opt.pca.dim >= static_cast<int>(good.size()))
      throw Error("--pca-dim " + std::to_string(opt.pca.dim) + " needs more than " +
                  std::to_string(opt.pca.dim) + " database images, the index has " +
                  std::to_string(good.size()) + ": lower --pca-dim or leave it at 0");
    const auto describe = [&](std::size_t g) {
      Eigen::VectorXf row;
      if (descriptor->UsesImage()) {
        const auto& item = images[good[g]];
        row = descriptor->Describe(Preprocess(LoadImageBgr(item.path), opt.preprocess, item.nav),
                                   LocalFeatures{});
      } else {
        row = descriptor->Describe(PreparedImage{}, read_features(g));
      }
      if (!row.allFinite()) throw Error("non-finite global descriptor");
      return row;
    };
    const auto failed_on = [&](std::size_t g, const std::string& why) {
      return "global descriptor " + opt.global.type + " failed on " + images[good[g]].key + ": " +
             why;
    };
    Progress progress("index: global descriptors", good.size(),
                      opt.quiet || !descriptor->UsesImage());
    // The first row fixes the descriptor's length (some models know it only then).
    Eigen::VectorXf first;
    try {
      first = describe(0);
    } catch (const std::exception& e) {
      throw Error(failed_on(0, e.what()));
    }
    progress.Tick();
    const auto n = static_cast<Eigen::Index>(good.size());
    const Eigen::Index cols = first.size();
    const auto checked = [&](const Eigen::VectorXf& row) -> const Eigen::VectorXf& {
      if (row.size() != cols)
        throw Error("it gave " + std::to_string(row.size()) + " values, and " +
                    std::to_string(cols) + " for " + names[0]);
      return row;
    };
    std::vector<std::string> encode_errors(good.size());
    const auto throw_first_error = [&] {
      for (std::size_t g = 0; g < good.size(); ++g)
        if (!encode_errors[g].empty()) throw Error(failed_on(g, encode_errors[g]));
    };
    // Describes the images `which` (indices into `good`) on opt.threads threads and hands each
    // row to store(g, row); an image that fails is recorded in encode_errors and the others go on.
    const auto describe_each = [&](const std::vector<std::size_t>& which, const auto& store) {
      const auto count = static_cast<std::ptrdiff_t>(which.size());
#pragma omp parallel for num_threads(opt.threads) schedule(dynamic, 1)
      for (std::ptrdiff_t k = 0; k < count; ++k) {
        const std::size_t g = which[static_cast<std::size_t>(k)];
        try {
          store(g, checked(describe(g)));
        } catch (const std::exception& e) {
          encode_errors[g] = e.what();
        }
#pragma omp critical(progress)
        progress.Tick();
      }
    };
    if (!pca) {
      // The rows go straight into global.bin as they are encoded: memory does not grow with
      // the database.
      fs::remove(dir / "pca.bin");  // left by an interrupted run with other options
      MatrixFileWriter out(dir / "global.bin", n, cols, names, prov);
      out.SetRow(0, first.data());
      std::vector<std::size_t> rest(good.size() - 1);
      std::iota(rest.begin(), rest.end(), std::size_t{1});
      describe_each(rest, [&](std::size_t g, const Eigen::VectorXf& row) {
        out.SetRow(static_cast<Eigen::Index>(g), row.data());
      });
      progress.Finish();
      throw_first_error();
      out.Commit();
    } else {
      // PCA is trained on at most pca.max_training_rows evenly spaced rows (the rows
      // PcaWhitening::Train picks from the whole matrix: row floor(i N / m)). Those are
      // described first and held; then the database is described in blocks of
      // encode_block_rows rows, projected and written. Memory holds the training rows and one
      // block, not the database.
      const Eigen::Index m = std::min<Eigen::Index>(n, opt.pca.max_training_rows);
      std::vector<Eigen::Index> slot(good.size(), -1);  // row of `train`, or -1
      std::vector<std::size_t> sample(static_cast<std::size_t>(m));
      for (Eigen::Index i = 0; i < m; ++i) {
        sample[i] = static_cast<std::size_t>(i * n / m);
        slot[sample[i]] = i;
      }
      RowMatrixXf train(m, cols);
      train.row(0) = first.transpose();
      describe_each(
          std::vector<std::size_t>(sample.begin() + 1, sample.end()),
          [&](std::size_t g, const Eigen::VectorXf& row) { train.row(slot[g]) = row.transpose(); });
      throw_first_error();
      const auto whitening = PcaWhitening::Train(train, opt.pca);
      whitening.Write(dir / "pca.bin", prov);
      const Eigen::Index block_rows = opt.encode_block_rows;
      MatrixFileWriter out(dir / "global.bin", n, whitening.dim(), names, prov);
      for (Eigen::Index b0 = 0; b0 < n; b0 += block_rows) {
        RowMatrixXf block(std::min(block_rows, n - b0), cols);
        std::vector<std::size_t> todo;  // the block's rows not described for the training
        for (Eigen::Index j = 0; j < block.rows(); ++j) {
          const auto g = static_cast<std::size_t>(b0 + j);
          if (slot[g] >= 0)
            block.row(j) = train.row(slot[g]);
          else
            todo.push_back(g);
        }
        describe_each(todo, [&](std::size_t g, const Eigen::VectorXf& row) {
          block.row(static_cast<Eigen::Index>(g) - b0) = row.transpose();
        });
        throw_first_error();
        const RowMatrixXf projected = whitening.ApplyRows(block);
        out.SetRows(b0, projected.rows(), projected.data());
      }
      progress.Finish();
      out.Commit();
    }
  }
  // The approximate search index of global.bin's rows, when asked for; kept when it was made
  // from these rows with these options.
  const fs::path search_path = dir / "search.faiss";
  if (opt.search.backend == "exact") {
    fs::remove(search_path);
  } else {
    nlohmann::json want = {{"producer", tags.producer},
                           {"training_set", training_set},
                           {"rows", names.size()},
                           {"options", opt.search.ToJson()}};
    bool have = false;
    if (encoded && fs::exists(search_path)) {
      try {
        nlohmann::json h = AnnIndex::ReadHeader(ReadFileToString(search_path));
        h.erase("description");
        h.erase("kind");
        have = h == want;
      } catch (const Error&) {
        have = false;
      }
    }
    if (have) {
      s.skipped_stages.push_back("search");
    } else {
      // Trained on the mapped rows: no private copy of global.bin is made.
      const MappedMatrixFile global = MappedMatrixFile::Open(dir / "global.bin", nullptr, nullptr);
      const ThreadScope threads(opt.threads, opt.threads);
      WriteFileAtomic(search_path, AnnIndex::Train(global.matrix(), opt.search).Serialize(want));
    }
  }
  s.encode_ms = sw.ElapsedMs();

  // Stage 4, manifest: the index is complete once index.json exists.
  nlohmann::json manifest = {{"kind", "underloc-index"},
                             {"schema_version", kIndexSchema},
                             {"underloc_version", Version()},
                             {"git_revision", GitRevision()},
                             {"producer",
                              {{"options", opt.ToJson()},
                               {"tags", {{"features", tags.features}, {"global", tags.global}}},
                               {"producer_tag", tags.producer},
                               {"training_set", training_set}}},
                             {"images", manifest_images},
                             {"errors", manifest_errors}};
  WriteJsonAtomic(manifest_path, manifest);
  s.total_ms = total.ElapsedMs();
  return s;
}
}  // namespace

IndexSummary MergeShards(const std::vector<fs::path>& shard_dirs,
                         const std::vector<ImageItem>& images, const fs::path& dir,
                         const IndexOptions& given) {
  given.Check();
  if (shard_dirs.empty()) throw OptionError("index merge: no shard folder given");
  // Without the image list a view normalisation of "auto" or a median altitude cannot be
  // resolved; the shards' reports are then checked against the options as given.
  IndexOptions options = given;
  if (!images.empty()) options.preprocess = ResolveViewNormalization(images, given.preprocess);
  const auto descriptor = CreateGlobalDescriptor(options.global);
  const auto extractor = CreateFeatureExtractor(options.features);
  const std::string expected = MakeProducerTags(options, *extractor, *descriptor).features;
  // Every folder holds exactly one shard report; together they are 0..N-1 of one N.
  std::map<int, fs::path> by_shard;
  int n = -1;
  std::vector<std::pair<fs::path, nlohmann::json>> reports;
  for (const auto& d : shard_dirs) {
    std::vector<fs::path> found;
    if (fs::is_directory(d / "shards"))
      for (const auto& e : fs::directory_iterator(d / "shards"))
        if (e.path().extension() == ".json") found.push_back(e.path());
    if (found.size() != 1)
      throw Error("index merge: " + d.string() + " holds " + std::to_string(found.size()) +
                  " shard reports (shards/shard-<i>-of-<n>.json); expected one: is it the output "
                  "of `underloc index --shard I/N`?");
    const auto r = ReadJsonFile(found[0]);
    const int shard = r.at("shard").get<int>(), shards = r.at("shards").get<int>();
    if (n < 0) n = shards;
    if (shards != n)
      throw Error("index merge: " + d.string() + " is shard " + std::to_string(shard) + " of " +
                  std::to_string(shards) + ", the others are of " + std::to_string(n));
    if (by_shard.count(shard))
      throw Error("index merge: shard " + std::to_string(shard) + " given twice (" +
                  by_shard[shard].string() + " and " + d.string() + ")");
    const std::string tag = r.value("features_tag", "");
    if (tag != expected)
      throw Error("index merge: shard " + std::to_string(shard) + " (" + d.string() +
                  ") was made with other features or preprocessing (" +
                  TagDifference(tag, expected) + " [shard vs this run])");
    if (!images.empty() && r.value("images_total", std::size_t{0}) != images.size())
      throw Error("index merge: shard " + std::to_string(shard) + " (" + d.string() +
                  ") was made from " + std::to_string(r.value("images_total", 0)) +
                  " images, this run lists " + std::to_string(images.size()));
    by_shard[shard] = d;
    reports.emplace_back(d, r);
  }
  for (int i = 0; i < n; ++i)
    if (!by_shard.count(i))
      throw Error("index merge: shard " + std::to_string(i) + " of " + std::to_string(n) +
                  " is missing");
  const auto lock = LockIndexFolder(dir, false);
  fs::create_directories(dir / "features");
  for (const auto& [d, r] : reports) {
    for (const auto& im : r.at("images")) {
      for (const char* field : {"feature_file", "full_resolution_feature_file"}) {
        if (!im.contains(field)) continue;
        const std::string file = im.at(field).get<std::string>();
        const fs::path src = d / "features" / file, dst = dir / "features" / file;
        if (!fs::is_regular_file(src))
          throw Error("index merge: " + src.string() +
                      " is listed by its shard report but missing");
        if (fs::exists(dst)) continue;
        std::error_code ec;
        fs::create_hard_link(src, dst, ec);
        if (ec) CopyFileAtomic(src, dst);
      }
    }
  }
  if (images.empty()) return {};
  IndexSummary s = BuildIndexUnlocked(images, dir, options);
  s.normalize = options.preprocess.normalize;
  return s;
}

IndexSummary Index::Build(const std::vector<ImageItem>& images, const fs::path& dir,
                          const IndexOptions& options) {
  return BuildIndex(images, dir, options);
}

void IndexOpenOptions::Check() const {
  if (model_threads < 0) throw OptionError("model_threads must be >= 0");
  if (nprobe < 0 || ef_search < 0 || refine < 0)
    throw OptionError("nprobe, ef_search and refine must be >= 0");
  if (feature_cache_bytes < 0) throw OptionError("feature_cache_bytes must be >= 0");
}

Index Index::Open(const fs::path& dir, const IndexOpenOptions& open) {
  open.Check();
  const fs::path mp = dir / "index.json";
  if (!fs::exists(mp)) throw Error("no index at " + dir.string() + " (index.json missing)");
  Index idx;
  idx.dir_ = dir;
  idx.cache_->capacity = open.feature_cache_bytes;
  idx.manifest_ = ReadJsonFile(mp);
  CheckSchema(idx.manifest_, dir);
  std::string training_set;
  try {
    const auto& p = idx.manifest_.at("producer");
    idx.options_ = IndexOptions::FromJson(p.at("options"));
    idx.tags_.features = p.at("tags").at("features");
    idx.tags_.global = p.at("tags").at("global");
    idx.tags_.producer = p.at("producer_tag");
    training_set = p.at("training_set");
    for (const auto& im : idx.manifest_.at("images")) {
      idx.keys_.push_back(im.at("key"));
      idx.paths_.push_back(im.at("path"));
      idx.feature_files_.push_back(im.at("feature_file"));
      idx.full_feature_files_.push_back(im.value("full_resolution_feature_file", ""));
      idx.hashes_.push_back(StoredContentHash(im, "image \"" + idx.keys_.back() + "\""));
    }
  } catch (const nlohmann::json::exception& e) {
    throw Error("index " + dir.string() + ": malformed index.json: " + e.what());
  } catch (const Error& e) {
    throw Error("index " + dir.string() +
                ": malformed producer options in index.json: " + e.what());
  }
  auto& gopt = idx.options_.global;
  if (!open.models_dir.empty()) {
    idx.options_.features.model_dir = open.models_dir;
    gopt.model.model_dir = open.models_dir;
    if (open.global_model.empty() && !gopt.model.model_path.empty())
      gopt.model.model_path =
          (fs::path(open.models_dir) / fs::path(gopt.model.model_path).filename()).string();
  }
  if (!open.global_model.empty()) gopt.model.model_path = open.global_model;
  if (open.model_threads > 0) gopt.model.threads = open.model_threads;
  try {
    idx.descriptor_ = CreateGlobalDescriptor(gopt);
  } catch (const Error& e) {
    throw Error("index " + dir.string() + ": cannot remake its global descriptor (" + gopt.type +
                "): " + e.what());
  }
  if (idx.descriptor_->Tag() != idx.tags_.global)
    throw Error("index " + dir.string() + " was built with global descriptor [" + idx.tags_.global +
                "], the model given now makes [" + idx.descriptor_->Tag() + "] (" +
                TagDifference(idx.tags_.global, idx.descriptor_->Tag()) +
                "): use the model file the index was built with, or rebuild the index");
  const std::string global_stage_tag = idx.tags_.features + ";global=" + idx.tags_.global;
  if (idx.descriptor_->Trainable() &&
      !SameProducer(idx.descriptor_->Load(dir), global_stage_tag, training_set))
    throw Error("index " + dir.string() + ": the trained state of its global descriptor " +
                "(vocabulary.bin) is missing or does not belong to index.json (rebuild)");
  std::vector<std::string> names;
  nlohmann::json prov;
  idx.global_ = MappedMatrixFile::Open(dir / "global.bin", &names, &prov);
  if (names != idx.keys_ || !SameProducer(prov, idx.tags_.producer, training_set))
    throw Error("index " + dir.string() + ": global.bin does not belong to index.json (rebuild)");
  if (idx.options_.pca.dim > 0) {
    const fs::path pp = dir / "pca.bin";
    if (!fs::exists(pp))
      throw Error("index " + dir.string() + " was built with PCA-whitening but pca.bin is missing");
    nlohmann::json pprov;
    idx.pca_ = PcaWhitening::Read(pp, &pprov);
    if (!SameProducer(pprov, idx.tags_.producer, training_set) ||
        idx.pca_.dim() != idx.options_.pca.dim || idx.pca_.dim() != idx.global_.cols() ||
        (idx.descriptor_->Dim() > 0 && idx.pca_.input_dim() != idx.descriptor_->Dim()))
      throw Error("index " + dir.string() + ": pca.bin does not belong to index.json (rebuild)");
  }
  if (idx.options_.search.backend != "exact") {
    const fs::path sp = dir / "search.faiss";
    if (!fs::exists(sp))
      throw Error("index " + dir.string() + " was built with --search " +
                  idx.options_.search.backend + " but search.faiss is missing (rebuild)");
    SearchOptions so = idx.options_.search;
    if (open.nprobe > 0) so.nprobe = open.nprobe;
    if (open.ef_search > 0) so.hnsw_ef_search = open.ef_search;
    if (open.refine > 0) so.refine = open.refine;
    nlohmann::json h;
    auto ann = std::make_shared<AnnIndex>(AnnIndex::Deserialize(ReadFileToString(sp), so, &h));
    if (h.value("producer", "") != idx.tags_.producer || ann->size() != idx.global_.rows())
      throw Error("index " + dir.string() +
                  ": search.faiss does not belong to index.json (rebuild)");
    idx.ann_ = std::move(ann);
  }
  return idx;
}

std::vector<std::vector<Neighbour>> Index::Search(const RowMatrixXf& queries, int k) const {
  return ann_ ? ann_->Search(global(), queries, k) : ExactTopK(global(), queries, k);
}

std::string Index::SearchDescription() const { return ann_ ? ann_->Description() : "exact"; }

Eigen::VectorXf Index::Describe(const PreparedImage& image, const LocalFeatures& features) const {
  const Eigen::VectorXf v = descriptor_->Describe(image, features);
  return pca_.dim() > 0 ? pca_.Apply(v) : v;
}

PreprocessOptions Index::QueryPreprocess(
    const std::optional<PinholeCalibration>& calibration) const {
  PreprocessOptions p = options_.preprocess;
  p.calibration = calibration;
  return p;
}

namespace {
// Bytes of memory the features take (their vectors and descriptor matrix).
int64_t FeatureBytes(const LocalFeatures& f) {
  return static_cast<int64_t>(
      sizeof(LocalFeatures) + f.type.size() + f.keypoints.capacity() * sizeof(cv::Point2f) +
      f.scores.capacity() * sizeof(float) + f.descriptors.total() * f.descriptors.elemSize());
}
}  // namespace

std::shared_ptr<const LocalFeatures> Index::Features(int i) const {
  {
    std::lock_guard lock(cache_->mu);
    auto it = cache_->map.find(i);
    if (it != cache_->map.end()) {
      cache_->order.splice(cache_->order.begin(), cache_->order, it->second.position);
      return it->second.features;
    }
  }
  auto f =
      std::make_shared<const LocalFeatures>(ReadFeatureFile(dir_ / "features" / feature_files_[i]));
  const int64_t bytes = FeatureBytes(*f);
  std::lock_guard lock(cache_->mu);
  if (auto it = cache_->map.find(i); it != cache_->map.end()) return it->second.features;
  if (bytes > cache_->capacity) return f;  // larger than the whole cache: not kept
  // Least recently used out until the new entry fits.
  while (cache_->bytes + bytes > cache_->capacity) {
    const auto last = cache_->map.find(cache_->order.back());
    cache_->bytes -= last->second.bytes;
    cache_->map.erase(last);
    cache_->order.pop_back();
  }
  cache_->order.push_front(i);
  cache_->map[i] = {f, bytes, cache_->order.begin()};
  cache_->bytes += bytes;
  return f;
}

std::shared_ptr<const LocalFeatures> Index::FullResolutionFeatures(int i) const {
  if (full_feature_files_[i].empty()) return nullptr;
  return std::make_shared<const LocalFeatures>(
      ReadFeatureFile(dir_ / "features" / full_feature_files_[i]));
}

int64_t Index::FeatureCacheBytes() const {
  std::lock_guard lock(cache_->mu);
  return cache_->bytes;
}

}  // namespace underloc
