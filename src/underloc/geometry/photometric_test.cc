#include "underloc/geometry/photometric.h"

#include <gtest/gtest.h>

#include <opencv2/imgproc.hpp>

#include "underloc/geometry/homography.h"
#include "underloc/pipeline/synthetic_views.h"

namespace underloc {
namespace {

using testing::RandomSeafloor;
using testing::RenderView;
using testing::Similarity;

cv::Mat Gray(const cv::Mat& bgr) {
  cv::Mat g;
  cv::cvtColor(bgr, g, cv::COLOR_BGR2GRAY);
  return g;
}

// Two views of one random plane: V1, V2 map plane -> view; the truth first -> second is V2 V1^-1.
struct Pair {
  cv::Mat first, second;
  cv::Matx33d truth;
};
Pair MakePair() {
  const cv::Mat plane = RandomSeafloor(7, 1200, 900);
  const cv::Matx33d V1 = Similarity(-250, -200, 0, 1);
  cv::Matx33d V2 = Similarity(-150, -40, 12, 0.9);
  V2(2, 0) = 1e-4;  // a little perspective
  Pair p{Gray(RenderView(plane, V1)), Gray(RenderView(plane, V2)), V2 * V1.inv()};
  p.truth *= 1.0 / p.truth(2, 2);
  return p;
}

TEST(Photometric, EccRecoversTheTruthFromAPerturbedStart) {
  const Pair p = MakePair();
  const cv::Matx33d start = Similarity(1.5, -1.0, 0.2, 1.003) * p.truth;
  const double before = MeanCornerError(start, p.truth, 640, 480);
  ASSERT_GT(before, 1.0);
  EccOptions exact;  // the views differ by geometry alone: no high-pass needed
  exact.levels = 3;
  exact.highpass_sigma = 0;
  const EccResult r = RefineHomographyEcc(p.first, p.second, start, exact);
  ASSERT_TRUE(r.success) << r.failure;
  EXPECT_LT(MeanCornerError(r.H, p.truth, 640, 480), 0.05);
  EXPECT_GT(r.ncc_after, r.ncc_before);
  EXPECT_GT(r.ncc_after, 0.95);
  // The defaults (one level, high-passed) from the same start.
  const EccResult d = RefineHomographyEcc(p.first, p.second, start);
  ASSERT_TRUE(d.success) << d.failure;
  EXPECT_LT(MeanCornerError(d.H, p.truth, 640, 480), 0.15);
}

TEST(Photometric, NccIsHighestAtTheTruth) {
  const Pair p = MakePair();
  const double at_truth = OverlapNcc(p.first, p.second, p.truth);
  EXPECT_GT(at_truth, 0.95);
  EXPECT_LT(OverlapNcc(p.first, p.second, Similarity(2, 0, 0, 1) * p.truth), at_truth);
  // No overlap at all: 0.
  EXPECT_EQ(OverlapNcc(p.first, p.second, Similarity(5000, 0, 0, 1)), 0.0);
}

TEST(Photometric, ScaleHomographyFollowsThePixelCentreConvention) {
  const cv::Matx33d H = Similarity(10, -4, 7, 1.1);
  // Both images halved: a point u maps to (u + 0.5) / 2 - 0.5 in each.
  const cv::Matx33d Hs = ScaleHomography(H, 0.5, 0.5, 0.5, 0.5);
  const cv::Point2d u(100, 50);
  const cv::Point2d v = ApplyHomography(H, u);
  const cv::Point2d us((u.x + 0.5) / 2 - 0.5, (u.y + 0.5) / 2 - 0.5);
  const cv::Point2d vs = ApplyHomography(Hs, us);
  EXPECT_NEAR(vs.x, (v.x + 0.5) / 2 - 0.5, 1e-9);
  EXPECT_NEAR(vs.y, (v.y + 0.5) / 2 - 0.5, 1e-9);
  const cv::Matx33d back = ScaleHomography(Hs, 2, 2, 2, 2);
  EXPECT_LT(MeanCornerError(back, H, 640, 480), 1e-9);
}

TEST(Photometric, RefusesBadInput) {
  const Pair p = MakePair();
  EXPECT_FALSE(RefineHomographyEcc(cv::Mat(), p.second, p.truth).success);
  // Far outside the second image: no overlap.
  const EccResult r = RefineHomographyEcc(p.first, p.second, Similarity(5000, 0, 0, 1));
  EXPECT_FALSE(r.success);
  EXPECT_FALSE(r.failure.empty());
}

}  // namespace
}  // namespace underloc
