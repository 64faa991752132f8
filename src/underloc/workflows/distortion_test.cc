// A survey taken through a distorting lens relocalises and registers as well as one taken with an
// ideal pinhole camera, because database and query images are undistorted with their own
// sequence's calibration; without the calibration the homographies are measurably worse.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>

#include "underloc/datasets/open_dataset.h"
#include "underloc/geometry/homography.h"
#include "underloc/pipeline/query.h"
#include "underloc/simulate/truth.h"
#include "underloc/workflows/demo.h"

namespace underloc {
namespace {
namespace fs = std::filesystem;

const std::vector<double> kLens = {-0.12, 0.03, 0.002, -0.001, 0.0};

workflows::DemoOptions Small(const std::string& name) {
  workflows::DemoOptions o;
  o.out = fs::path(UNDERLOC_TEST_TMP) / "workflows" / name;
  o.seed = 2;
  o.size_m = 4;
  o.images_per_visit = 16;
  o.change_pairs = 0;
  o.pairs_to_draw = 0;
  o.quiet = true;
  return o;
}

double Median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 1e9 : v[v.size() / 2];
}

TEST(LensDistortion, DistortedSurveyMatchesUndistortedOne) {
  const auto ideal = workflows::RunDemo(Small("lens_ideal"));
  auto dopt = Small("lens_distorted");
  dopt.lens_distortion = kLens;
  const auto distorted = workflows::RunDemo(dopt);
  const double r_ideal = ideal["recall_rerank"]["R@1"], r_dist = distorted["recall_rerank"]["R@1"];
  const double e_ideal = ideal["corner_error_px"]["median"];
  const double e_dist = distorted["corner_error_px"]["median"];
  // Within noise: at most one of 16 queries apart, corner errors a fraction of a pixel apart.
  EXPECT_GE(r_dist, r_ideal - 1.0 / 16 - 1e-9) << distorted.dump();
  EXPECT_LT(e_dist, e_ideal + 0.25) << distorted.dump();
  EXPECT_LT(e_dist, 1.0);

  // Negative control: the same distorted images used as they are (no calibration).
  const fs::path survey = dopt.out / "survey";
  const auto truth = simulate::LoadSurveyTruth(survey);
  const auto db = datasets::OpenDataset(survey / "visit_1");
  const auto q = datasets::OpenDataset(survey / "visit_2");
  ASSERT_TRUE(db.calibration && db.calibration->HasDistortion());
  auto items = [](const datasets::Sequence& s) {
    std::vector<ImageItem> v;
    for (const auto& im : s.images) v.push_back({im.name, im.path});
    return v;
  };
  IndexOptions io;
  io.quiet = true;
  const fs::path idx = dopt.out / "raw_index";
  fs::remove_all(idx);
  BuildIndex(items(db), idx, io);
  const Index index = Index::Open(idx);
  QueryOptions qo;
  qo.quiet = true;
  const auto run = RunQueries(index, items(q), qo);
  std::vector<double> raw;
  for (std::size_t i = 0; i < run.results.size(); ++i) {
    const auto& r = run.results[i];
    if (!r.accepted()) continue;
    const auto& b = r.candidates[r.best];
    const cv::Matx33d Ht =
        simulate::TrueHomography(truth, q.images[i].path.string(), index.path(b.db));
    raw.push_back(
        MeanCornerError(b.registration.H, Ht, truth.image_size.width, truth.image_size.height));
  }
  std::printf(
      "R@1 ideal %.3f distorted %.3f; median corner error ideal %.3f, distorted %.3f, "
      "distorted without calibration %.3f px\n",
      r_ideal, r_dist, e_ideal, e_dist, Median(raw));
  EXPECT_GT(Median(raw), e_dist + 0.5) << "without undistortion the median corner error is "
                                       << Median(raw) << " px, with it " << e_dist << " px";
}

}  // namespace
}  // namespace underloc
