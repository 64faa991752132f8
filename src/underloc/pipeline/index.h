#pragma once
// The index: per-image local features and global descriptors of a database, on disk.
//
// Layout of an index folder (schema kIndexSchema):
//   index.json        manifest: schema_version, producer (the full options of every stage that
//                     made it, including the preprocessing and calibration, and their tags),
//                     images [{key, path, feature_file, content_hash}], errors
//   features/*.ulf    one feature file per image (features/features.h); written atomically, so a
//                     file that exists is complete: a killed run resumes where it stopped
//   features/*.full.ulf  only with keep_full_resolution_features: the image's full-resolution
//                     features for the final registration (pipeline/registration.h
//                     FullResolutionFeatures), so a query extracts only its own
//   vocabulary.bin    trained state of a trainable global descriptor (VLAD centres)
//   global.bin        one global descriptor per indexed image, rows named by image key (after
//                     PCA-whitening when the index has it); Index::Open maps it read-only
//   pca.bin           only with PCA-whitening (--pca-dim): mean and projection learned on the
//                     database's global descriptors (retrieval/pca.h)
//   search.faiss      only with an approximate search (--search ivfpq|hnsw): the FAISS index of
//                     global.bin's rows, after a one-line JSON header (producer, options, rows)
// BuildIndex runs four stages: extract (local features) -> train (the global descriptor, then
// PCA) -> encode (global.bin, then search.faiss) -> manifest (index.json, last: an index is
// complete once it exists). Each stage is skipped when its artefact exists and was made by the same
// producer from the same images. Every artefact records its producer tag; opening or extending an
// index with other features, preprocessing or models is refused with an error that says what
// differs.
#include <filesystem>
#include <list>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <unordered_map>
#include <vector>

#include "underloc/features/features.h"
#include "underloc/io/image.h"
#include "underloc/retrieval/ann.h"
#include "underloc/retrieval/global_descriptor.h"
#include "underloc/retrieval/pca.h"
#include "underloc/retrieval/vlad.h"

