// Navigation-normalised views: the north-up convention checked against the simulator's exact
// geometry, the view canvas, keypoints mapped back to working pixels, and an index + query that
// use them with every output still in original pixels.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <map>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <random>

#include "underloc/datasets/open_dataset.h"
#include "underloc/features/features.h"
#include "underloc/geometry/homography.h"
#include "underloc/io/image.h"
#include "underloc/pipeline/index.h"
#include "underloc/pipeline/query.h"
#include "underloc/simulate/simulator.h"
#include "underloc/simulate/truth.h"

namespace underloc {
namespace {
namespace fs = std::filesystem;

constexpr double kDeg = CV_PI / 180;

cv::Point2d Apply(const cv::Matx33d& m, cv::Point2d p) {
  const cv::Vec3d v = m * cv::Vec3d(p.x, p.y, 1);
  return {v[0] / v[2], v[1] / v[2]};
}

// Rotation angle (degrees, clockwise on screen) and scale of a homography near point p (its
// Jacobian there; at p = anything for a similarity).
cv::Matx22d Jacobian(const cv::Matx33d& h, cv::Point2d p) {
  const cv::Point2d dx = Apply(h, p + cv::Point2d(0.5, 0)) - Apply(h, p - cv::Point2d(0.5, 0));
  const cv::Point2d dy = Apply(h, p + cv::Point2d(0, 0.5)) - Apply(h, p - cv::Point2d(0, 0.5));
  return {dx.x, dy.x, dx.y, dy.y};
}
double AngleDeg(const cv::Matx33d& h, cv::Point2d p = {}) {
  const cv::Matx22d j = Jacobian(h, p);
  return std::atan2(j(1, 0) - j(0, 1), j(0, 0) + j(1, 1)) / kDeg;
}
double Scale(const cv::Matx33d& h, cv::Point2d p = {}) {
  return std::sqrt(std::abs(cv::determinant(Jacobian(h, p))));
}

TEST(NorthUpRotation, TurnsContentClockwiseByTheHeading) {
  // A heading of 90 degrees (image up points east): what is above the centre goes right of it.
  const cv::Matx33d m = NorthUpRotation({5, 3}, 90 * kDeg, 1.0);
  const cv::Point2d c = Apply(m, {2, 1}), up = Apply(m, {2, 0});
  EXPECT_NEAR(c.x, 0, 1e-12);
  EXPECT_NEAR(c.y, 0, 1e-12);
  EXPECT_NEAR(up.x, 1, 1e-12);
  EXPECT_NEAR(up.y, 0, 1e-12);
  // Scale 2 doubles distances from the centre.
  const cv::Point2d left = Apply(NorthUpRotation({5, 3}, 0, 2.0), {0, 1});
  EXPECT_NEAR(left.x, -4, 1e-12);
  EXPECT_NEAR(left.y, 0, 1e-12);
}

cv::Mat Texture(cv::Size size, uint64_t seed) {
  cv::Mat noise(size.height / 8 + 1, size.width / 8 + 1, CV_8UC3);
  std::mt19937_64 rng(seed);
  for (int y = 0; y < noise.rows; ++y)
    for (int x = 0; x < noise.cols; ++x)
      noise.at<cv::Vec3b>(y, x) =
          cv::Vec3b(static_cast<uchar>(rng() % 256), static_cast<uchar>(rng() % 256),
                    static_cast<uchar>(rng() % 256));
  cv::Mat img;
  cv::resize(noise, img, size, 0, 0, cv::INTER_CUBIC);
  return img;
}

TEST(PreprocessView, QuarterTurnCanvasHoldsTheWholeImageExactly) {
  const cv::Mat bgr = Texture({64, 48}, 1);
  PreprocessOptions o;
  o.normalize = "nav";
  o.normalize_altitude_m = -1;
  const PreparedImage p = Preprocess(bgr, o, ImageNav{90 * kDeg, 2.0});
  ASSERT_TRUE(p.rotated);
  EXPECT_FALSE(p.rescaled);
  EXPECT_TRUE(p.upright);
  EXPECT_EQ(p.gray.size(), cv::Size(48, 64));
  EXPECT_EQ(p.frame.work_width, 64);  // the frame still describes the working image
  // A quarter turn moves pixel centres onto pixel centres: every working pixel is in the view.
  const cv::Mat g = Preprocess(bgr, PreprocessOptions{}).gray;
  for (int y = 0; y < 48; ++y)
    for (int x = 0; x < 64; ++x) {
      const cv::Point2d v = Apply(p.view_from_working, {double(x), double(y)});
      const int vx = static_cast<int>(std::lround(v.x)), vy = static_cast<int>(std::lround(v.y));
      ASSERT_NEAR(v.x, vx, 1e-9);
      ASSERT_NEAR(v.y, vy, 1e-9);
      ASSERT_EQ(p.gray.at<uchar>(vy, vx), g.at<uchar>(y, x)) << x << "," << y;
    }
  // Detection stays 5 px inside the image, as SIFT does at a border.
  EXPECT_EQ(cv::countNonZero(p.mask), (64 - 10) * (48 - 10));
  // ViewOf a working image is the same view.
  const PreparedImage w = ViewOf(Preprocess(bgr, o), ImageNav{90 * kDeg, 2.0}, o);
  EXPECT_EQ(cv::norm(w.gray, p.gray, cv::NORM_INF), 0.0);
  EXPECT_EQ(cv::norm(w.mask, p.mask, cv::NORM_INF), 0.0);
  EXPECT_LT(cv::norm(w.view_from_working, p.view_from_working, cv::NORM_INF), 1e-12);
  // Without navigation, or with normalize none, the image is the working image.
  EXPECT_FALSE(Preprocess(bgr, o, std::nullopt).is_view());
  EXPECT_FALSE(Preprocess(bgr, PreprocessOptions{}, ImageNav{1.0, 2.0}).is_view());
}

TEST(PreprocessView, MountOffsetAddsToTheHeading) {
  const cv::Mat bgr = Texture({64, 48}, 4);
  PreprocessOptions o;
  o.normalize = "nav";
  o.normalize_altitude_m = -1;
  const PreparedImage a = Preprocess(bgr, o, ImageNav{30 * kDeg, {}});
  o.normalize_heading_offset_deg = 20;
  const PreparedImage b = Preprocess(bgr, o, ImageNav{10 * kDeg, {}});
  EXPECT_LT(cv::norm(a.view_from_working, b.view_from_working, cv::NORM_INF), 1e-9);
  EXPECT_EQ(cv::norm(a.gray, b.gray, cv::NORM_INF), 0.0);
  // The offset is part of what the index records.
  EXPECT_NE(o.Tag().find("mount20"), std::string::npos) << o.Tag();
  EXPECT_EQ(PreprocessOptions::FromJson(o.ToJson()), o);
}

TEST(PreprocessView, AltitudeRescalesWithinBounds) {
  const cv::Mat bgr = Texture({64, 48}, 2);
  PreprocessOptions o;
  o.normalize = "nav";
  o.normalize_altitude_m = 2.0;
  const PreparedImage p = Preprocess(bgr, o, ImageNav{std::nullopt, 3.0});
  EXPECT_FALSE(p.rotated);
  EXPECT_TRUE(p.rescaled);
  EXPECT_FALSE(p.upright);  // no heading: described rotation-invariantly
  EXPECT_NEAR(Scale(p.view_from_working), 1.5, 1e-12);
  EXPECT_EQ(p.gray.size(), cv::Size(96, 72));
  // An absurd altitude is bounded at a factor of 2.
  EXPECT_NEAR(Scale(Preprocess(bgr, o, ImageNav{0.0, 200.0}).view_from_working), 2.0, 1e-12);
}

TEST(ExtractFeatures, KeypointsOfARotatedViewLandOnTheWorkingImage) {
  const cv::Mat bgr = Texture({320, 240}, 3);
  PreprocessOptions o;
  o.normalize = "nav";
  o.normalize_altitude_m = -1;
  FeatureOptions fo;
  fo.max_keypoints = 400;
  auto ex = CreateFeatureExtractor(fo);
  const LocalFeatures plain = ExtractFeatures(*ex, Preprocess(bgr, PreprocessOptions{}));
  const LocalFeatures turned = ExtractFeatures(*ex, Preprocess(bgr, o, ImageNav{90 * kDeg, {}}));
  ASSERT_GT(plain.size(), 100);
  ASSERT_GT(turned.size(), 100);
  int near = 0;
  for (const auto& k : turned.keypoints) {
    ASSERT_GE(k.x, -0.5f);
    ASSERT_GE(k.y, -0.5f);
    ASSERT_LE(k.x, 319.5f);
    ASSERT_LE(k.y, 239.5f);
    double best = 1e9;
    for (const auto& q : plain.keypoints) best = std::min(best, cv::norm(k - q));
    near += best < 0.25;
  }
  // SIFT on a quarter-turned image finds mostly the same points (sampling aside).
  EXPECT_GT(near, turned.size() * 6 / 10) << near << " of " << turned.size();
}

struct Survey {
  fs::path dir;
  simulate::SurveyTruth truth;
  datasets::Sequence db, q;
};

Survey Simulated(const std::string& name, const simulate::SimulatorOptions& o) {
  Survey out;
  out.dir = fs::path(UNDERLOC_TEST_TMP) / "pipeline" / name;
  fs::remove_all(out.dir);
  simulate::Simulate(o, out.dir);
  out.truth = simulate::LoadSurveyTruth(out.dir);
  out.db = datasets::OpenDataset(out.dir / "visit_1");
  out.q = datasets::OpenDataset(out.dir / "visit_2");
  return out;
}

// A small `hard` survey: revisits fly at any heading (and another altitude), tilted.
const Survey& HardSurvey() {
  static const Survey s = [] {
    simulate::SimulatorOptions o = simulate::PresetOptions("hard");
    o.seed = 31;
    o.site.size_m = 5;
    o.site.images_per_visit = 16;
    return Simulated("normalize_survey", o);
  }();
  return s;
}

std::vector<ImageItem> Items(const datasets::Sequence& seq, const std::string& visit) {
  std::vector<ImageItem> items;
  for (const auto& im : seq.images) items.push_back({visit + "/" + im.name, im.path, im.Nav()});
  return items;
}

TEST(NavViews, SimulatedRevisitsAreNorthUpAndAtOneScale) {
  // Without tilt the true homography between two views is a similarity: exactly what heading
  // and altitude can undo.
  simulate::SimulatorOptions so = simulate::PresetOptions("hard");
  so.seed = 32;
  so.site.size_m = 5;
  so.site.images_per_visit = 10;
  so.survey.attitude_jitter_deg = 0;
  so.optics.enabled = false;
  const Survey s = Simulated("normalize_flat_survey", so);
  PreprocessOptions o;
  o.normalize = "nav";
  o.normalize_altitude_m = 2.0;
  const cv::Size size = s.truth.image_size;
  const cv::Mat blank(size, CV_8UC3, cv::Scalar::all(128));
  const cv::Point2d centre((size.width - 1) / 2.0, (size.height - 1) / 2.0);
  int pairs = 0, turned = 0;
  for (const auto& a : s.q.images) {
    ASSERT_TRUE(a.navigation && a.navigation->heading_rad && a.navigation->altitude_m)
        << a.name << " has no navigation in nav.csv";
    const auto& ta = s.truth.Image("visit_2/" + a.name);
    for (const auto& b : s.db.images) {
      // Pairs that see the same seafloor around a's centre (a's footprint is about 4 m wide).
      if (cv::norm(s.truth.Image("visit_1/" + b.name).position_m - ta.position_m) > 1.5) continue;
      const cv::Matx33d h =
          simulate::TrueHomography(s.truth, "visit_2/" + a.name, "visit_1/" + b.name);
      const cv::Matx33d na = Preprocess(blank, o, a.Nav()).view_from_working;
      const cv::Matx33d nb = Preprocess(blank, o, b.Nav()).view_from_working;
      const cv::Matx33d hv = nb * h * na.inv();
      // What is left is the compass noise (bias 1.5 and noise 2 degrees) and the altitude noise.
      const cv::Point2d c = Apply(na, centre);
      EXPECT_LT(std::abs(AngleDeg(hv, c)), 10) << a.name << " -> " << b.name;
      EXPECT_NEAR(Scale(hv, c), 1.0, 0.03) << a.name << " -> " << b.name;
      ++pairs;
      turned += std::abs(AngleDeg(h, centre)) > 30;
    }
  }
  EXPECT_GT(pairs, 10);
  EXPECT_GT(turned, pairs / 4);  // the revisit is flown at another heading
}

TEST(NavViews, ResolveTurnsAutoIntoNavWithTheMedianAltitude) {
  std::vector<ImageItem> items = {{"a", "a.jpg", ImageNav{0.1, 2.0}},
                                  {"b", "b.jpg", ImageNav{0.2, 3.0}},
                                  {"c", "c.jpg", ImageNav{std::nullopt, 2.5}},
                                  {"d", "d.jpg", std::nullopt}};
  PreprocessOptions o;
  o.normalize = "auto";
  std::vector<std::string> warnings;
  const PreprocessOptions r = ResolveViewNormalization(items, o, &warnings);
  EXPECT_EQ(r.normalize, "nav");
  EXPECT_DOUBLE_EQ(r.normalize_altitude_m, 2.5);
  ASSERT_EQ(warnings.size(), 2u);
  EXPECT_EQ(warnings[0], "2 of 4 images have no heading (not rotated): c, d");
  EXPECT_EQ(warnings[1], "1 of 4 images have no altitude (not rescaled): d");
  // Without any heading, auto is none; nav without altitudes rotates only.
  for (auto& it : items) it.nav = ImageNav{std::nullopt, std::nullopt};
  EXPECT_EQ(ResolveViewNormalization(items, o).normalize, "none");
  o.normalize = "nav";
  EXPECT_DOUBLE_EQ(ResolveViewNormalization(items, o).normalize_altitude_m, -1);
  // A given altitude is kept.
  o.normalize_altitude_m = 4;
  EXPECT_DOUBLE_EQ(ResolveViewNormalization(items, o).normalize_altitude_m, 4);
}

TEST(NavViews, IndexAndQueryKeepOriginalPixels) {
  const Survey& s = HardSurvey();
  const fs::path dir = fs::path(UNDERLOC_TEST_TMP) / "pipeline" / "normalize_index";
  fs::remove_all(dir);
  IndexOptions io;
  io.preprocess.normalize = "auto";
  io.quiet = true;
  const auto summary = BuildIndex(Items(s.db, "visit_1"), dir, io);
  EXPECT_EQ(summary.normalize, "nav");
  EXPECT_TRUE(summary.warnings.empty());
  const Index index = Index::Open(dir);
  EXPECT_EQ(index.options().preprocess.normalize, "nav");
  EXPECT_GT(index.options().preprocess.normalize_altitude_m, 0);
  EXPECT_NE(index.tags().features.find("view-nav"), std::string::npos) << index.tags().features;

  QueryOptions qo;
  qo.quiet = true;
  // Registered in original pixels (the views are an internal step): corner errors against the
  // exact truth, here and for the same index without views.
  const auto errors = [&](const Index& ix) {
    std::vector<double> e;
    for (const auto& r : RunQueries(ix, Items(s.q, "visit_2"), qo).results) {
      EXPECT_TRUE(r.ok) << r.error;
      if (!r.accepted()) continue;
      const auto& c = r.candidates[r.best];
      e.push_back(MeanCornerError(c.registration.H,
                                  simulate::TrueHomography(s.truth, r.query.key, ix.key(c.db)),
                                  s.truth.image_size.width, s.truth.image_size.height));
    }
    std::sort(e.begin(), e.end());
    return e;
  };
  const std::vector<double> nav = errors(index);
  const fs::path plain_dir = fs::path(UNDERLOC_TEST_TMP) / "pipeline" / "normalize_index_none";
  fs::remove_all(plain_dir);
  IndexOptions po = io;
  po.preprocess.normalize = "none";
  BuildIndex(Items(s.db, "visit_1"), plain_dir, po);
  const std::vector<double> as_is = errors(Index::Open(plain_dir));
  ASSERT_GE(nav.size(), 10u);
  EXPECT_LT(nav[nav.size() / 2], 1.0) << testing::PrintToString(nav);
  EXPECT_GE(nav.size(), as_is.size())
      << testing::PrintToString(nav) << " vs " << testing::PrintToString(as_is);
  // A query without navigation is described as it is, and said so once.
  std::vector<ImageItem> bare = Items(s.q, "visit_2");
  bare.resize(2);
  for (auto& it : bare) it.nav.reset();
  const QueryRun plain = RunQueries(index, bare, qo);
  int said = 0;
  for (const auto& w : plain.warnings) said += w.rfind("2 of 2 images have no heading", 0) == 0;
  EXPECT_EQ(said, 1) << testing::PrintToString(plain.warnings);
}

}  // namespace
}  // namespace underloc
