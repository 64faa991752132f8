#include "underloc/retrieval/search.h"

#include <algorithm>
#include <cmath>
#include <numeric>

#include "underloc/core/error.h"

namespace underloc {

std::vector<std::vector<Neighbour>> ExactTopK(const Eigen::Ref<const RowMatrixXf>& db,
                                              const RowMatrixXf& q, int k) {
  if (db.cols() != q.cols() && db.rows() > 0 && q.rows() > 0)
    throw Error("ExactTopK: database descriptors are " + std::to_string(db.cols()) +
                "-d, queries " + std::to_string(q.cols()) + "-d");
  std::vector<std::vector<Neighbour>> out(q.rows());
  const int kk = std::min<int>(k, static_cast<int>(db.rows()));
  if (kk <= 0) return out;
  constexpr Eigen::Index kBlock = 256;
  std::vector<int> idx(db.rows());
  for (Eigen::Index s = 0; s < q.rows(); s += kBlock) {
    const Eigen::Index n = std::min(kBlock, q.rows() - s);
    const RowMatrixXf sim = q.middleRows(s, n) * db.transpose();
    for (Eigen::Index i = 0; i < n; ++i) {
      if (!q.row(s + i).allFinite()) continue;
      const float* r = sim.row(i).data();
      std::iota(idx.begin(), idx.end(), 0);
      std::partial_sort(idx.begin(), idx.begin() + kk, idx.end(),
                        [r](int a, int b) { return r[a] > r[b] || (r[a] == r[b] && a < b); });
      auto& o = out[s + i];
      for (int j = 0; j < kk; ++j) o.push_back({idx[j], r[idx[j]]});
    }
  }
  return out;
}

}  // namespace underloc
