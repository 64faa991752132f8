#include "underloc/geometry/photometric.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <opencv2/imgproc.hpp>
#include <opencv2/video/tracking.hpp>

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
// The second view of MakePair: a similarity with a little perspective.
cv::Matx33d SecondView() {
  cv::Matx33d V2 = Similarity(-150, -40, 12, 0.9);
  V2(2, 0) = 1e-4;
  return V2;
}
// The first view sees plane pixels (250, 200) onwards.
Pair MakePair(const cv::Mat& plane = RandomSeafloor(7, 1200, 900)) {
  const cv::Matx33d V1 = Similarity(-250, -200, 0, 1), V2 = SecondView();
  Pair p{Gray(RenderView(plane, V1)), Gray(RenderView(plane, V2)), V2 * V1.inv()};
  p.truth *= 1.0 / p.truth(2, 2);
  return p;
}

// The pair of MakePair, with a patch of the second view covering about two fifths of the overlap
// showing other seafloor (a colony grown over sand, one gone), and a start near the truth.
struct ChangedPair {
  cv::Mat first, second;
  cv::Matx33d truth, start;
};
ChangedPair MakeChangedPair() {
  const Pair base = MakePair();
  ChangedPair p{base.first, base.second.clone(), base.truth,
                Similarity(1.0, -0.8, 0.1, 1.002) * base.truth};
  const cv::Mat moved = Gray(RenderView(RandomSeafloor(8, 1200, 900), SecondView()));
  const cv::Rect changed(100, 250, 250, 200);
  moved(changed).copyTo(p.second(changed));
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
  EXPECT_TRUE(d.converged);
  EXPECT_GE(d.iterations, 2);
  EXPECT_LT(d.iterations, EccOptions{}.iterations);
  // Stopped at the iteration limit while still moving: reported as not converged.
  EccOptions one = exact;
  one.iterations = 1;
  const EccResult o = RefineHomographyEcc(p.first, p.second, start, one);
  ASSERT_TRUE(o.success) << o.failure;
  EXPECT_EQ(o.iterations, 1);
  EXPECT_FALSE(o.converged);
}

// RefineHomographyEcc runs cv::findTransformECC's algorithm in its own code. At one level without
// the high-pass both take the same steps; they differ only in how they sample the input (exact
// bilinear here, OpenCV's warpPerspective to 1/32 px) and in OpenCV's float accumulation. OpenCV
// is given the valid region ours uses: the input less a 2-px border.
TEST(Photometric, EccTakesTheStepsOfOpenCvsFindTransformEcc) {
  const Pair p = MakePair();
  const cv::Matx33d start = Similarity(1.5, -1.0, 0.2, 1.003) * p.truth;
  cv::Mat input_mask(p.second.size(), CV_8U, cv::Scalar(0));
  input_mask(cv::Rect(2, 2, p.second.cols - 4, p.second.rows - 4)).setTo(255);
  for (const int iterations : {1, 2, 5}) {
    SCOPED_TRACE(iterations);
    EccOptions o;
    o.levels = 1;
    o.highpass_sigma = 0;
    o.iterations = iterations;
    o.epsilon = 0;     // every iteration runs, in both
    o.robust = false;  // OpenCV has no second pass
    const EccResult ours = RefineHomographyEcc(p.first, p.second, start, o);
    ASSERT_TRUE(ours.success) << ours.failure;
    cv::Mat W(start);
    W.convertTo(W, CV_32F);
    cv::findTransformECC(p.first, p.second, W, cv::MOTION_HOMOGRAPHY,
                         {cv::TermCriteria::COUNT, iterations, 0}, input_mask, 5);
    cv::Matx33d opencv;
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) opencv(r, c) = W.at<float>(r, c);
    const double step = MeanCornerError(ours.H, start, 640, 480);
    const double apart = MeanCornerError(ours.H, opencv, 640, 480);
    // The figures docs/benchmarks.md quotes.
    std::printf("ECC vs OpenCV, %d iterations: corners moved %.4f px, results %.5f px apart\n",
                iterations, step, apart);
    EXPECT_GT(step, 0.5);  // the iterations moved the corners
    EXPECT_LT(apart, 0.01 * step) << "ours moved " << step << " px, OpenCV's result is " << apart
                                  << " px from ours";
  }
}

