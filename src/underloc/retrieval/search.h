#pragma once
// Exact nearest-neighbour search on L2-normalised global descriptors.
// Ranking by L2 distance on unit vectors equals ranking by cosine similarity (||a-b||^2 = 2 - 2
// a.b); scores reported are cosine similarities (higher = more similar), ties broken by lower
// index.
#include <vector>

#include "underloc/retrieval/vlad.h"

namespace underloc {

struct Neighbour {
  int index = -1;          // row of the database matrix
  float similarity = 0.f;  // cosine similarity a.b in [-1, 1]
  float l2_distance() const { return std::sqrt(std::max(0.f, 2.f - 2.f * similarity)); }
};

// Top-k database rows for every query row by one blocked GEMM (Eigen; threads from OpenMP).
// k larger than the database is clamped to its size. Non-finite query rows get no neighbours.
// `database` binds an owned matrix or a mapped one (MappedMatrixFile) without a copy.
std::vector<std::vector<Neighbour>> ExactTopK(const Eigen::Ref<const RowMatrixXf>& database,
                                              const RowMatrixXf& queries, int k);

}  // namespace underloc