namespace underloc {

inline constexpr int kIndexSchema = 2;

// One image to index or query: a key that names it in outputs, and the file.
struct ImageItem {
  std::string key;  // e.g. the file name, or "rgb_0/000001.jpg" in a sequence
  std::filesystem::path path;
  // Navigation (heading, altitude) when known: navigation-normalised views use it
  // (PreprocessOptions::normalize).
  std::optional<ImageNav> nav = std::nullopt;
};
// Items for every image in a folder (key = file name); non-image files are returned in `skipped`.
std::vector<ImageItem> ImageItemsFromFolder(const std::filesystem::path& dir,
                                            std::vector<std::filesystem::path>* skipped = nullptr);

struct IndexOptions {
  PreprocessOptions preprocess;  // calibration: the database camera's (undistorted when distorted)
  FeatureOptions features;
  GlobalOptions global;     // the global descriptor (default VLAD)
  PcaWhiteningOptions pca;  // dim 0 (default): global descriptors as the descriptor gives them
  // The search of the global descriptors: exact (default) or an approximate FAISS index trained
  // on the database and stored as search.faiss (retrieval/ann.h).
  SearchOptions search;
  // Also store each image's full-resolution features (features/*.full.ulf), this many strongest
  // (in [16, 100000]): the final registration of a query whose
  // RefineOptions::full_resolution_keypoints is the same reads them instead of extracting the
  // database image's again. Classical extractors only; a 4 096-keypoint SIFT file takes 0.6 MB.
  bool keep_full_resolution_features = false;
  int full_resolution_keypoints = 4096;
  int threads = 2;  // worker threads for extraction/encoding (>= 1)
  // With PCA: database rows described, projected and written at once (memory: this many raw
  // global descriptors besides the pca.max_training_rows training rows), in [1, 1048576].
  int encode_block_rows = 1024;
  bool strict = false;  // a bad image aborts the run instead of being skipped and reported
  bool quiet = false;   // no progress output
  // Scale-out (docs/scale.md): shard `shard` of `shards` extracts the local features of its
  // deterministic slice of the image list only (images [shard·n/shards, (shard+1)·n/shards) in the
  // given order) and writes features/ plus its own report shards/shard-<i>-of-<n>.json, no shared
  // file; many shards may write into one folder at once. features_only (implied by shards > 1):
  // stop after the extract stage. A plain BuildIndex afterwards reuses every feature file and
  // gives the same bytes as a single-machine run.
  int shard = 0;
  int shards = 1;
  bool features_only = false;
  void Check() const;
  // The options that make an index (not threads/encode_block_rows/strict/quiet/sharding), as
  // stored in index.json.
  nlohmann::json ToJson() const;
  // Inverse of ToJson (the others keep their defaults); throws Error naming the field.
  static IndexOptions FromJson(const nlohmann::json& j);
};

// Tags of the producers of an index: what its artefacts are checked against. `features` covers
// the local features and preprocessing (feature files carry it, so a run that changes only the
// global descriptor reuses them), `global` the global descriptor, `producer` all of it.
struct ProducerTags {
  std::string features, global, producer;
};
// The tags of an extractor and a global descriptor made from `options` (learned ones include the
// model file's name and sha256).
ProducerTags MakeProducerTags(const IndexOptions& options, const FeatureExtractor& extractor,
                              const GlobalDescriptor& global);

struct ItemError {
  std::string key;
  std::string path;
  std::string error;
};

struct IndexSummary {
  int total = 0;      // images given
  int extracted = 0;  // features computed in this run
  int reused = 0;     // already in the index (resumed)
  int failed = 0;     // skipped with an error
  std::vector<ItemError> errors;
  double extract_ms = 0, train_ms = 0, encode_ms = 0, total_ms = 0;
  std::vector<std::string> skipped_stages;  // stages whose artefacts were reused ("train", ...)
  std::vector<std::string> warnings;        // summarised, e.g. images without a heading
  std::string normalize;                    // the view normalisation used: none | nav
  nlohmann::json ToJson() const;
};

// The view normalisation an index of `images` uses: "auto" becomes "nav" when any image has a
// heading, else "none"; with "nav", normalize_altitude_m 0 becomes the median altitude of the
// images that have one (-1, rotation only, when none has). Appends to `warnings` how many (and
// which) images have no heading or no altitude.
PreprocessOptions ResolveViewNormalization(const std::vector<ImageItem>& images,
                                           PreprocessOptions preprocess,
                                           std::vector<std::string>* warnings = nullptr);
// "N of M images have no heading (not rotated north-up): a, b, c, ..." for the keys of the
// items with `missing` set; empty when none is.
std::string MissingNavWarning(const std::vector<std::string>& keys, std::size_t total,
                              const std::string& what);

// Builds or extends (resumes) the index in `dir`. Throws Error on a producer mismatch, a schema
// mismatch, when no image could be indexed, or on the first bad image in strict mode.
IndexSummary BuildIndex(const std::vector<ImageItem>& images, const std::filesystem::path& dir,
                        const IndexOptions& options);

// Joins the feature files of shard folders (each made by BuildIndex with shards = N into its own
// folder) into `dir`, after checking that the folders hold shards 0..N-1 of one N exactly once,
// all made by the same producer (features and preprocessing) as `options` would make: a missing,
// duplicated or mismatched shard throws Error naming it. Files are hard-linked (copied across
// filesystems). Then BuildIndex(images, dir, options) finishes the index; MergeShards does that too
// when `images` is not empty and returns its summary.
IndexSummary MergeShards(const std::vector<std::filesystem::path>& shard_dirs,
                         const std::vector<ImageItem>& images, const std::filesystem::path& dir,
                         const IndexOptions& options);

// How an index is opened for querying: where it finds model files when they are no longer where
// it was built (another machine), query-time search settings, and its memory.
struct IndexOpenOptions {
  std::string models_dir;    // replaces the stored folder of learned features/matchers/models
  std::string global_model;  // replaces the stored global model file
  int model_threads = 0;     // > 0: ONNX Runtime intra-op threads of the global model
  // Query-time settings of an approximate search index (0: as stored in the index).
  int nprobe = 0, ef_search = 0, refine = 0;
  // Bound of Index::Features' cache of database features, in bytes of the features in memory
  // (a 2 048-keypoint RootSIFT image takes about 1 MiB there); 0: no cache.
  int64_t feature_cache_bytes = int64_t{256} << 20;
  void Check() const;  // throws OptionError naming the field
};

// A built index opened for querying.
class Index {
 public:
  // Builds or extends (resumes) the index in `dir`; see BuildIndex.
  static IndexSummary Build(const std::vector<ImageItem>& images, const std::filesystem::path& dir,
                            const IndexOptions& options = {});
  // Throws Error naming the folder when it is no index, of another schema, or incomplete, and
  // when its global descriptor cannot be remade as it was (e.g. the model file changed: the
  // message gives both tags).
  static Index Open(const std::filesystem::path& dir, const IndexOpenOptions& open = {});

