// The final registration (RefineRegistration) against the simulator's exact homographies: the
// photometric refinement makes no tested pair worse, and its guard is what keeps it so when the
// photometric evidence disagrees with the features.
#include <gtest/gtest.h>

#include <filesystem>
#include <iostream>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "underloc/core/error.h"
#include "underloc/geometry/homography.h"
#include "underloc/pipeline/index.h"
#include "underloc/pipeline/query.h"
#include "underloc/pipeline/registration.h"
#include "underloc/simulate/simulator.h"
#include "underloc/simulate/truth.h"

namespace underloc {
namespace {
namespace fs = std::filesystem;

struct SimPair {
  cv::Mat first, second;  // visit 2 (query), visit 1 (database)
  cv::Matx33d truth;      // first -> second
};

// Every visit-2 image with the visit-1 image whose true centre is nearest (seed 21, 4 m site).
const std::vector<SimPair>& Pairs() {
  static const std::vector<SimPair> pairs = [] {
    simulate::SimulatorOptions o = simulate::PresetOptions("default");
    o.seed = 21;
    o.site.size_m = 4;
    o.site.images_per_visit = 10;
    const fs::path dir = fs::path(UNDERLOC_TEST_TMP) / "pipeline" / "refine_survey";
    fs::remove_all(dir);
    simulate::Simulate(o, dir);
    const auto truth = simulate::LoadSurveyTruth(dir);
    std::vector<SimPair> out;
    for (const auto* q : truth.VisitImages(2)) {
      const simulate::TruthImage* best = nullptr;
      for (const auto* d : truth.VisitImages(1))
        if (!best ||
            cv::norm(d->position_m - q->position_m) < cv::norm(best->position_m - q->position_m))
          best = d;
      if (cv::norm(best->position_m - q->position_m) > 0.6) continue;  // little overlap
      out.push_back({cv::imread(q->path.string()), cv::imread(best->path.string()),
                     simulate::TrueHomography(truth, q->name, best->name)});
    }
    return out;
  }();
  return pairs;
}

double CornerError(const cv::Matx33d& H, const SimPair& p) {
  return MeanCornerError(H, p.truth, p.first.cols, p.first.rows);
}

RegisterOptions Unrefined() {
  RegisterOptions o;
  o.registration.refine.full_resolution = false;
  o.registration.refine.photometric = "none";
  o.registration.refine.fallback = "none";
  return o;
}

TEST(Refine, NeverWorseThanTheFeatureEstimateOnSimulatorPairs) {
  ASSERT_GE(Pairs().size(), 4u);
  int refined = 0, compared = 0;
  double sum_before = 0, sum_after = 0;
  constexpr double kRoundingPx = 1e-3;  // what bench_refine counts as worse, too
  const RegisterOptions defaults;
  const RegisterOptions unrefined = Unrefined();
  for (std::size_t i = 0; i < Pairs().size(); ++i) {
    const SimPair& p = Pairs()[i];
    const Registration base = RegisterImages(p.first, p.second, unrefined);
    const Registration fine = RegisterImages(p.first, p.second, defaults);
    ASSERT_EQ(base.accepted, fine.accepted) << "pair " << i;
    if (!base.accepted) continue;
    ++compared;
    refined += fine.detail.refinement.refined;
    const double before = CornerError(base.H, p), after = CornerError(fine.H, p);
    std::cout << "pair " << i << ": corner error " << before << " -> " << after << " px"
              << (fine.detail.refinement.refined ? " (refined)" : " (kept)") << ", inlier error "
              << fine.detail.refinement.error_before_px << " -> "
              << fine.detail.refinement.error_after_px << " px, NCC "
              << fine.detail.refinement.ncc_before << " -> " << fine.detail.refinement.ncc_after
              << "\n";
    // Never worse. These pairs include changed seafloor (the default preset's bleaching, growth
    // and mortality between the visits); the robust pass is what keeps the photometric optimum
    // off it (geometry/photometric_test RobustPassLeavesOutChangedSeafloor).
    EXPECT_LE(after, before + kRoundingPx)
        << "pair " << i << ": " << fine.detail.refinement.ToJson().dump();
    sum_before += before;
    sum_after += after;
  }
  EXPECT_GE(compared, 4);
  EXPECT_LT(sum_after, 0.5 * sum_before);  // and clearly better on the whole
  EXPECT_GE(refined, 1);                   // the refinement does run on these pairs
}

// The feature registration of a pair, with the points RefineRegistration needs; it must be
// accepted (a failed EXPECT otherwise, and the caller's checks fail on it).
RegistrationResult FeatureRegistration(const SimPair& p, const RegisterOptions& o,
                                       LocalFeatures* fa, LocalFeatures* fb) {
  auto ex = CreateFeatureExtractor(o.features);
  *fa = ex->Extract(Preprocess(p.first, o.preprocess));
  *fb = ex->Extract(Preprocess(p.second, o.preprocess));
  const auto matcher = CreateMatcher(o.matcher);
  RegistrationResult r = RegisterFeatures(*fa, *fb, *matcher, o.registration);
  EXPECT_TRUE(r.accepted) << r.reason;
  return r;
}

TEST(Refine, GuardRefusesAPhotometricOptimumTheFeaturesDisagreeWith) {
  ASSERT_FALSE(Pairs().empty());
  const SimPair& p = Pairs()[0];
  const RegisterOptions o = Unrefined();
  LocalFeatures fa, fb;
  const RegistrationResult r = FeatureRegistration(p, o, &fa, &fb);
  const double before = CornerError(r.H, p);
  // The seafloor seen by the database image changed after the features were matched: most of it
  // now shows the same texture 2.5 px further right (a consistent photometric optimum that the
  // feature inliers contradict).
  cv::Mat changed = p.second.clone();
  const cv::Rect part(0, 0, changed.cols * 7 / 10, changed.rows);
  const cv::Matx23d shift(1, 0, 2.5, 0, 1, 0);
  cv::Mat moved;
  cv::warpAffine(p.second, moved, shift, p.second.size(), cv::INTER_LINEAR, cv::BORDER_REFLECT);
  moved(part).copyTo(changed(part));

  RegistrationOptions guarded = o.registration;
  guarded.refine.photometric = "ecc";
  RegistrationOptions unguarded = guarded;
  unguarded.refine.max_corner_shift_px = 1e9;
  unguarded.refine.max_error_increase_px = 1e9;
  const auto matcher = CreateMatcher(o.matcher);
  RegistrationResult with_guard = r, without_guard = r;
  RefineRegistration({p.first, o.preprocess, fa}, {changed, o.preprocess, fb}, o.features, *matcher,
                     guarded, &with_guard);
  RefineRegistration({p.first, o.preprocess, fa}, {changed, o.preprocess, fb}, o.features, *matcher,
                     unguarded, &without_guard);
  const double guarded_error = CornerError(with_guard.H, p);
  const double unguarded_error = CornerError(without_guard.H, p);
  std::cout << "corner error: features " << before << ", guarded " << guarded_error
            << ", unguarded " << unguarded_error << " px\n"
            << with_guard.refinement.ToJson().dump() << "\n";
  // Without the guard the photometric optimum is kept and is worse than the features...
  ASSERT_TRUE(without_guard.refinement.refined);
  ASSERT_GT(unguarded_error, before + 0.5);
  // ...with it, the registration is not made worse.
  EXPECT_FALSE(with_guard.refinement.refined);
  EXPECT_LE(guarded_error, before);
  EXPECT_FALSE(with_guard.refinement.note.empty());
}

// A photometric result still moving at the iteration limit is no optimum: refused, the feature
// estimate kept.
TEST(Refine, GuardRefusesAnEccThatDidNotConverge) {
  ASSERT_FALSE(Pairs().empty());
  const SimPair& p = Pairs()[1];
  const RegisterOptions o = Unrefined();
  LocalFeatures fa, fb;
  const RegistrationResult r = FeatureRegistration(p, o, &fa, &fb);
  const auto matcher = CreateMatcher(o.matcher);
  RegistrationOptions ecc = o.registration;
  ecc.refine.photometric = "ecc";
  RegistrationResult converged = r;
  RefineRegistration({p.first, o.preprocess, fa}, {p.second, o.preprocess, fb}, o.features,
                     *matcher, ecc, &converged);
  ASSERT_TRUE(converged.refinement.refined) << converged.refinement.note;
  EXPECT_TRUE(converged.refinement.ecc_converged);
  ASSERT_GE(converged.refinement.ecc_iterations_made, 2);
  RegistrationOptions capped = ecc;
  capped.refine.ecc.iterations = 1;
  RegistrationResult stopped = r;
  RefineRegistration({p.first, o.preprocess, fa}, {p.second, o.preprocess, fb}, o.features,
                     *matcher, capped, &stopped);
  EXPECT_FALSE(stopped.refinement.refined);
  EXPECT_FALSE(stopped.refinement.ecc_converged);
  EXPECT_NE(stopped.refinement.note.find("still moving"), std::string::npos)
      << stopped.refinement.note;
  EXPECT_EQ(cv::norm(stopped.H - r.H, cv::NORM_INF), 0.0);
}

// Oxford graf (real images, exact homographies; ../shared/data, absent on a fresh clone).
TEST(RefineGraf, FullResolutionAndEccImproveOrKeepTheFeatureEstimate) {
  const fs::path g = fs::path(UNDERLOC_SHARED_DATA) / "graf";
  if (!fs::exists(g / "img1.png"))
    GTEST_SKIP() << g << " not present: skipping the real-image refinement test";
  const cv::Mat first = cv::imread((g / "img1.png").string());
  RegisterOptions full_only = Unrefined();
  full_only.registration.refine.full_resolution = true;
  RegisterOptions defaults;
  defaults.registration.refine.fallback = "none";  // graf2-4 are accepted without it
  for (int n : {2, 3, 4}) {
    const std::string name = "img" + std::to_string(n) + ".png";
    const cv::Mat second = cv::imread((g / name).string());
    const cv::Matx33d truth = ReadHomographyFile(g / ("H1to" + std::to_string(n) + "p"));
    const Registration base = RegisterImages(first, second, Unrefined());
    const Registration full = RegisterImages(first, second, full_only);
    const Registration fine = RegisterImages(first, second, defaults);
    ASSERT_TRUE(base.accepted && full.accepted && fine.accepted) << name;
    const double e0 = MeanCornerError(base.H, truth, 800, 640);
    const double e1 = MeanCornerError(full.H, truth, 800, 640);
    const double e2 = MeanCornerError(fine.H, truth, 800, 640);
    std::cout << "graf1->graf" << n << ": working " << e0 << ", full resolution " << e1
              << ", + ECC " << e2 << " px\n";
    EXPECT_TRUE(full.detail.refinement.full_resolution) << name;
    EXPECT_LE(e2, e1 + 1e-9) << name << ": " << fine.detail.refinement.ToJson().dump();
    // The accuracy targets: graf1->graf2 and graf1->graf3 under 1 px, graf1->graf4 under 1.5 px
    // (the measured values are in docs/accuracy.md).
    EXPECT_LT(e2, n == 4 ? 1.5 : 1.0) << name;
  }
  // graf5 and graf6 (wide baseline) are registered by the affine-covariant fallback only. On
  // graf6 the ECC from the fallback's estimate diverges (the correlation falls while it runs to
  // its limit); neither its result nor a robust pass from where it ended may be kept.
  RegisterOptions fallback = defaults;
  fallback.registration.refine.fallback = "asift";
  RegisterOptions fallback_only = fallback;
  fallback_only.registration.refine.photometric = "none";
  for (int n : {5, 6}) {
    const std::string name = "img" + std::to_string(n) + ".png";
    const cv::Mat second = cv::imread((g / name).string());
    const cv::Matx33d truth = ReadHomographyFile(g / ("H1to" + std::to_string(n) + "p"));
    const Registration features = RegisterImages(first, second, fallback_only);
    const Registration fine = RegisterImages(first, second, fallback);
    ASSERT_TRUE(features.accepted && fine.accepted) << name;
    const double e1 = MeanCornerError(features.H, truth, 800, 640);
    const double e2 = MeanCornerError(fine.H, truth, 800, 640);
    std::cout << "graf1->graf" << n << ": fallback " << e1 << ", + ECC " << e2 << " px\n";
    EXPECT_LE(e2, e1 + 1e-9) << name << ": " << fine.detail.refinement.ToJson().dump();
    if (n == 6) {
      EXPECT_TRUE(fine.detail.refinement.ecc_diverged);
    }
  }
}

// An index built with keep_full_resolution_features stores each image's full-resolution
// features; a query's final registration reads them instead of extracting them and ends with the
// same homography.
TEST(RefineIndex, StoredFullResolutionFeaturesGiveTheSameFinalRegistration) {
  ASSERT_GE(Pairs().size(), 3u);
  const fs::path root = fs::path(UNDERLOC_TEST_TMP) / "pipeline" / "refine_full_index";
  fs::remove_all(root);
  fs::create_directories(root / "db");
  fs::create_directories(root / "queries");
  // 1.5 x the simulator's 640 x 480, so the working images are smaller than the originals and the
  // full-resolution pass runs.
  std::vector<ImageItem> db, queries;
  for (int i = 0; i < 3; ++i) {
    const auto save = [&](const cv::Mat& im, const fs::path& path) {
      cv::Mat big;
      cv::resize(im, big, {}, 1.5, 1.5, cv::INTER_CUBIC);
      ASSERT_TRUE(cv::imwrite(path.string(), big));
    };
    const fs::path q = root / "queries" / ("q" + std::to_string(i) + ".png");
    const fs::path d = root / "db" / ("d" + std::to_string(i) + ".png");
    save(Pairs()[i].first, q);
    save(Pairs()[i].second, d);
    queries.push_back({q.filename().string(), q});
    db.push_back({d.filename().string(), d});
  }
  IndexOptions plain;
  plain.quiet = true;
  IndexOptions kept = plain;
  kept.keep_full_resolution_features = true;
  BuildIndex(db, root / "plain", plain);
  const IndexSummary built = BuildIndex(db, root / "kept", kept);
  EXPECT_EQ(built.extracted, 3);
  const Index plain_index = Index::Open(root / "plain");
  const Index kept_index = Index::Open(root / "kept");
  EXPECT_TRUE(kept_index.options().keep_full_resolution_features);
  for (int i = 0; i < 3; ++i) {
    EXPECT_EQ(plain_index.FullResolutionFeatures(i), nullptr);
    const auto full = kept_index.FullResolutionFeatures(i);
    ASSERT_NE(full, nullptr);
    EXPECT_GT(full->size(), kept_index.Features(i)->size());  // more keypoints than the working
    EXPECT_LE(full->size(), kept.full_resolution_keypoints);
    EXPECT_EQ(full->frame.work_width, 960);  // full-resolution pixels
  }

  const QueryRun a = Relocalizer(plain_index).Run(queries);
  const QueryRun b = Relocalizer(kept_index).Run(queries);
  QueryOptions other_budget;
  other_budget.registration.refine.full_resolution_keypoints = 2048;
  const QueryRun c = Relocalizer(kept_index, other_budget).Run(queries);
  int full_resolution = 0;
  for (int q = 0; q < 3; ++q) {
    const QueryResult &ra = a.results[q], &rb = b.results[q];
    ASSERT_TRUE(ra.accepted() && rb.accepted()) << queries[q].key;
    const RegistrationResult& fa = ra.candidates[ra.best].registration;
    const RegistrationResult& fb = rb.candidates[rb.best].registration;
    EXPECT_EQ(ra.candidates[ra.best].db, rb.candidates[rb.best].db);
    // Extracted features are given the stored descriptors' one-byte values
    // (FullResolutionFeatures), so both give the same matches and the same homography.
    EXPECT_EQ(cv::norm(fa.H - fb.H, cv::NORM_INF), 0.0) << queries[q].key;
    EXPECT_EQ(fa.num_inliers, fb.num_inliers);
    EXPECT_FALSE(fa.refinement.full_resolution_stored);
    if (!fb.refinement.fallback_applied) {
      EXPECT_TRUE(fb.refinement.full_resolution_stored);
    }
    full_resolution += fb.refinement.full_resolution;
    // Stored with another budget than the query asks for: extracted again.
    const QueryResult& rc = c.results[q];
    if (rc.best >= 0) {
      EXPECT_FALSE(rc.candidates[rc.best].registration.refinement.full_resolution_stored);
    }
  }
  EXPECT_GE(full_resolution, 1);

  // Resumed: nothing is extracted again; turned on for an index without them, only the
  // full-resolution files are written (and the working features kept).
  EXPECT_EQ(BuildIndex(db, root / "kept", kept).reused, 3);
  const auto working_before = fs::last_write_time(
      root / "plain" / "features" / plain_index.manifest()["images"][0]["feature_file"]);
  EXPECT_EQ(BuildIndex(db, root / "plain", kept).extracted, 3);
  EXPECT_EQ(fs::last_write_time(root / "plain" / "features" /
                                plain_index.manifest()["images"][0]["feature_file"]),
            working_before);
  EXPECT_NE(Index::Open(root / "plain").FullResolutionFeatures(0), nullptr);

  // Options: round trip, and only for the classical extractors.
  EXPECT_EQ(IndexOptions::FromJson(kept.ToJson()).ToJson(), kept.ToJson());
  IndexOptions learned = kept;
  learned.features.type = "xfeat";
  EXPECT_THROW(learned.Check(), OptionError);
  IndexOptions tiny = kept;
  tiny.full_resolution_keypoints = 3;
  EXPECT_THROW(tiny.Check(), OptionError);
}

TEST(Refine, OptionsRoundTripAndCheck) {
  RegistrationOptions o;
  o.refine.photometric = "none";
  o.refine.full_resolution = false;
  o.refine.ecc.levels = 2;
  o.refine.ecc.robust = false;
  o.refine.ecc.robust_ncc_ratio = 0.25;
  o.refine.ecc.robust_sigma_px = 6;
  o.refine.ecc.epsilon = 1e-4;
  o.refine.ecc.iterations = 12;
  o.refine.ecc.max_long_side = 512;
  o.refine.ecc.highpass_sigma = 2;
  o.refine.ecc.contrast_sigma_px = 12;
  o.refine.max_corner_shift_px = 1.5;
  o.refine.fallback = "none";
  o.refine.fallback_below_inliers = 7;
  o.refine.max_error_increase_ratio = 0.5;
  const RegistrationOptions back = RegistrationOptions::FromJson(o.ToJson());
  EXPECT_TRUE(back.refine == o.refine);
  EXPECT_EQ(back.ToJson(), o.ToJson());
  // Artefacts without the refine block keep the defaults.
  nlohmann::json j = o.ToJson();
  j.erase("refine");
  const RefineOptions refine_defaults;
  const RegistrationOptions registration_defaults;
  EXPECT_TRUE(RegistrationOptions::FromJson(j).refine == refine_defaults);
  for (auto bad :
       {nlohmann::json{{"photometric", "lk"}}, nlohmann::json{{"ecc_levels", 0}},
        nlohmann::json{{"fallback", "sift"}}, nlohmann::json{{"max_corner_shift_px", 0}},
        nlohmann::json{{"full_resolution_keypoints", 3}},
        nlohmann::json{{"max_error_increase_ratio", -0.1}},
        nlohmann::json{{"ecc_highpass_sigma", -1}}, nlohmann::json{{"ecc_contrast_sigma_px", -1}},
        nlohmann::json{{"ecc_robust_sigma_px", 0}}, nlohmann::json{{"ecc_robust_ncc_ratio", 1}},
        // Allowed for RefineHomographyEcc (every iteration runs), not here: only a converged ECC
        // is kept.
        nlohmann::json{{"ecc_epsilon", 0}}}) {
    nlohmann::json jj = registration_defaults.ToJson();
    jj["refine"].update(bad);
    EXPECT_THROW(RegistrationOptions::FromJson(jj), OptionError) << bad.dump();
  }
  nlohmann::json wrong = registration_defaults.ToJson();
  wrong["refine"]["ecc_levels"] = "three";
  EXPECT_THROW(RegistrationOptions::FromJson(wrong), Error);
}

}  // namespace
}  // namespace underloc
