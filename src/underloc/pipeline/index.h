#pragma once
// The index: per-image local features and global descriptors of a database, on disk.
//
// Layout of an index folder (schema kIndexSchema):
//   index.json        manifest: schema_version, producer (features/preprocessing/global tags and
//                     options), images [{key, path, feature_file, content_hash}], errors
//   features/*.ulf    one feature file per image (features/features.h); written atomically, so a
//                     file that exists is complete: a killed run resumes where it stopped
//   vocabulary.bin    VLAD centres (retrieval/vlad.h matrix file)
//   global.bin        one global descriptor per indexed image, rows named by image key (after
//                     PCA-whitening when the index has it)
//   pca.bin           only with PCA-whitening (--pca-dim): mean and projection learned on the
//                     database's VLAD vectors (retrieval/pca.h)
// Every artefact records the producer tags; opening or extending an index with other features or
// preprocessing is refused with an error that says what the index holds and what was asked.
#include <filesystem>
#include <list>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <string>
#include <unordered_map>
#include <vector>

#include "underloc/features/features.h"
#include "underloc/io/image.h"
#include "underloc/retrieval/pca.h"
#include "underloc/retrieval/vlad.h"

namespace underloc {

inline constexpr int kIndexSchema = 1;

// One image to index or query: a key that names it in outputs, and the file.
struct ImageItem {
  std::string key;  // e.g. the file name, or "rgb_0/000001.jpg" in a sequence
  std::filesystem::path path;
};
// Items for every image in a folder (key = file name); non-image files are returned in `skipped`.
std::vector<ImageItem> ImageItemsFromFolder(const std::filesystem::path& dir,
                                            std::vector<std::filesystem::path>* skipped = nullptr);

struct IndexOptions {
  PreprocessOptions preprocess;
  FeatureOptions features;
  VladOptions vlad;
  PcaWhiteningOptions pca;  // dim 0 (default): global descriptors are the VLAD vectors
  int threads = 2;          // worker threads for extraction/encoding (>= 1)
  bool strict = false;      // a bad image aborts the run instead of being skipped and reported
  bool quiet = false;       // no progress output
  void Check() const;
  // Tag of everything that must match between an index and what is added to / queried against it.
  std::string ProducerTag() const;
  // The part of it that local feature files depend on (features and preprocessing): feature
  // files carry this, so a run that changes only the global descriptor options reuses them.
  std::string FeatureTag() const;
};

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
  double extract_ms = 0, vocabulary_ms = 0, encode_ms = 0, total_ms = 0;
  nlohmann::json ToJson() const;
};

// Builds or extends (resumes) the index in `dir`. Throws Error on a producer mismatch, a schema
// mismatch, when no image could be indexed, or on the first bad image in strict mode.
IndexSummary BuildIndex(const std::vector<ImageItem>& images, const std::filesystem::path& dir,
                        const IndexOptions& options);

// A built index opened for querying.
class Index {
 public:
  // Throws Error naming the folder when it is no index, of another schema, or incomplete.
  static Index Open(const std::filesystem::path& dir);

  const std::filesystem::path& dir() const { return dir_; }
  int size() const { return static_cast<int>(keys_.size()); }
  const std::string& key(int i) const { return keys_[i]; }
  const std::string& path(int i) const { return paths_[i]; }
  uint64_t content_hash(int i) const { return hashes_[i]; }
  const RowMatrixXf& global() const { return global_; }
  const VladVocabulary& vocabulary() const { return vocabulary_; }
  // The global descriptor of an image's local features made exactly as the database's were:
  // VLAD with the index's vocabulary, then the index's PCA-whitening when it has one.
  Eigen::VectorXf Describe(const LocalFeatures& features) const;
  const IndexOptions& options() const { return options_; }  // as stored (threads/strict default)
  const nlohmann::json& manifest() const { return manifest_; }
  // Cached local features of database image i (read from disk, small LRU cache; thread-safe).
  std::shared_ptr<const LocalFeatures> Features(int i) const;

 private:
  std::filesystem::path dir_;
  nlohmann::json manifest_;
  IndexOptions options_;
  std::vector<std::string> keys_, paths_, feature_files_;
  std::vector<uint64_t> hashes_;
  RowMatrixXf global_;
  VladVocabulary vocabulary_;
  PcaWhitening pca_;  // dim() == 0: none
  struct Cache {
    std::mutex mu;
    std::list<int> order;
    std::unordered_map<int,
                       std::pair<std::shared_ptr<const LocalFeatures>, std::list<int>::iterator>>
        map;
    std::size_t capacity = 256;
  };
  std::shared_ptr<Cache> cache_ = std::make_shared<Cache>();
};

// Global descriptor of one image's local features with the index's vocabulary (binary descriptors
// are unpacked to 0/1 floats first).
Eigen::VectorXf GlobalDescriptor(const VladVocabulary& vocabulary, const LocalFeatures& features);

}  // namespace underloc
