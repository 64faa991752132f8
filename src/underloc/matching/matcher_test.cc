#include "underloc/matching/matcher.h"

#include <gtest/gtest.h>

#include "underloc/core/error.h"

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

TEST(Matcher, FactoryRejectsUnknown) {
  MatcherOptions o;
  o.type = "superglue";
  EXPECT_THROW(CreateMatcher(o), OptionError);
  o.type = "mnn";
  o.ratio = 1.5;
  EXPECT_THROW(CreateMatcher(o), OptionError);
}

}  // namespace
}  // namespace underloc
