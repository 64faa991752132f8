#include "underloc/matching/matcher.h"

#include <gtest/gtest.h>

#include <limits>
#include <random>

#include "underloc/core/error.h"
#include "underloc/core/expect_error.h"

using underloc::testing::ExpectJsonError;
using underloc::testing::ExpectOptionError;

namespace underloc {
namespace {

LocalFeatures Make(const std::vector<std::vector<float>>& rows) {
  LocalFeatures f;
  f.type = "test";
  f.descriptors.create(static_cast<int>(rows.size()), 2, CV_32F);
  for (std::size_t i = 0; i < rows.size(); ++i) {
    f.descriptors.at<float>(i, 0) = rows[i][0];
    f.descriptors.at<float>(i, 1) = rows[i][1];
    f.keypoints.emplace_back(float(i), 0.f);
    f.scores.push_back(1.f);
  }
  return f;
}

// Hand-checked: a0=(0,0): nearest b0 (d=0.1), next b1 (d=7.07): ratio passes, mutual. a1=(5,4):
// b1 and b2 both at d=1: ratio 1 fails the 0.8 test. a2=(5,5.2): nearest b1 (d=0.2), next b2
// (d=1.56): passes, and b1's nearest is a2: mutual. So exactly (0,0) and (2,1).
TEST(Matcher, MutualAndRatioByHand) {
  auto a = Make({{0, 0}, {5, 4}, {5, 5.2f}});
  auto b = Make({{0.1f, 0}, {5, 5}, {6, 4}});
  for (const char* backend : {"gemm", "flann"}) {
    MatcherOptions o;
    o.backend = backend;
    auto m = MatchMutualNearestNeighbour(a, b, o);
    ASSERT_EQ(m.size(), 2u) << backend;
    EXPECT_EQ(m[0].i0, 0);
    EXPECT_EQ(m[0].i1, 0);
    EXPECT_NEAR(m[0].score, 0.1f, 1e-5);
    EXPECT_EQ(m[1].i0, 2);
    EXPECT_EQ(m[1].i1, 1);
  }
  // Without the mutual check a1 also matches (b1 at d=1 vs b2 at d=1: ratio fails -> still 2).
  MatcherOptions o;
  o.mutual = false;
  o.ratio = 1.0;
  EXPECT_EQ(MatchMutualNearestNeighbour(a, b, o).size(), 3u);
}

TEST(Matcher, EmptyAndNaNAndMismatch) {
  auto a = Make({{0, 0}, {1, 1}});
  LocalFeatures empty;
  empty.descriptors.create(0, 2, CV_32F);
  EXPECT_TRUE(MatchMutualNearestNeighbour(a, empty, {}).empty());
  auto nan = Make({{std::nanf(""), 0}, {1, 1}});
  MatcherOptions no_ratio;
  no_ratio.ratio = 1.0;
  auto m = MatchMutualNearestNeighbour(nan, a, no_ratio);
  for (const auto& x : m) EXPECT_NE(x.i0, 0);
  LocalFeatures bin;
  bin.descriptors.create(2, 32, CV_8U);
  bin.keypoints.resize(2);
  EXPECT_THROW(MatchMutualNearestNeighbour(a, bin, {}), Error);
}

// The blocked, vectorised GEMM path against a plain double loop over every pair, on sizes that
// cross the 256-row block and the vector widths, with duplicated descriptors (exact ties: the
// lower index must win, as in the scan it replaces).
TEST(Matcher, GemmAgreesWithBruteForceAcrossBlocksAndTies) {
  std::mt19937 rng(3);
  std::uniform_int_distribution<int> q(0, 7);  // coarse values: many exact distance ties
  for (const auto& [n0, n1] : {std::pair{800, 530}, std::pair{257, 17}, std::pair{5, 300}}) {
    LocalFeatures a, b;
    a.type = b.type = "test";
    a.descriptors.create(n0, 8, CV_32F);
    b.descriptors.create(n1, 8, CV_32F);
    for (auto* f : {&a, &b}) {
      for (int i = 0; i < f->descriptors.rows; ++i) {
        for (int j = 0; j < 8; ++j) f->descriptors.at<float>(i, j) = static_cast<float>(q(rng));
        f->keypoints.emplace_back(float(i), 0.f);
        f->scores.push_back(1.f);
      }
    }
    b.descriptors.row(3).copyTo(b.descriptors.row(n1 - 1));  // a duplicated database row
    MatcherOptions o;  // ratio 0.8; distances are small integers, exact in float and double
    o.threads = 1;
    const auto got = MatchMutualNearestNeighbour(a, b, o);
    // Reference: squared distances, first minimum wins, second nearest among the others.
    auto d = [&](int i, int j) {
      double s = 0;
      for (int k = 0; k < 8; ++k) {
        const double x = a.descriptors.at<float>(i, k) - b.descriptors.at<float>(j, k);
        s += x * x;
      }
      return s;
    };
    std::vector<int> back(n1);
    for (int j = 0; j < n1; ++j) {
      int best = 0;
      for (int i = 1; i < n0; ++i)
        if (d(i, j) < d(best, j)) best = i;
      back[j] = best;
    }
    std::vector<std::pair<int, int>> want;
    for (int i = 0; i < n0; ++i) {
      int j1 = 0;
      for (int j = 1; j < n1; ++j)
        if (d(i, j) < d(i, j1)) j1 = j;
      double second = std::numeric_limits<double>::infinity();
      for (int j = 0; j < n1; ++j)
        if (j != j1) second = std::min(second, d(i, j));
      const float r2 = static_cast<float>(o.ratio * o.ratio);  // rounded as the matcher does
      if (n1 > 1 && !(static_cast<float>(d(i, j1)) < r2 * static_cast<float>(second))) continue;
      if (back[j1] != i) continue;
      want.emplace_back(i, j1);
    }
    std::vector<std::pair<int, int>> have;
    for (const auto& m : got) have.emplace_back(m.i0, m.i1);
    EXPECT_EQ(have, want) << n0 << "x" << n1;
    for (int threads : {2, 3}) {  // row blocks split over threads: the same matches
      o.threads = threads;
      std::vector<std::pair<int, int>> par;
      for (const auto& m : MatchMutualNearestNeighbour(a, b, o)) par.emplace_back(m.i0, m.i1);
      EXPECT_EQ(par, want) << n0 << "x" << n1 << " threads " << threads;
    }
    // Called from inside an active parallel region OpenMP gives it one thread: still every row.
    o.threads = 4;
    std::vector<std::vector<std::pair<int, int>>> nested(2);
#pragma omp parallel num_threads(2)
    {
#pragma omp for
      for (int t = 0; t < 2; ++t)
        for (const auto& m : MatchMutualNearestNeighbour(a, b, o))
          nested[t].emplace_back(m.i0, m.i1);
    }
    EXPECT_EQ(nested[0], want) << n0 << "x" << n1 << " nested";
    EXPECT_EQ(nested[1], want) << n0 << "x" << n1 << " nested";
    EXPECT_FALSE(want.empty()) << n0 << "x" << n1;
  }
}

TEST(Matcher, FactoryRejectsUnknown) {
  MatcherOptions o;
  o.type = "superglue";
  EXPECT_THROW(CreateMatcher(o), OptionError);
  o.type = "mnn";
  o.ratio = 1.5;
  EXPECT_THROW(CreateMatcher(o), OptionError);
}

// ---- options <-> JSON -------------------------------------------------------------------------

MatcherOptions NonDefaultMatcher() {
  MatcherOptions o;
  o.type = "lighterglue";
  o.ratio = 0.65;
  o.mutual = false;
  o.backend = "flann";
  o.model_dir = "/data/models";
  o.threads = 3;
  return o;
}

TEST(MatcherJson, RoundTripsEveryField) {
  const MatcherOptions o = NonDefaultMatcher();
  const MatcherOptions d;
  EXPECT_NE(o.type, d.type);
  EXPECT_NE(o.ratio, d.ratio);
  EXPECT_NE(o.mutual, d.mutual);
  EXPECT_NE(o.backend, d.backend);
  EXPECT_NE(o.model_dir, d.model_dir);
  EXPECT_NE(o.threads, d.threads);
  const nlohmann::json j = o.ToJson();
  for (const nlohmann::json& in : {j, nlohmann::json::parse(j.dump())}) {
    const MatcherOptions r = MatcherOptions::FromJson(in);
    EXPECT_EQ(r, o);
    EXPECT_EQ(r.Tag(), o.Tag());
  }
}

TEST(MatcherJson, MissingKeysKeepDefaultsUnknownIgnored) {
  EXPECT_EQ(MatcherOptions::FromJson(nlohmann::json::object()), MatcherOptions{});
  // The four keys of older artefacts.
  MatcherOptions want;
  want.ratio = 0.9;
  want.backend = "flann";
  EXPECT_EQ(
      MatcherOptions::FromJson(
          {{"type", "mnn"}, {"ratio", 0.9}, {"mutual", true}, {"backend", "flann"}, {"x", 1}}),
      want);
}

TEST(MatcherJson, WrongTypesNameTheField) {
  ExpectJsonError(
      [] {
        MatcherOptions::FromJson({{"type", nullptr}});
      },
      {"matcher.type", "expected a string, got null"});
  ExpectJsonError(
      [] {
        MatcherOptions::FromJson({{"ratio", "0.8"}});
      },
      {"matcher.ratio", "expected a number"});
  ExpectJsonError(
      [] {
        MatcherOptions::FromJson({{"mutual", "yes"}});
      },
      {"matcher.mutual", "expected a boolean"});
  ExpectJsonError(
      [] {
        MatcherOptions::FromJson({{"backend", 1}});
      },
      {"matcher.backend", "expected a string"});
  ExpectJsonError(
      [] {
        MatcherOptions::FromJson({{"model_dir", false}});
      },
      {"matcher.model_dir", "expected a string"});
  ExpectJsonError(
      [] {
        MatcherOptions::FromJson({{"threads", 2.5}});
      },
      {"matcher.threads", "expected an integer"});
  ExpectOptionError(
      [] {
        MatcherOptions::FromJson({{"backend", "brute"}});
      },
      "matcher.backend must be gemm or flann");
}

TEST(MatcherJson, ClassicalMatcherTagIsTheOptionsTag) {
  const MatcherOptions o;
  const auto m = CreateMatcher(o);
  EXPECT_EQ(m->ModelId(), "");
  EXPECT_EQ(MatcherTag(*m, o), o.Tag());
}

}  // namespace
}  // namespace underloc