// Seafloor that changed between the views (MakeChangedPair): its strong, uncorrelated gradients
// pull the least-squares optimum away from the truth; the robust pass leaves out the pixels whose
// neighbourhood no longer correlates and lands on the truth of the rest.
TEST(Photometric, RobustPassLeavesOutChangedSeafloor) {
  const ChangedPair c = MakeChangedPair();
  EccOptions one_pass;
  one_pass.robust = false;
  const EccResult plain = RefineHomographyEcc(c.first, c.second, c.start, one_pass);
  ASSERT_TRUE(plain.success) << plain.failure;
  const EccResult robust = RefineHomographyEcc(c.first, c.second, c.start);  // the defaults
  ASSERT_TRUE(robust.success) << robust.failure;
  const double e_plain = MeanCornerError(plain.H, c.truth, 640, 480);
  const double e_robust = MeanCornerError(robust.H, c.truth, 640, 480);
  std::printf("changed patch: plain ECC %.4f px, robust %.4f px (left out %.3f of the overlap)\n",
              e_plain, e_robust, robust.robust_excluded);
  EXPECT_GT(e_plain, 0.5);
  EXPECT_LT(e_robust, 0.1);
  EXPECT_GT(robust.robust_excluded, 0.25);
  EXPECT_TRUE(robust.converged);
  EXPECT_TRUE(robust.robust_kept);
  EXPECT_GT(robust.ncc_after, robust.ncc_before);
  EXPECT_EQ(plain.robust_excluded, 0.0);
  // Nothing changed: the robust pass leaves out little and ends where one pass does.
  const Pair p = MakePair();
  const cv::Matx33d s2 = Similarity(1.0, -0.8, 0.1, 1.002) * p.truth;
  const EccResult one = RefineHomographyEcc(p.first, p.second, s2, one_pass);
  const EccResult two = RefineHomographyEcc(p.first, p.second, s2);
  ASSERT_TRUE(one.success && two.success);
  std::printf("unchanged: left out %.3f, %.4f px from one pass\n", two.robust_excluded,
              MeanCornerError(two.H, one.H, 640, 480));
  EXPECT_TRUE(two.robust_kept);
  EXPECT_GT(two.robust_excluded, 0.0);
  EXPECT_LT(two.robust_excluded, 0.3);
  EXPECT_LT(MeanCornerError(two.H, one.H, 640, 480), 0.02);
}

// When the second pass would keep less than a quarter of the overlap, or does not converge, its
// result is discarded: the result is one pass's, exactly.
TEST(Photometric, RobustPassIsDiscardedWhenItKeepsTooLittleOrDoesNotConverge) {
  EccOptions one_pass;
  one_pass.robust = false;
  {
    // Flat sand but for a textured patch of a tenth of the first view: the flat pixels have no
    // correlation to keep (local NCC 0), so the second pass would keep less than a quarter.
    const cv::Mat plane = RandomSeafloor(7, 1200, 900);
    const auto flat_but = [&](const cv::Rect& textured) {  // plane pixels
      cv::Mat flat(plane.size(), plane.type(), cv::Scalar::all(128));
      plane(textured).copyTo(flat(textured));
      return MakePair(flat);
    };
    const Pair few_pair = flat_but({450, 350, 200, 150});
    const cv::Matx33d start = Similarity(1.0, -0.8, 0.1, 1.002) * few_pair.truth;
    const EccResult plain = RefineHomographyEcc(few_pair.first, few_pair.second, start, one_pass);
    const EccResult few = RefineHomographyEcc(few_pair.first, few_pair.second, start);
    ASSERT_TRUE(plain.success && few.success) << plain.failure << few.failure;
    EXPECT_TRUE(plain.converged);
    EXPECT_FALSE(few.robust_kept);
    EXPECT_EQ(few.robust_excluded, 0.0);
    EXPECT_EQ(few.H, plain.H);
    EXPECT_EQ(few.iterations, plain.iterations);
    EXPECT_EQ(few.ncc_before, plain.ncc_before);
    EXPECT_EQ(few.ncc_after, plain.ncc_after);
    // A textured patch twice as wide (four times the area) keeps well over a quarter: the second
    // pass runs and is kept.
    const Pair wide_pair = flat_but({450, 350, 400, 300});
    const EccResult kept = RefineHomographyEcc(wide_pair.first, wide_pair.second, start);
    ASSERT_TRUE(kept.success) << kept.failure;
    EXPECT_TRUE(kept.robust_kept);
    EXPECT_LT(kept.robust_excluded, 0.75);
    std::printf("flat sand: textured 200 x 150 kept %d; 400 x 300 kept %d, left out %.3f\n",
                few.robust_kept, kept.robust_kept, kept.robust_excluded);
  }
  // Two iterations a pass and a stopping threshold no step meets: neither pass converges.
  const ChangedPair p = MakeChangedPair();
  EccOptions short_one = one_pass, short_two;
  short_one.iterations = short_two.iterations = 2;
  short_one.epsilon = short_two.epsilon = 0;
  const EccResult a = RefineHomographyEcc(p.first, p.second, p.start, short_one);
  const EccResult b = RefineHomographyEcc(p.first, p.second, p.start, short_two);
  ASSERT_TRUE(a.success && b.success) << a.failure << b.failure;
  EXPECT_FALSE(b.converged);
  EXPECT_FALSE(b.robust_kept);
  EXPECT_EQ(b.H, a.H);
  EXPECT_EQ(b.iterations, 2);
}

