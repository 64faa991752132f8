// Exact vs approximate search of global descriptors at scale, on synthetic descriptors (clustered
// unit vectors, like the descriptors of revisited places; queries are noisy copies of known
// database rows). Writes one JSON object to stdout:
//   build/bench/bench_search --n 100000 --d 512 --queries 500 --backends exact,ivfpq,hnsw
// per backend: build seconds, index bytes, ms per query (one query at a time, as `underloc
// query` searches), Recall@1 of the source row, and Recall@10 relative to exact (share of the
// exact top-10 the backend returns). Threads: --threads (OpenMP/BLAS), default 1.
#include <omp.h>

#include <chrono>
#include <cstdio>
#include <iostream>
#include <nlohmann/json.hpp>
#include <random>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "underloc/retrieval/ann.h"
#include "underloc/retrieval/search.h"

namespace {

using underloc::RowMatrixXf;
using Clock = std::chrono::steady_clock;

double Seconds(Clock::time_point a) {
  return std::chrono::duration<double>(Clock::now() - a).count();
}

std::vector<std::string> Split(const std::string& s) {
  std::vector<std::string> out;
  std::stringstream ss(s);
  for (std::string t; std::getline(ss, t, ',');) out.push_back(t);
  return out;
}

}  // namespace

int main(int argc, char** argv) {
  long n = 100000, nq = 500;
  int d = 512, k = 10, threads = 1;
  std::string backends = "exact,ivfpq,hnsw";
  underloc::SearchOptions so;
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string a = argv[i], v = argv[i + 1];
    if (a == "--n")
      n = std::stol(v);
    else if (a == "--d")
      d = std::stoi(v);
    else if (a == "--queries")
      nq = std::stol(v);
    else if (a == "--k")
      k = std::stoi(v);
    else if (a == "--threads")
      threads = std::stoi(v);
    else if (a == "--backends")
      backends = v;
    else if (a == "--nprobe")
      so.nprobe = std::stoi(v);
    else if (a == "--refine")
      so.refine = std::stoi(v);
    else if (a == "--pca-dim")
      so.pca_dim = std::stoi(v);
    else if (a == "--ef-search")
      so.hnsw_ef_search = std::stoi(v);
    else if (a == "--train-max")
      so.train_max = std::stoi(v);
    else {
      std::cerr << "unknown option " << a << "\n";
      return 2;
    }
  }
  omp_set_num_threads(threads);
  // Data: 1 cluster per 50 rows, cluster spread 0.6, query noise 0.02 (before normalising).
  std::mt19937_64 rng(42);
  std::normal_distribution<float> g(0.f, 1.f);
  const long clusters = std::max(1L, n / 50);
  RowMatrixXf centres(clusters, d);
  for (long i = 0; i < centres.size(); ++i) centres.data()[i] = g(rng);
  RowMatrixXf db(n, d);
  for (long i = 0; i < n; ++i) {
    for (int c = 0; c < d; ++c) db(i, c) = centres(i % clusters, c) + 0.6f * g(rng);
    db.row(i).normalize();
  }
  RowMatrixXf queries(nq, d);
  std::vector<long> truth;
  std::uniform_int_distribution<long> pick(0, n - 1);
  for (long q = 0; q < nq; ++q) {
    truth.push_back(pick(rng));
    for (int c = 0; c < d; ++c) queries(q, c) = db(truth.back(), c) + 0.02f * g(rng);
    queries.row(q).normalize();
  }

  nlohmann::json out = {{"n", n},
                        {"d", d},
                        {"queries", nq},
                        {"k", k},
                        {"threads", threads},
                        {"search_options", so.ToJson()}};
  std::vector<std::vector<underloc::Neighbour>> exact;
  auto one_by_one = [&](auto&& search) {
    std::vector<std::vector<underloc::Neighbour>> res(static_cast<std::size_t>(nq));
    const auto t = Clock::now();
    for (long q = 0; q < nq; ++q) res[q] = search(RowMatrixXf(queries.row(q)))[0];
    return std::pair{res, 1000.0 * Seconds(t) / nq};
  };
  auto score = [&](const std::vector<std::vector<underloc::Neighbour>>& res) {
    double r1 = 0, r10 = 0;
    for (long q = 0; q < nq; ++q) {
      r1 += !res[q].empty() && res[q][0].index == truth[q];
      if (exact.empty()) continue;
      std::set<int> e;
      for (int i = 0; i < k && i < static_cast<int>(exact[q].size()); ++i)
        e.insert(exact[q][i].index);
      for (int i = 0; i < k && i < static_cast<int>(res[q].size()); ++i)
        r10 += e.count(res[q][i].index);
    }
    return std::pair{r1 / nq, exact.empty() ? 1.0 : r10 / (double(nq) * k)};
  };
  for (const std::string& b : Split(backends)) {
    nlohmann::json r;
    if (b == "exact") {
      auto [res, ms] =
          one_by_one([&](const RowMatrixXf& q) { return underloc::ExactTopK(db, q, k); });
      exact = res;
      const auto [r1, r10] = score(res);
      r = {{"ms_per_query", ms},
           {"recall_at_1", r1},
           {"recall_at_10_vs_exact", r10},
           {"bytes", static_cast<double>(db.size()) * sizeof(float)}};
    } else {
      underloc::SearchOptions o = so;
      o.backend = b;
      const auto t = Clock::now();
      const underloc::AnnIndex ann = underloc::AnnIndex::Train(db, o);
      const double build_s = Seconds(t);
      const std::size_t bytes = ann.Serialize().size();
      auto [res, ms] = one_by_one([&](const RowMatrixXf& q) { return ann.Search(db, q, k); });
      const auto [r1, r10] = score(res);
      r = {{"factory", ann.Description()}, {"build_s", build_s}, {"bytes", bytes},
           {"ms_per_query", ms},           {"recall_at_1", r1},  {"recall_at_10_vs_exact", r10}};
    }
    out["backends"][b] = r;
    std::cerr << b << ": " << r.dump() << "\n";
  }
  std::cout << out.dump(2) << "\n";
  return 0;
}
