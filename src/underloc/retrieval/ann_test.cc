#include "underloc/retrieval/ann.h"

#include <gtest/gtest.h>

#include <random>
#include <set>

#include "underloc/core/error.h"

namespace underloc {
namespace {

// Clustered unit vectors (like global descriptors of one site: images of a place are close) and
// queries that are noisy copies of known database rows.
struct Data {
  RowMatrixXf db, queries;
  std::vector<int> truth;  // the database row each query was made from
};

Data MakeData(int n, int d, int nq, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<float> g(0.f, 1.f);
  const int clusters = std::max(1, n / 50);
  RowMatrixXf centres(clusters, d);
  for (int i = 0; i < centres.size(); ++i) centres.data()[i] = g(rng);
  Data out;
  out.db.resize(n, d);
  for (int i = 0; i < n; ++i) {
    for (int c = 0; c < d; ++c) out.db(i, c) = centres(i % clusters, c) + 0.6f * g(rng);
    out.db.row(i).normalize();
  }
  out.queries.resize(nq, d);
  std::uniform_int_distribution<int> pick(0, n - 1);
  for (int q = 0; q < nq; ++q) {
    const int t = pick(rng);
    out.truth.push_back(t);
    for (int c = 0; c < d; ++c) out.queries(q, c) = out.db(t, c) + 0.02f * g(rng);
    out.queries.row(q).normalize();
  }
  return out;
}

double OverlapAtK(const std::vector<std::vector<Neighbour>>& a,
                  const std::vector<std::vector<Neighbour>>& b, int k) {
  double hit = 0;
  for (std::size_t q = 0; q < a.size(); ++q) {
    std::set<int> e;
    for (int i = 0; i < k && i < static_cast<int>(a[q].size()); ++i) e.insert(a[q][i].index);
    for (int i = 0; i < k && i < static_cast<int>(b[q].size()); ++i) hit += e.count(b[q][i].index);
  }
  return hit / (static_cast<double>(a.size()) * k);
}

TEST(Ann, FactoryFollowsTheDatabaseSize) {
  SearchOptions o;
  o.backend = "ivfpq";
  EXPECT_EQ(AnnFactory(o, 100000, 512), "PCA256,IVF1265,PQ32x8");
  EXPECT_EQ(AnnFactory(o, 2000, 64), "IVF51,PQ8x5");  // 2^5 * 39 <= 2000 < 2^6 * 39
  o.pca_dim = 0;
  o.pq_m = 48;  // not a divisor of 512: the next smaller divisor
  EXPECT_EQ(AnnFactory(o, 100000, 512), "IVF1265,PQ32x8");
  o.backend = "hnsw";
  o.pca_dim = 128;
  EXPECT_EQ(AnnFactory(o, 100000, 512), "PCA128,HNSW32");
  o.factory = "Flat";
  EXPECT_EQ(AnnFactory(o, 10, 4), "Flat");
  SearchOptions bad;
  bad.backend = "lsh";
  EXPECT_THROW(bad.Check(), OptionError);
  bad = SearchOptions{};
  bad.refine = 0;
  EXPECT_THROW(bad.Check(), OptionError);
  const SearchOptions back = SearchOptions::FromJson(o.ToJson());
  EXPECT_EQ(back.ToJson(), o.ToJson());
  EXPECT_THROW(SearchOptions::FromJson({{"nprobe", "many"}}), Error);
  EXPECT_THROW(AnnIndex::Train(RowMatrixXf(0, 8), o), Error);
}

class AnnBackends : public ::testing::TestWithParam<const char*> {};

TEST_P(AnnBackends, FindsWhatExactSearchFindsAndIsDeterministic) {
  const Data data = MakeData(3000, 64, 200, 7);
  SearchOptions o;
  o.backend = GetParam();
  const AnnIndex ann = AnnIndex::Train(data.db, o);
  EXPECT_EQ(ann.size(), 3000);
  const auto exact = ExactTopK(data.db, data.queries, 10);
  const auto got = ann.Search(data.db, data.queries, 10);
  ASSERT_EQ(got.size(), exact.size());
  int r1 = 0;
  for (std::size_t q = 0; q < got.size(); ++q) {
    ASSERT_EQ(got[q].size(), 10u);
    r1 += got[q][0].index == data.truth[q];
    // Candidates come back scored exactly and in exact order.
    for (std::size_t c = 0; c < got[q].size(); ++c) {
      EXPECT_FLOAT_EQ(got[q][c].similarity, data.db.row(got[q][c].index).dot(data.queries.row(q)));
      if (c) {
        EXPECT_GE(got[q][c - 1].similarity, got[q][c].similarity);
      }
    }
  }
  EXPECT_GE(r1, 196) << "Recall@1 of the known source rows";
  EXPECT_GE(OverlapAtK(exact, got, 10), 0.9) << ann.Description();

  // Written and read back: the same answers; trained again: the same bytes.
  const std::string bytes = ann.Serialize();
  const AnnIndex back = AnnIndex::Deserialize(bytes, o);
  EXPECT_EQ(back.Description(), ann.Description());
  const auto again = back.Search(data.db, data.queries, 10);
  for (std::size_t q = 0; q < got.size(); ++q)
    for (std::size_t c = 0; c < got[q].size(); ++c) EXPECT_EQ(again[q][c].index, got[q][c].index);
  EXPECT_EQ(AnnIndex::Train(data.db, o).Serialize(), bytes);

  // The ExactTopK contract: k clamped to the database, non-finite queries get nothing, and the
  // index refuses a database it was not built from.
  RowMatrixXf odd = data.queries.topRows(2);
  odd(1, 0) = std::nanf("");
  const auto small = ann.Search(data.db, odd, 5000);
  EXPECT_EQ(small[0].size(), 3000u);
  EXPECT_TRUE(small[1].empty());
  EXPECT_THROW(ann.Search(data.db.topRows(10), odd, 1), Error);
  EXPECT_THROW(AnnIndex::Deserialize("garbage", o), Error);
}

INSTANTIATE_TEST_SUITE_P(Backends, AnnBackends, ::testing::Values("ivfpq", "hnsw"));

}  // namespace
}  // namespace underloc