// With a pyramid the second pass runs at the finest level, after the coarse levels.
TEST(Photometric, RobustPassWorksAfterCoarseLevels) {
  const ChangedPair p = MakeChangedPair();
  EccOptions three;
  three.levels = 3;
  EccOptions three_one_pass = three;
  three_one_pass.robust = false;
  const EccResult plain = RefineHomographyEcc(p.first, p.second, p.start, three_one_pass);
  const EccResult robust = RefineHomographyEcc(p.first, p.second, p.start, three);
  ASSERT_TRUE(plain.success && robust.success) << plain.failure << robust.failure;
  const double e_plain = MeanCornerError(plain.H, p.truth, 640, 480);
  const double e_robust = MeanCornerError(robust.H, p.truth, 640, 480);
  std::printf("changed patch, 3 levels: plain ECC %.4f px, robust %.4f px\n", e_plain, e_robust);
  EXPECT_TRUE(robust.robust_kept);
  EXPECT_LT(e_robust, 0.1);
  EXPECT_LT(e_robust, e_plain);
}

// Light that falls off across the view, differently in each (a lamp's cone centred in one, a
// gradient across the other, as lamps and attenuation with range make it): one global gain
// cannot follow it, and the brighter regions of each pull the least-squares optimum towards
// their own frame. Divided by the local RMS, every textured region weighs alike.
TEST(Photometric, LocalContrastFollowsLightThatFallsOffAcrossTheView) {
  const Pair p = MakePair();
  const auto lit = [](const cv::Mat& grey, auto gain) {
    cv::Mat out(grey.size(), CV_8U);
    for (int y = 0; y < grey.rows; ++y)
      for (int x = 0; x < grey.cols; ++x)
        out.at<std::uint8_t>(y, x) = cv::saturate_cast<std::uint8_t>(
            gain(static_cast<double>(x) / grey.cols, static_cast<double>(y) / grey.rows) *
            grey.at<std::uint8_t>(y, x));
    return out;
  };
  const cv::Mat first = lit(p.first, [](double u, double v) {
    return 0.3 + 0.9 * std::exp(-((u - 0.3) * (u - 0.3) + (v - 0.4) * (v - 0.4)) / 0.05);
  });
  const cv::Mat second = lit(p.second, [](double u, double v) { return 0.3 + 0.9 * u * v; });
  const cv::Matx33d start = Similarity(1.0, -0.8, 0.1, 1.002) * p.truth;
  EccOptions global_gain;
  global_gain.contrast_sigma_px = 0;
  const EccResult plain = RefineHomographyEcc(first, second, start, global_gain);
  const EccResult local = RefineHomographyEcc(first, second, start);  // the defaults
  ASSERT_TRUE(plain.success && local.success) << plain.failure << local.failure;
  const double e_plain = MeanCornerError(plain.H, p.truth, 640, 480);
  const double e_local = MeanCornerError(local.H, p.truth, 640, 480);
  std::printf("light falling off: global gain %.4f px, local contrast %.4f px\n", e_plain, e_local);
  EXPECT_LT(e_local, 0.5 * e_plain);
  EXPECT_LT(e_local, 0.1);
  EXPECT_FALSE(local.diverged);
  // Evenly lit views: the normalisation loses nothing against one global gain.
  const EccResult even = RefineHomographyEcc(p.first, p.second, start);
  const EccResult even_global = RefineHomographyEcc(p.first, p.second, start, global_gain);
  ASSERT_TRUE(even.success && even_global.success) << even.failure << even_global.failure;
  const double e_even = MeanCornerError(even.H, p.truth, 640, 480);
  const double e_even_global = MeanCornerError(even_global.H, p.truth, 640, 480);
  std::printf("evenly lit: global gain %.4f px, local contrast %.4f px\n", e_even_global, e_even);
  EXPECT_LT(e_even, e_even_global + 0.01);
  EXPECT_LT(e_even, 0.05);
}

TEST(Photometric, OptionsOutOfRangeAreRefusedByName) {
  const Pair p = MakePair();
  EccOptions o;
  EXPECT_EQ(o.Problem(), "");
  o.robust_ncc_ratio = 1;
  EXPECT_NE(o.Problem().find("robust_ncc_ratio"), std::string::npos);
  const EccResult r = RefineHomographyEcc(p.first, p.second, p.truth, o);
  EXPECT_FALSE(r.success);
  EXPECT_NE(r.failure.find("robust_ncc_ratio"), std::string::npos) << r.failure;
  o = {};
  o.levels = 0;
  EXPECT_NE(o.Problem().find("levels"), std::string::npos);
  o = {};
  o.epsilon = -1;
  EXPECT_NE(o.Problem().find("epsilon"), std::string::npos);
  o = {};
  o.contrast_sigma_px = -1;
  EXPECT_NE(o.Problem().find("contrast_sigma_px"), std::string::npos);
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
