#pragma once
// Global descriptors from local ones: k-means vocabulary and VLAD aggregation, plus the float
// matrix file used for vocabularies and descriptor databases.
#include <Eigen/Core>
#include <cstdint>
#include <filesystem>
#include <memory>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "underloc/core/atomic_file.h"

namespace underloc {

using RowMatrixXf = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

struct KMeansOptions {
  int num_clusters = 64;    // k (>= 1)
  int max_iterations = 25;  // Lloyd iterations (>= 1)
  uint64_t seed = 42;       // k-means++ seeding; the only source of randomness
  void Check() const;
};
// k-means++ seeding then Lloyd iterations; rows of `data` are points. Deterministic for a seed.
// Throws Error when there are fewer points than clusters.
RowMatrixXf KMeans(const RowMatrixXf& data, const KMeansOptions& options);

// Index of the nearest row of `centers` for every row of `data` (exact, squared L2).
std::vector<int> AssignNearest(const RowMatrixXf& data, const RowMatrixXf& centers);

struct VladOptions {
  int num_clusters = 64;   // vocabulary size; descriptor dim = num_clusters * local dim
  bool power_norm = true;  // signed square root of every component (SSR)
  bool intra_norm = true;  // L2-normalise every cluster's residual block
  int max_training_descriptors = 100000;  // sampled from the database for k-means (>= num_clusters)
  int kmeans_iterations = 25;
  uint64_t seed = 42;
  void Check() const;
  std::string Tag() const;
  nlohmann::json ToJson() const;  // every field, plus the derived "tag"
  // Inverse of ToJson, FromJson(o.ToJson()) == o: missing keys keep the in-class defaults, a key
  // of the wrong type throws Error naming "vlad.<key>", unknown keys and "tag" are ignored;
  // OptionError when Check() refuses the values.
  static VladOptions FromJson(const nlohmann::json& j);
  bool operator==(const VladOptions&) const = default;
};

class VladVocabulary {
 public:
  VladVocabulary() = default;
  VladVocabulary(RowMatrixXf centers, VladOptions options)
      : centers_(std::move(centers)), options_(std::move(options)) {}
  // Trains on local descriptors (rows); samples at most options.max_training_descriptors rows with
  // the options' seed.
  static VladVocabulary Train(const RowMatrixXf& descriptors, const VladOptions& options);
  // Encodes one image's local descriptors (N x D float, D = centers' dim). Returns a unit-L2 vector
  // of num_clusters * D; an image without descriptors gives the zero vector.
  Eigen::VectorXf Encode(const cv::Mat& descriptors) const;
  int dim() const { return static_cast<int>(centers_.size()); }
  const RowMatrixXf& centers() const { return centers_; }
  const VladOptions& options() const { return options_; }

 private:
  RowMatrixXf centers_;
  VladOptions options_;
};

// Float matrix file: magic "ULMAT", uint64 header length, JSON header (rows, cols, row names,
// provenance), raw float32 row-major data. WriteMatrixFile pads the header with spaces so the data
// starts at a multiple of 64 bytes (a mapped file's rows are then aligned). Written atomically;
// reading checks sizes and names the file on error.
void WriteMatrixFile(const std::filesystem::path& path, const RowMatrixXf& m,
                     const std::vector<std::string>& row_names, const nlohmann::json& provenance);
RowMatrixXf ReadMatrixFile(const std::filesystem::path& path, std::vector<std::string>* row_names,
                           nlohmann::json* provenance);

// Writes a matrix file row by row, the same bytes as WriteMatrixFile, without holding the matrix:
// the header is written first, SetRow writes one row at its place (several threads may set
// different rows at once), Commit checks that every row was set and renames the file into place
// (AtomicFileWriter: nothing under `path` until then; dropped without Commit, `path` is untouched).
class MatrixFileWriter {
 public:
  MatrixFileWriter(const std::filesystem::path& path, Eigen::Index rows, Eigen::Index cols,
                   const std::vector<std::string>& row_names, const nlohmann::json& provenance);
  void SetRow(Eigen::Index row, const float* values) { SetRows(row, 1, values); }  // `cols` floats
  void SetRows(Eigen::Index first, Eigen::Index count, const float* values);       // count x cols
  void Commit();

 private:
  AtomicFileWriter file_;
  Eigen::Index rows_, cols_;
  std::uint64_t data_offset_ = 0;
  std::vector<char> set_;  // one flag per row (distinct bytes: safe to set from several threads)
};

// A matrix file opened read-only with POSIX mmap instead of read: opening reads only the header,
// the rows are paged in from the page cache as a search touches them (and can be dropped by the
// kernel under memory pressure), so a process's memory does not hold a private copy of them. The
// header and the file size are checked as ReadMatrixFile does before anything is mapped. A file
// whose data does not start at a multiple of 4 bytes (a header WriteMatrixFile did not pad) is
// read into memory instead. Copies share the mapping; it is unmapped with the last copy. The
// index files are replaced atomically (rename), so a mapped file is never rewritten under it.
class MappedMatrixFile {
 public:
  MappedMatrixFile() = default;  // an empty 0 x 0 matrix
  static MappedMatrixFile Open(const std::filesystem::path& path,
                               std::vector<std::string>* row_names, nlohmann::json* provenance);
  Eigen::Map<const RowMatrixXf> matrix() const { return {data_, rows_, cols_}; }
  Eigen::Index rows() const { return rows_; }
  Eigen::Index cols() const { return cols_; }
  bool mapped() const { return mapped_; }  // false: held in memory (or empty)

 private:
  std::shared_ptr<const void> storage_;  // the mapping or the in-memory copy
  const float* data_ = nullptr;
  Eigen::Index rows_ = 0, cols_ = 0;
  bool mapped_ = false;
};

}  // namespace underloc
