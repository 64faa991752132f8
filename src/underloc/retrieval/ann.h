#pragma once
// Approximate nearest-neighbour search of the global descriptors through FAISS, for databases
// where the exact GEMM (retrieval/search.h) grows too slow: IVF-PQ (inverted lists of product-
// quantised codes) or HNSW (a navigable small-world graph), optionally after a PCA the FAISS index
// trains itself. Candidates come back re-scored exactly (cosine on the stored descriptors, the
// same scores as ExactTopK): `refine` times k candidates are taken from the ANN index and the k
// best by exact similarity kept, so the order among returned candidates is exact and only the
// candidate set is approximate.
//
//   SearchOptions o; o.backend = "ivfpq";
//   AnnIndex ann = AnnIndex::Train(global, o);             // index time, on the database
//   WriteFileAtomic(dir / "search.faiss", ann.Serialize({{"producer", tag}}));
//   AnnIndex back = AnnIndex::Deserialize(bytes, o);       // query time
//   auto nn = back.Search(global, queries, 10);           // same contract as ExactTopK
//
// Deterministic: training samples and FAISS's k-means are seeded; HNSW is built on one thread
// (its multi-threaded insertion order is not deterministic).
#include <cstdint>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "underloc/retrieval/search.h"

namespace faiss {
struct Index;
}

namespace underloc {

struct SearchOptions {
  std::string backend = "exact";  // exact | ivfpq | hnsw
  // FAISS index_factory string used instead of the one built from the fields below (advanced;
  // must be an L2 index over the descriptor's dimension).
  std::string factory = "";
  // PCA inside the ANN index when the descriptor is longer and the database has more rows (0 =
  // none).
  int pca_dim = 256;
  int ivf_lists = 0;  // IVF-PQ inverted lists (0 = 4 sqrt(N), at least 1, at most N / 39)
  int pq_m = 0;       // PQ sub-quantisers (0 = dimension / 8, at most 64; must divide it)
  int pq_bits = 8;    // bits per sub-quantiser code, 4..8 (fewer on tiny databases)
  int nprobe = 32;    // IVF lists visited per query
  int hnsw_m = 32;    // HNSW neighbours per node
  int hnsw_ef_construction = 80;
  int hnsw_ef_search = 128;
  int refine = 4;         // exact re-scoring of refine x k ANN candidates (1 = none), 1..64
  int train_max = 20000;  // rows sampled to train PCA / IVF / PQ (0 = all)
  uint64_t seed = 1234;   // training sample and k-means seed
  void Check() const;
  nlohmann::json ToJson() const;
  // Inverse of ToJson: missing keys keep the defaults, wrong types throw naming the field.
  static SearchOptions FromJson(const nlohmann::json& j);
};

class AnnIndex {
 public:
  AnnIndex();
  ~AnnIndex();
  AnnIndex(AnnIndex&&) noexcept;
  AnnIndex& operator=(AnnIndex&&) noexcept;

  // Trains on and adds every row of `database` (L2-normalised descriptors). Throws Error for the
  // exact backend, an empty database or options FAISS refuses (naming them).
  static AnnIndex Train(Eigen::Ref<const RowMatrixXf> database, const SearchOptions& options);
  // File form: `header` (a JSON object, e.g. provenance; "description" is added) on one line,
  // then FAISS's own serialisation.
  std::string Serialize(nlohmann::json header = nlohmann::json::object()) const;
  // `options` gives the query-time settings (nprobe, ef_search, refine); `header` receives the
  // file's header. Throws Error when the bytes are no such file.
  static AnnIndex Deserialize(const std::string& bytes, const SearchOptions& options,
                              nlohmann::json* header = nullptr);
  // Only the header of a file's bytes (cheap: the FAISS part is not parsed).
  static nlohmann::json ReadHeader(const std::string& bytes);

  // Top-k database rows per query row, scored like ExactTopK (cosine on `database`, which must be
  // the matrix the index was built from). Non-finite query rows get no neighbours.
  std::vector<std::vector<Neighbour>> Search(const Eigen::Ref<const RowMatrixXf>& database,
                                             const RowMatrixXf& queries, int k) const;
  std::string Description() const;  // the factory string
  int64_t size() const;
  // Sets the query-time parameters (nprobe, efSearch, refine) of `options`.
  void SetSearchParameters(const SearchOptions& options);

 private:
  std::unique_ptr<faiss::Index> index_;
  std::string description_;
  int refine_ = 4;
};

// The factory string SearchOptions make for a database of n rows of `dim` values.
std::string AnnFactory(const SearchOptions& options, int64_t n, int dim);

}  // namespace underloc
