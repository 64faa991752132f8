// The named benchmark protocols hold exactly the settings docs/benchmark.md lists.
#include <gtest/gtest.h>

#include "underloc/core/error.h"
#include "underloc/workflows/bench.h"

namespace underloc::workflows {
namespace {

TEST(BenchProtocol, PresetsHoldTheDocumentedSettings) {
  for (const auto& name : BenchProtocolNames()) {
    const BenchOptions o = BenchProtocol(name);
    EXPECT_EQ(o.protocol, name);
    EXPECT_NO_THROW(o.Check()) << name;
  }
  const BenchOptions ours = BenchProtocol("underloc");
  EXPECT_EQ(ours.recall_denominator, "all");
  EXPECT_EQ(ours.query.rerank_score, "inliers");
  EXPECT_EQ(ours.query.registration.reprojection_average, "rmse");
  EXPECT_EQ(ours.trials, 1000);

  const BenchOptions code = BenchProtocol("underloc-code");
  EXPECT_EQ(code.ks, (std::vector<int>{1, 5, 10, 20, 50, 75, 100}));
  EXPECT_EQ(code.recall_denominator, "with_positive");
  EXPECT_EQ(code.distance, "haversine");
  EXPECT_EQ(code.similarity, "inverse_squared_l2");
  EXPECT_EQ(code.pr_thresholds, "linspace");
  EXPECT_EQ(code.pr_num_thresholds, 100);
  EXPECT_EQ(code.pr_area, "trapezoid");
  EXPECT_EQ(code.top1, "argmax");
  EXPECT_EQ(code.trials, 10);
  EXPECT_EQ(code.query.top_k, 10);
  EXPECT_EQ(code.query.rerank_score, "matches");
  EXPECT_EQ(code.query.rerank_keypoints, 0);
  EXPECT_EQ(code.index.features.max_keypoints, 2048);
  EXPECT_EQ(code.index.preprocess.resize, "area");
  const auto& r = code.query.registration;
  EXPECT_EQ(r.homography.method, "ransac");
  EXPECT_DOUBLE_EQ(r.homography.threshold_px, 5.0);
  EXPECT_EQ(r.min_matches, 10);
  EXPECT_EQ(r.reprojection_over, "matches");
  EXPECT_EQ(r.reprojection_average, "mean");
  EXPECT_DOUBLE_EQ(r.min_inlier_ratio, 0.0);
  EXPECT_DOUBLE_EQ(r.max_reprojection_error_px, 10.0);
  EXPECT_DOUBLE_EQ(BenchProtocolRadius("underloc-code"), 0.0);

  const BenchOptions paper = BenchProtocol("underloc-paper");
  EXPECT_EQ(paper.query.rerank_score, "inliers");
  EXPECT_EQ(paper.query.registration.reprojection_over, "matches");
  EXPECT_EQ(paper.query.registration.reprojection_average, "rmse");
  EXPECT_EQ(paper.recall_denominator, "all");

  const BenchOptions vpr = BenchProtocol("vpr-eval");
  EXPECT_DOUBLE_EQ(vpr.radius_m, 25.0);
  EXPECT_DOUBLE_EQ(BenchProtocolRadius("vpr-eval"), 25.0);
  EXPECT_EQ(vpr.ks, (std::vector<int>{1, 5, 10, 20}));
  EXPECT_EQ(vpr.recall_denominator, "all");

  EXPECT_THROW(BenchProtocol("netvlad-2016"), OptionError);
}

}  // namespace
}  // namespace underloc::workflows
