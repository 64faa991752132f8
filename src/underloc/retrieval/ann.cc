#include "underloc/retrieval/ann.h"

#include <faiss/AutoTune.h>
#include <faiss/Index.h>
#include <faiss/IndexHNSW.h>
#include <faiss/IndexIVFPQ.h>
#include <faiss/IndexPreTransform.h>
#include <faiss/impl/FaissException.h>
#include <faiss/impl/io.h>
#include <faiss/index_factory.h>
#include <faiss/index_io.h>
#include <omp.h>

#include <algorithm>
#include <cmath>
#include <numeric>
#include <opencv2/core.hpp>
#include <random>
#include <regex>

#include "underloc/core/error.h"
#include "underloc/core/json_fields.h"
#include "underloc/core/thread_scope.h"

namespace underloc {
namespace {

using idx_t = faiss::Index::idx_t;

void Require(bool ok, const std::string& what) {
  if (!ok) throw OptionError("search: " + what);
}

// FAISS errors as the project's, naming what was being done.
template <class F>
auto Faiss(const std::string& what, F&& f) {
  try {
    return f();
  } catch (const faiss::FaissException& e) {
    throw Error("FAISS (" + what + "): " + e.msg);
  }
}

// The HNSW index inside a factory index (possibly behind a PCA), or nullptr.
faiss::IndexHNSW* FindHnsw(faiss::Index* index) {
  if (auto* pre = dynamic_cast<faiss::IndexPreTransform*>(index)) index = pre->index;
  return dynamic_cast<faiss::IndexHNSW*>(index);
}

}  // namespace

void SearchOptions::Check() const {
  Require(backend == "exact" || backend == "ivfpq" || backend == "hnsw",
          "backend '" + backend + "' unknown; allowed: exact, ivfpq, hnsw");
  Require(pca_dim >= 0, "pca_dim must be >= 0");
  Require(ivf_lists >= 0, "ivf_lists must be >= 0");
  Require(pq_m >= 0 && pq_m <= 256, "pq_m must be in [0, 256]");
  Require(pq_bits >= 4 && pq_bits <= 8, "pq_bits must be in [4, 8]");
  Require(nprobe >= 1, "nprobe must be >= 1");
  Require(hnsw_m >= 4 && hnsw_m <= 256, "hnsw_m must be in [4, 256]");
  Require(hnsw_ef_construction >= 1 && hnsw_ef_search >= 1, "hnsw ef values must be >= 1");
  Require(refine >= 1 && refine <= 64, "refine must be in [1, 64]");
  Require(train_max >= 0, "train_max must be >= 0");
}

nlohmann::json SearchOptions::ToJson() const {
  return {{"backend", backend},
          {"factory", factory},
          {"pca_dim", pca_dim},
          {"ivf_lists", ivf_lists},
          {"pq_m", pq_m},
          {"pq_bits", pq_bits},
          {"nprobe", nprobe},
          {"hnsw_m", hnsw_m},
          {"hnsw_ef_construction", hnsw_ef_construction},
          {"hnsw_ef_search", hnsw_ef_search},
          {"refine", refine},
          {"train_max", train_max},
          {"seed", seed}};
}

SearchOptions SearchOptions::FromJson(const nlohmann::json& j) {
  const JsonFields f(j, "search");
  SearchOptions o;
  f.Get("backend", o.backend);
  f.Get("factory", o.factory);
  f.Get("pca_dim", o.pca_dim);
  f.Get("ivf_lists", o.ivf_lists);
  f.Get("pq_m", o.pq_m);
  f.Get("pq_bits", o.pq_bits);
  f.Get("nprobe", o.nprobe);
  f.Get("hnsw_m", o.hnsw_m);
  f.Get("hnsw_ef_construction", o.hnsw_ef_construction);
  f.Get("hnsw_ef_search", o.hnsw_ef_search);
  f.Get("refine", o.refine);
  f.Get("train_max", o.train_max);
  f.Get("seed", o.seed);
  o.Check();
  return o;
}

std::string AnnFactory(const SearchOptions& o, int64_t n, int dim) {
  o.Check();
  if (!o.factory.empty()) return o.factory;
  Require(o.backend != "exact", "the exact backend has no ANN index");
  if (o.backend == "ivfpq" && n < 16)
    throw Error(
        "search: ivfpq needs at least 16 database descriptors (its smallest PQ code book), "
        "the database has " +
        std::to_string(n) + ": use --search exact or hnsw");
  std::string s;
  int d = dim;
  // A PCA learns at most n - 1 directions from n rows.
  if (o.pca_dim > 0 && o.pca_dim < dim && o.pca_dim < n) {
    s += "PCA" + std::to_string(o.pca_dim) + ",";
    d = o.pca_dim;
  }
  if (o.backend == "hnsw") return s + "HNSW" + std::to_string(o.hnsw_m);
  // IVF-PQ: k-means wants ~39 training points per centroid and per PQ code.
  const int64_t max_lists = std::max<int64_t>(1, n / 39);
  const int64_t lists =
      o.ivf_lists > 0 ? o.ivf_lists
                      : std::clamp<int64_t>(std::llround(4 * std::sqrt(double(n))), 1, max_lists);
  int m = o.pq_m > 0 ? o.pq_m : std::clamp(d / 8, 1, 64);
  while (d % m) --m;  // a divisor of the dimension
  int bits = o.pq_bits;
  while (bits > 4 && (int64_t{1} << bits) * 39 > n) --bits;
  return s + "IVF" + std::to_string(lists) + ",PQ" + std::to_string(m) + "x" + std::to_string(bits);
}

AnnIndex::AnnIndex() = default;
AnnIndex::~AnnIndex() = default;
AnnIndex::AnnIndex(AnnIndex&&) noexcept = default;
AnnIndex& AnnIndex::operator=(AnnIndex&&) noexcept = default;

AnnIndex AnnIndex::Train(Eigen::Ref<const RowMatrixXf> db, const SearchOptions& o) {
  o.Check();
  if (db.rows() == 0) throw Error("search: cannot train an ANN index on an empty database");
  if (db.outerStride() != db.cols()) throw Error("search: the database rows are not contiguous");
  AnnIndex a;
  a.description_ = AnnFactory(o, db.rows(), static_cast<int>(db.cols()));
  const int d = static_cast<int>(db.cols());
  a.index_.reset(Faiss("index_factory " + a.description_, [&] {
    return faiss::index_factory(d, a.description_.c_str(), faiss::METRIC_L2);
  }));
  // A seeded sample of rows trains PCA / IVF / PQ (all rows when train_max is 0 or larger).
  const int64_t n = db.rows();
  std::vector<int64_t> order(static_cast<std::size_t>(n));
  std::iota(order.begin(), order.end(), 0);
  // k-means wants ~39 training points per inverted list: more than train_max when there are many.
  int64_t train_max = o.train_max;
  {
    std::smatch m;
    if (train_max > 0 && std::regex_search(a.description_, m, std::regex("IVF([0-9]+)")))
      train_max = std::max<int64_t>(train_max, 40 * std::stoll(m[1]));
  }
  int64_t nt = n;
  if (train_max > 0 && n > train_max) {
    std::mt19937_64 rng(o.seed);
    std::shuffle(order.begin(), order.end(), rng);
    nt = train_max;
    std::sort(order.begin(), order.begin() + nt);
  }
  std::vector<float> train(static_cast<std::size_t>(nt) * d);
  for (int64_t i = 0; i < nt; ++i) std::copy_n(db.row(order[i]).data(), d, train.data() + i * d);
  // Polysemous training (PQ codes ordered for Hamming filtering) is slow and unused here.
  {
    auto* pre = dynamic_cast<faiss::IndexPreTransform*>(a.index_.get());
    if (auto* ivfpq = dynamic_cast<faiss::IndexIVFPQ*>(pre ? pre->index : a.index_.get()))
      ivfpq->do_polysemous_training = false;
  }
  faiss::IndexHNSW* hnsw = FindHnsw(a.index_.get());
  if (hnsw) hnsw->hnsw.efConstruction = o.hnsw_ef_construction;
  Faiss("train " + a.description_, [&] {
    a.index_->train(nt, train.data());
    return 0;
  });
  Faiss("add " + a.description_, [&] {
    // HNSW insertion on several threads depends on their timing: one thread keeps it
    // deterministic. The other stages are deterministic on any number of threads.
    const ThreadScope one(cv::getNumThreads(), hnsw ? 1 : omp_get_max_threads());
    a.index_->add(n, db.data());
    return 0;
  });
  a.SetSearchParameters(o);
  return a;
}

void AnnIndex::SetSearchParameters(const SearchOptions& o) {
  o.Check();
  refine_ = o.refine;
  if (!index_) return;
  faiss::ParameterSpace ps;
  Faiss("search parameters", [&] {
    if (description_.find("IVF") != std::string::npos)
      ps.set_index_parameter(index_.get(), "nprobe", o.nprobe);
    if (faiss::IndexHNSW* h = FindHnsw(index_.get())) h->hnsw.efSearch = o.hnsw_ef_search;
    return 0;
  });
}

std::string AnnIndex::Serialize(nlohmann::json header) const {
  if (!index_) throw Error("search: no ANN index to write");
  if (!header.is_object()) throw Error("search: the ANN file header must be a JSON object");
  faiss::VectorIOWriter w;
  Faiss("write", [&] {
    faiss::write_index(index_.get(), &w);
    return 0;
  });
  header["description"] = description_;
  header["kind"] = "underloc-ann";
  std::string out = header.dump();
  out.push_back('\n');
  out.append(reinterpret_cast<const char*>(w.data.data()), w.data.size());
  return out;
}

nlohmann::json AnnIndex::ReadHeader(const std::string& bytes) {
  const std::size_t nl = bytes.find('\n');
  nlohmann::json h;
  if (nl != std::string::npos && nl < (1u << 20))
    h = nlohmann::json::parse(bytes.begin(), bytes.begin() + static_cast<std::ptrdiff_t>(nl),
                              nullptr, false);
  if (!h.is_object() || h.value("kind", "") != "underloc-ann" || !h.contains("description") ||
      !h["description"].is_string())
    throw Error("search: not an UnderLoc ANN index file");
  return h;
}

AnnIndex AnnIndex::Deserialize(const std::string& bytes, const SearchOptions& o,
                               nlohmann::json* header) {
  const nlohmann::json h = ReadHeader(bytes);
  AnnIndex a;
  a.description_ = h["description"].get<std::string>();
  faiss::VectorIOReader r;
  r.data.assign(bytes.begin() + static_cast<std::ptrdiff_t>(bytes.find('\n')) + 1, bytes.end());
  a.index_.reset(Faiss("read " + a.description_, [&] { return faiss::read_index(&r); }));
  a.SetSearchParameters(o);
  if (header) *header = h;
  return a;
}

std::string AnnIndex::Description() const { return description_; }
int64_t AnnIndex::size() const { return index_ ? index_->ntotal : 0; }

std::vector<std::vector<Neighbour>> AnnIndex::Search(const Eigen::Ref<const RowMatrixXf>& db,
                                                     const RowMatrixXf& queries, int k) const {
  if (!index_) throw Error("search: no ANN index");
  if (db.rows() != index_->ntotal || db.cols() != index_->d)
    throw Error("search: the ANN index holds " + std::to_string(index_->ntotal) + " x " +
                std::to_string(index_->d) + " descriptors, the database " +
                std::to_string(db.rows()) + " x " + std::to_string(db.cols()));
  std::vector<std::vector<Neighbour>> out(static_cast<std::size_t>(queries.rows()));
  if (k <= 0 || db.rows() == 0 || queries.rows() == 0) return out;
  // Asked for (nearly) the whole database: the exact answer is as cheap and complete.
  if (static_cast<int64_t>(k) * refine_ >= db.rows()) return ExactTopK(db, queries, k);
  const int64_t kk = static_cast<int64_t>(k) * refine_;
  std::vector<float> dist(static_cast<std::size_t>(queries.rows() * kk));
  std::vector<idx_t> ids(dist.size(), -1);
  Faiss("search " + description_, [&] {
    index_->search(queries.rows(), queries.data(), kk, dist.data(), ids.data());
    return 0;
  });
  for (Eigen::Index q = 0; q < queries.rows(); ++q) {
    if (!queries.row(q).allFinite()) continue;
    auto& nn = out[static_cast<std::size_t>(q)];
    for (int64_t c = 0; c < kk; ++c) {
      const idx_t i = ids[static_cast<std::size_t>(q * kk + c)];
      if (i < 0) continue;
      nn.push_back({static_cast<int>(i), db.row(i).dot(queries.row(q))});
    }
    // Exact order, ties to the lower index (ExactTopK's rule).
    std::sort(nn.begin(), nn.end(), [](const Neighbour& a, const Neighbour& b) {
      return a.similarity != b.similarity ? a.similarity > b.similarity : a.index < b.index;
    });
    if (static_cast<int>(nn.size()) > k) nn.resize(k);
  }
  return out;
}

}  // namespace underloc