  const std::filesystem::path& dir() const { return dir_; }
  int size() const { return static_cast<int>(keys_.size()); }
  const std::string& key(int i) const { return keys_[i]; }
  const std::string& path(int i) const { return paths_[i]; }
  uint64_t content_hash(int i) const { return hashes_[i]; }
  // One global descriptor per row, mapped read-only from global.bin (retrieval/vlad.h).
  Eigen::Map<const RowMatrixXf> global() const { return global_.matrix(); }
  // Top-k database images of each query descriptor row: exact, or through the index's approximate
  // search (then re-scored exactly; retrieval/ann.h). Same contract as ExactTopK.
  std::vector<std::vector<Neighbour>> Search(const RowMatrixXf& queries, int k) const;
  // The search in use: "exact" or the FAISS factory string.
  std::string SearchDescription() const;
  // The global descriptor of a preprocessed image and its local features made exactly as the
  // database's were: the index's descriptor (trained state loaded), then its PCA-whitening.
  Eigen::VectorXf Describe(const PreparedImage& image, const LocalFeatures& features) const;
  const GlobalDescriptor& global_descriptor() const { return *descriptor_; }
  const IndexOptions& options() const { return options_; }  // as stored (threads/strict default)
  const ProducerTags& tags() const { return tags_; }
  // The preprocessing of a query image: the index's, undistorted with the QUERY camera's own
  // calibration (none: not undistorted), so database and queries may come from other cameras.
  PreprocessOptions QueryPreprocess(const std::optional<PinholeCalibration>& calibration) const;
  const nlohmann::json& manifest() const { return manifest_; }
  // Local features of database image i, read from disk through an LRU cache that holds at most
  // IndexOpenOptions::feature_cache_bytes of features (thread-safe).
  std::shared_ptr<const LocalFeatures> Features(int i) const;
  // Bytes of features the cache holds now (<= feature_cache_bytes).
  int64_t FeatureCacheBytes() const;
  // The stored full-resolution features of database image i (full-resolution pixels, strongest
  // first; IndexOptions::keep_full_resolution_features), read from disk, not cached; null when the
  // index has none for it.
  std::shared_ptr<const LocalFeatures> FullResolutionFeatures(int i) const;

 private:
  std::filesystem::path dir_;
  nlohmann::json manifest_;
  IndexOptions options_;
  ProducerTags tags_;
  std::vector<std::string> keys_, paths_, feature_files_;
  std::vector<std::string> full_feature_files_;  // empty entry: none stored
  std::vector<uint64_t> hashes_;
  MappedMatrixFile global_;
  std::shared_ptr<GlobalDescriptor> descriptor_;
  PcaWhitening pca_;                     // dim() == 0: none
  std::shared_ptr<const AnnIndex> ann_;  // null: exact search
  struct Cache {
    struct Entry {
      std::shared_ptr<const LocalFeatures> features;
      int64_t bytes = 0;
      std::list<int>::iterator position;  // in `order`
    };
    std::mutex mu;
    std::list<int> order;  // most recently used first
    std::unordered_map<int, Entry> map;
    int64_t bytes = 0;     // sum of the entries' bytes
    int64_t capacity = 0;  // bound of `bytes`
  };
  std::shared_ptr<Cache> cache_ = std::make_shared<Cache>();
};

}  // namespace underloc
