#include <gtest/gtest.h>
#include <omp.h>

#include <cstdio>
#include <fstream>
#include <numeric>
#include <opencv2/core/utility.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <string>

#include "underloc/core/error.h"
#include "underloc/core/fs.h"
#include "underloc/datasets/csv.h"
#include "underloc/pipeline/index.h"
#include "underloc/pipeline/query.h"
#include "underloc/pipeline/synthetic_views.h"

namespace underloc {
namespace {
namespace fs = std::filesystem;

using testing::RandomSeafloor;
using testing::Similarity;
cv::Mat View(const cv::Mat& f, const cv::Matx33d& V, cv::Size size = {640, 480}) {
  return testing::RenderView(f, V, size);
}

fs::path Tmp(const std::string& n) {
  const fs::path d = fs::path(UNDERLOC_TEST_TMP) / "pipeline" / n;
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

TEST(Registration, RecoversKnownHomographyInOriginalPixels) {
  const cv::Mat floor = RandomSeafloor(1);
  const cv::Matx33d Va = Similarity(-200, -150, 0, 1.0);
  const cv::Matx33d Vb =
      cv::Matx33d(1, 0.02, 0, -0.01, 1, 0, 1e-5, 2e-5, 1) * Similarity(-100, -350, 25, 0.9);
  // Views rendered at 800x600: the working image is 640x480, so H must be mapped back.
  const cv::Mat A = View(floor, Va, {800, 600}), B = View(floor, Vb, {800, 600});
  const cv::Matx33d H_true = Vb * Va.inv();
  auto ex = CreateFeatureExtractor(FeatureOptions{});
  const auto fa = ex->Extract(Preprocess(A, {})), fb = ex->Extract(Preprocess(B, {}));
  EXPECT_EQ(fa.frame.work_width, 640);
  const MatcherOptions mo;
  const RegistrationOptions ro;
  const auto m = CreateMatcher(mo);
  const auto r = RegisterFeatures(fa, fb, *m, ro);
  ASSERT_TRUE(r.accepted) << r.reason;
  EXPECT_LT(MeanCornerError(r.H, H_true, 800, 600), 1.0);
  EXPECT_GT(r.num_inliers, 100);
  EXPECT_LT(r.error.bidirectional_px, 2.0);
  EXPECT_GE(r.error_all_matches_px, r.error.bidirectional_px);
  // The inliers' predicted corner error (working pixels) is reported, and of the order of the
  // actual one (which is in original pixels, 1.25x larger).
  const double actual_working = MeanCornerError(
      r.H_working, fb.frame.OriginalToWorking() * H_true * fa.frame.WorkingToOriginal(), 640, 480);
  std::printf("corner error %.3f px (working), predicted %.3f px\n", actual_working,
              r.predicted_corner_error_px);
  EXPECT_GT(r.predicted_corner_error_px, 0.2 * actual_working);
  EXPECT_LT(r.predicted_corner_error_px, 5 * actual_working);
  EXPECT_EQ(r.ToJson()["predicted_corner_error_px"].get<double>(), r.predicted_corner_error_px);
}

TEST(Registration, InlierRatioGateRejectsASmallConsistentSubset) {
  // 30 correspondences consistent with a homography among 600 random ones: MAGSAC++ finds the 30,
  // their reprojection error is tiny, only the inlier-ratio gate (0.05 < 0.1) rejects the pair.
  LocalFeatures a, b;
  a.type = b.type = "test";
  a.frame = b.frame = ImageFrame{640, 480, 640, 480, 1.0, 1.0};
  cv::RNG rng(5);
  const cv::Matx33d H(1, 0.1, 20, -0.05, 1, 10, 0, 0, 1);
  for (int i = 0; i < 600; ++i) {
    const cv::Point2f p(rng.uniform(0.f, 640.f), rng.uniform(0.f, 480.f));
    a.keypoints.push_back(p);
    const cv::Point2d q =
        i < 30 ? ApplyHomography(H, p) : cv::Point2d(rng.uniform(0., 640.), rng.uniform(0., 480.));
    b.keypoints.emplace_back(q);
  }
  a.scores.assign(600, 1.f);
  b.scores.assign(600, 1.f);
  a.descriptors = cv::Mat::eye(600, 600, CV_32F);  // descriptor i matches descriptor i only
  b.descriptors = a.descriptors.clone();
  const MatcherOptions mo;
  auto m = CreateMatcher(mo);
  RegistrationOptions ro;
  auto r = RegisterFeatures(a, b, *m, ro);
  EXPECT_EQ(r.num_matches, 600);
  EXPECT_FALSE(r.accepted);
  EXPECT_NE(r.reason.find("inlier ratio"), std::string::npos) << r.reason;
  ro.min_inlier_ratio = 0.0;
  r = RegisterFeatures(a, b, *m, ro);
  EXPECT_TRUE(r.accepted) << r.reason;
  EXPECT_GE(r.num_inliers, 30);
}

TEST(Registration, TexturelessAndUnrelatedPairsAreRejectedNotCrashes) {
  const cv::Mat flat(480, 640, CV_8UC3, cv::Scalar(90, 120, 100));
  auto ex = CreateFeatureExtractor(FeatureOptions{});
  const MatcherOptions mo;
  const RegistrationOptions ro;
  const auto m = CreateMatcher(mo);
  const auto ff = ex->Extract(Preprocess(flat, {}));
  auto r = RegisterFeatures(ff, ff, *m, ro);
  EXPECT_FALSE(r.accepted);
  EXPECT_NE(r.reason.find("no keypoints"), std::string::npos);
  EXPECT_TRUE(r.ToJson()["predicted_corner_error_px"].is_null());  // no homography
  const auto f1 = ex->Extract(Preprocess(View(RandomSeafloor(2), Similarity(0, 0, 0, 1)), {}));
  const auto f2 = ex->Extract(Preprocess(View(RandomSeafloor(3), Similarity(0, 0, 0, 1)), {}));
  r = RegisterFeatures(f1, f2, *m, ro);
  EXPECT_FALSE(r.accepted);
  EXPECT_FALSE(r.reason.empty());
}

struct Survey {
  fs::path db, queries;
  int n = 8;
};
Survey MakeSurvey(const std::string& name) {
  const auto ss = testing::WriteSyntheticSurvey(fs::path(UNDERLOC_TEST_TMP) / "pipeline" / name);
  return {ss.db, ss.queries, ss.num_db};
}

IndexOptions SmallIndex() {
  IndexOptions o;
  o.global.vlad.num_clusters = 16;
  o.quiet = true;
  return o;
}

TEST(Pipeline, IndexQueryFindsTheRightPlace) {
  const auto s = MakeSurvey("e2e");
  const fs::path idx = Tmp("e2e_idx");
  const auto sum = BuildIndex(ImageItemsFromFolder(s.db), idx, SmallIndex());
  EXPECT_EQ(sum.extracted, s.n);
  const Index index = Index::Open(idx);
  QueryOptions q;
  q.top_k = 5;
  q.quiet = true;
  q.rerank_keypoints = 300;  // coarse-to-fine (the views have ~1000 keypoints)
  q.threads = 1;             // the reference for the thread modes below
  const auto run = RunQueries(index, ImageItemsFromFolder(s.queries), q);
  ASSERT_EQ(run.results.size(), 3u);
  const char* expect[] = {"db_01.jpg", "db_04.jpg", "db_06.jpg"};
  for (int i = 0; i < 3; ++i) {
    const auto& r = run.results[i];
    ASSERT_TRUE(r.ok) << r.error;
    ASSERT_GE(r.best, 0);
    EXPECT_EQ(index.key(r.candidates[r.best].db), expect[i]);
    EXPECT_TRUE(r.accepted());
  }
  // A single full-keypoint pass agrees with coarse-to-fine on the winners.
  q.rerank_keypoints = 0;
  const auto full = RunQueries(index, ImageItemsFromFolder(s.queries), q);
  for (int i = 0; i < 3; ++i) {
    EXPECT_EQ(full.results[i].candidates[full.results[i].best].db,
              run.results[i].candidates[run.results[i].best].db);
    EXPECT_TRUE(run.results[i].candidates[run.results[i].best].final_pass);
    EXPECT_FALSE(full.results[i].candidates[full.results[i].best].final_pass);
  }
  // Every way of using the threads gives the same answer (within: candidates and MAGSAC++
  // restarts concurrently, SIFT on OpenCV's threads; queries: one query per thread).
  q.rerank_keypoints = 300;
  q.threads = 2;
  for (const char* mode : {"queries", "within"}) {
    q.parallel = mode;
    const auto other = RunQueries(index, ImageItemsFromFolder(s.queries), q);
    EXPECT_EQ(other.parallel, mode);
    for (int i = 0; i < 3; ++i) {
      const auto& a = run.results[i];
      const auto& b = other.results[i];
      ASSERT_EQ(a.candidates.size(), b.candidates.size()) << mode;
      EXPECT_EQ(a.best, b.best) << mode;
      for (std::size_t c = 0; c < a.candidates.size(); ++c) {
        EXPECT_EQ(a.candidates[c].db, b.candidates[c].db) << mode;
        EXPECT_EQ(a.candidates[c].registration.num_inliers,
                  b.candidates[c].registration.num_inliers)
            << mode;
        for (int e = 0; e < 9; ++e)
          EXPECT_EQ(a.candidates[c].registration.H.val[e], b.candidates[c].registration.H.val[e])
              << mode;
      }
    }
  }
  q.parallel = "sideways";
  EXPECT_THROW(RunQueries(index, ImageItemsFromFolder(s.queries), q), OptionError);
  q.parallel = "auto";
  const fs::path out = Tmp("e2e_out");
  WriteQueryOutputs(index, run, q, out);
  const std::string csv = ReadFileToString(out / "matches.csv");
  EXPECT_EQ(csv.substr(0, csv.find('\n')),
            "query,rank,db,global_score,num_inliers,reprojection_error_px,accepted,is_best,"
            "num_matches,reason,predicted_corner_error_px");
  const auto hj = ReadJsonFile(out / "homographies.json");
  EXPECT_EQ(hj["pairs"].size(), 3u);
  // Every accepted best match says how far off its inliers predict it to be: the same figure in
  // homographies.json and in its matches.csv row.
  const datasets::CsvTable table = datasets::ParseCsv(csv, out / "matches.csv");
  const int query_col = table.RequireColumn("query"), db_col = table.RequireColumn("db");
  const int predicted_col = table.RequireColumn("predicted_corner_error_px");
  for (const auto& pair : hj["pairs"]) {
    ASSERT_TRUE(pair["predicted_corner_error_px"].is_number()) << pair.dump();
    const double predicted = pair["predicted_corner_error_px"].get<double>();
    EXPECT_GT(predicted, 0.0);
    EXPECT_LT(predicted, 10.0);
    int found = 0;
    for (const auto& row : table.rows) {
      if (table.Field(row, query_col) != pair["query"] || table.Field(row, db_col) != pair["db"])
        continue;
      const auto in_csv = datasets::ParseFiniteDouble(table.Field(row, predicted_col));
      ASSERT_TRUE(in_csv.has_value()) << table.Where(row);
      EXPECT_NEAR(*in_csv, predicted, 1e-5 * predicted) << table.Where(row);
      ++found;
    }
    EXPECT_EQ(found, 1) << pair.dump();
  }
  const auto sj = ReadJsonFile(out / "summary.json");
  EXPECT_EQ(sj["accepted"], 3);
}

TEST(Pipeline, ApproximateSearchIsStoredReusedAndQueried) {
  const auto s = MakeSurvey("ann");
  const fs::path idx = Tmp("ann_idx");
  IndexOptions o = SmallIndex();
  o.search.backend = "hnsw";
  o.search.refine = 1;  // the HNSW graph answers alone (k x refine < the database)
  BuildIndex(ImageItemsFromFolder(s.db), idx, o);
  ASSERT_TRUE(fs::exists(idx / "search.faiss"));
  const Index index = Index::Open(idx);
  EXPECT_EQ(index.SearchDescription(), "HNSW32");  // 8 rows: no PCA
  EXPECT_EQ(index.options().search.backend, "hnsw");
  // Every database descriptor finds itself first, scored exactly.
  const auto self = index.Search(index.global(), 1);
  for (int i = 0; i < index.size(); ++i) {
    ASSERT_EQ(self[i].size(), 1u);
    EXPECT_EQ(self[i][0].index, i);
    EXPECT_NEAR(self[i][0].similarity, 1.0f, 1e-5f);
  }
  QueryOptions q;
  q.top_k = 1;
  q.quiet = true;
  const auto run = RunQueries(index, ImageItemsFromFolder(s.queries), q);
  const char* expect[] = {"db_01.jpg", "db_04.jpg", "db_06.jpg"};
  for (int i = 0; i < 3; ++i) {
    ASSERT_TRUE(run.results[i].ok) << run.results[i].error;
    EXPECT_EQ(index.key(run.results[i].candidates[0].db), expect[i]);
  }
  // Rebuilt with the same options: reused; with others: made again.
  const std::string bytes = ReadFileToString(idx / "search.faiss");
  auto again = BuildIndex(ImageItemsFromFolder(s.db), idx, o);
  EXPECT_NE(std::find(again.skipped_stages.begin(), again.skipped_stages.end(), "search"),
            again.skipped_stages.end());
  o.search.hnsw_m = 16;
  again = BuildIndex(ImageItemsFromFolder(s.db), idx, o);
  EXPECT_EQ(std::find(again.skipped_stages.begin(), again.skipped_stages.end(), "search"),
            again.skipped_stages.end());
  EXPECT_NE(ReadFileToString(idx / "search.faiss"), bytes);
  EXPECT_EQ(Index::Open(idx).SearchDescription(), "HNSW16");
  // A missing search index is an error naming it; ivfpq refuses a database too small for it.
  fs::remove(idx / "search.faiss");
  try {
    Index::Open(idx);
    ADD_FAILURE() << "opened without search.faiss";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("search.faiss"), std::string::npos) << e.what();
  }
  o.search.backend = "ivfpq";
  EXPECT_THROW(BuildIndex(ImageItemsFromFolder(s.db), idx, o), Error);
  // Back to exact: the search index is removed.
  BuildIndex(ImageItemsFromFolder(s.db), idx, SmallIndex());
  EXPECT_FALSE(fs::exists(idx / "search.faiss"));
  EXPECT_EQ(Index::Open(idx).SearchDescription(), "exact");
}

TEST(Pipeline, PcaWhitenedIndexStoresTheModelAndQueriesThroughIt) {
  const auto s = MakeSurvey("pca");
  const fs::path idx = Tmp("pca_idx");
  auto o = SmallIndex();
  o.pca.dim = s.n - 1;  // the most the database allows
  BuildIndex(ImageItemsFromFolder(s.db), idx, o);
  ASSERT_TRUE(fs::exists(idx / "pca.bin"));
  const Index index = Index::Open(idx);
  EXPECT_EQ(index.global().cols(), s.n - 1);
  EXPECT_NE(index.manifest()["producer"]["producer_tag"].get<std::string>().find(";pca=pcaw"),
            std::string::npos);
  // The stored rows are the whitened VLAD vectors: describing a database image's own features
  // reproduces its row.
  const Eigen::VectorXf d0 = index.Describe(PreparedImage{}, *index.Features(0));
  EXPECT_LT((d0.transpose() - index.global().row(0)).norm(), 1e-4);
  EXPECT_NEAR(d0.norm(), 1.f, 1e-5);
  QueryOptions q;
  q.top_k = 5;
  q.quiet = true;
  const auto run = RunQueries(index, ImageItemsFromFolder(s.queries), q);
  const char* expect[] = {"db_01.jpg", "db_04.jpg", "db_06.jpg"};
  for (int i = 0; i < 3; ++i) {
    ASSERT_TRUE(run.results[i].ok) << run.results[i].error;
    EXPECT_EQ(index.key(run.results[i].candidates[run.results[i].best].db), expect[i]);
  }
  // Extending it without PCA (another producer) is refused; too many dimensions is an error
  // that says what to do; a lost pca.bin is named.
  EXPECT_THROW(BuildIndex(ImageItemsFromFolder(s.db), idx, SmallIndex()), Error);
  o.pca.dim = s.n;
  try {
    BuildIndex(ImageItemsFromFolder(s.db), Tmp("pca_idx_big"), o);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("--pca-dim"), std::string::npos) << e.what();
  }
  // Feature files depend only on features and preprocessing: an index folder whose run stopped
  // before its manifest (here: a killed run) is resumed with other global options.
  const fs::path part = Tmp("pca_partial");
  auto p3 = SmallIndex();
  p3.pca.dim = 3;
  BuildIndex(ImageItemsFromFolder(s.db), part, p3);
  fs::remove(part / "index.json");
  const auto resumed = BuildIndex(ImageItemsFromFolder(s.db), part, SmallIndex());
  EXPECT_EQ(resumed.reused, s.n);
  EXPECT_EQ(resumed.failed, 0);
  fs::remove(idx / "pca.bin");
  try {
    Index::Open(idx);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("pca.bin"), std::string::npos) << e.what();
  }
}

// PCA is trained on the capped, evenly spaced sample of rows PcaWhitening::Train picks from the
// whole matrix, and every row is projected, whatever the block size of the encoding: the index
// equals Train + ApplyRows on the rows of the same index built without PCA.
TEST(Pipeline, PcaIndexEqualsTheModelTrainedOnTheWholeMatrix) {
  const auto s = MakeSurvey("pca_blocks");
  ASSERT_GE(s.n, 7);
  const fs::path raw_idx = Tmp("pca_blocks_raw");
  BuildIndex(ImageItemsFromFolder(s.db), raw_idx, SmallIndex());
  const RowMatrixXf raw = ReadMatrixFile(raw_idx / "global.bin", nullptr, nullptr);
  auto o = SmallIndex();
  o.pca.dim = 3;
  o.pca.max_training_rows = s.n - 2;  // a sample: rows 0, 1, 2, 4, 5, 6 of 8
  const PcaWhitening expect = PcaWhitening::Train(raw, o.pca);
  const RowMatrixXf expect_rows = expect.ApplyRows(raw);
  for (int block : {1024, 3, 1}) {
    SCOPED_TRACE(block);
    o.encode_block_rows = block;
    const fs::path idx = Tmp("pca_blocks_" + std::to_string(block));
    BuildIndex(ImageItemsFromFolder(s.db), idx, o);
    const PcaWhitening got = PcaWhitening::Read(idx / "pca.bin");
    EXPECT_EQ(got.training_rows(), s.n - 2);
    EXPECT_LT((got.projection() - expect.projection()).cwiseAbs().maxCoeff(), 1e-6);
    EXPECT_LT((got.mean() - expect.mean()).cwiseAbs().maxCoeff(), 1e-7);
    const RowMatrixXf rows = ReadMatrixFile(idx / "global.bin", nullptr, nullptr);
    ASSERT_EQ(rows.rows(), raw.rows());
    ASSERT_EQ(rows.cols(), 3);
    EXPECT_LT((rows - expect_rows).cwiseAbs().maxCoeff(), 1e-5);
  }
}

TEST(Pipeline, ResumeAfterInterruptionGivesTheSameIndex) {
  const auto s = MakeSurvey("resume");
  const fs::path a = Tmp("resume_a"), b = Tmp("resume_b");
  const auto items = ImageItemsFromFolder(s.db);
  BuildIndex(items, a, SmallIndex());
  // Interrupted run: only some feature files, no manifest, plus a stray temporary file.
  BuildIndex({items.begin(), items.begin() + 3}, b, SmallIndex());
  fs::remove(b / "index.json");
  std::ofstream(b / "features" / "x.ulf.tmp.123.0") << "partial";
  const auto sum = BuildIndex(items, b, SmallIndex());
  EXPECT_EQ(sum.reused, 3);
  EXPECT_EQ(sum.extracted, s.n - 3);
  EXPECT_EQ(ReadFileToString(a / "global.bin"), ReadFileToString(b / "global.bin"));
  EXPECT_EQ(ReadFileToString(a / "vocabulary.bin"), ReadFileToString(b / "vocabulary.bin"));
}

TEST(Pipeline, FeatureCacheStaysWithinItsByteBound) {
  const auto s = MakeSurvey("cache");
  const fs::path idx = Tmp("cache_idx");
  BuildIndex(ImageItemsFromFolder(s.db), idx, SmallIndex());
  // Unbounded in effect: every image stays, and a second read is the cached object.
  const Index all = Index::Open(idx);
  std::vector<int64_t> bytes;
  for (int i = 0; i < all.size(); ++i) {
    const int64_t before = all.FeatureCacheBytes();
    const auto f = all.Features(i);
    bytes.push_back(all.FeatureCacheBytes() - before);
    EXPECT_GE(bytes.back(), static_cast<int64_t>(f->descriptors.total() * 4)) << i;
    EXPECT_EQ(all.Features(i), f);
  }
  // Bounded at two and a half of the largest: never more than the bound, the newest kept, the
  // least recently used dropped.
  const int64_t largest = *std::max_element(bytes.begin(), bytes.end());
  IndexOpenOptions open;
  open.feature_cache_bytes = largest * 5 / 2;
  const Index bounded = Index::Open(idx, open);
  const auto first = bounded.Features(0);
  for (int i = 0; i < bounded.size(); ++i) {
    const auto f = bounded.Features(i);
    EXPECT_LE(bounded.FeatureCacheBytes(), open.feature_cache_bytes) << i;
    EXPECT_EQ(bounded.Features(i), f) << i;
    EXPECT_EQ(cv::norm(f->descriptors, all.Features(i)->descriptors, cv::NORM_INF), 0.0);
  }
  EXPECT_GE(bounded.FeatureCacheBytes(), bytes.back());
  ASSERT_GT(std::accumulate(bytes.begin() + 1, bytes.end(), int64_t{0}), open.feature_cache_bytes);
  EXPECT_NE(bounded.Features(0), first);  // dropped by the later images, read again
  // No cache: nothing held, every call reads the file.
  open.feature_cache_bytes = 0;
  const Index none = Index::Open(idx, open);
  const auto a = none.Features(1), b = none.Features(1);
  EXPECT_NE(a, b);
  EXPECT_EQ(none.FeatureCacheBytes(), 0);
  EXPECT_EQ(a->keypoints, b->keypoints);
  open.feature_cache_bytes = -1;
  EXPECT_THROW(Index::Open(idx, open), OptionError);
}

TEST(Pipeline, TruncatedGlobalBinIsRefusedByName) {
  const auto s = MakeSurvey("mapped");
  const fs::path idx = Tmp("mapped_idx");
  BuildIndex(ImageItemsFromFolder(s.db), idx, SmallIndex());
  {
    const Index index = Index::Open(idx);
    EXPECT_EQ(index.global().rows(), s.n);
    EXPECT_EQ(RowMatrixXf(index.global()), ReadMatrixFile(idx / "global.bin", nullptr, nullptr));
  }
  fs::resize_file(idx / "global.bin", fs::file_size(idx / "global.bin") - 64);
  try {
    Index::Open(idx);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find((idx / "global.bin").string()), std::string::npos)
        << e.what();
    EXPECT_NE(std::string(e.what()).find("size"), std::string::npos) << e.what();
  }
}

TEST(Pipeline, RefusesMixingAndOldSchemas) {
  const auto s = MakeSurvey("mix");
  const fs::path idx = Tmp("mix_idx");
  BuildIndex(ImageItemsFromFolder(s.db), idx, SmallIndex());
  auto other = SmallIndex();
  other.features.type = "orb";
  try {
    BuildIndex(ImageItemsFromFolder(s.db), idx, other);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("orb"), std::string::npos) << e.what();
  }
  auto m = ReadJsonFile(idx / "index.json");
  // A content_hash that is not an unsigned integer (fuzz/index_json_fuzzer.cc: 1.3e53 was
  // converted to uint64_t, undefined behaviour) is refused with the image's key.
  auto bad_hash = m;
  bad_hash["images"][0]["content_hash"] = 1.28889e53;
  WriteJsonAtomic(idx / "index.json", bad_hash);
  try {
    Index::Open(idx);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("content_hash 1.28889e+53"), std::string::npos)
        << e.what();
  }
  m["schema_version"] = 0;
  WriteJsonAtomic(idx / "index.json", m);
  try {
    Index::Open(idx);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("schema version 0"), std::string::npos) << e.what();
  }
}

TEST(Pipeline, BadImagesAreSkippedAndReportedOrFatalInStrictMode) {
  const auto s = MakeSurvey("bad");
  std::ofstream(s.db / "zz_zero.jpg").close();
  std::ofstream(s.db / "zz_junk.png") << "junk";
  const fs::path idx = Tmp("bad_idx");
  const auto sum = BuildIndex(ImageItemsFromFolder(s.db), idx, SmallIndex());
  EXPECT_EQ(sum.failed, 2);
  EXPECT_EQ(sum.extracted, s.n);
  ASSERT_EQ(sum.errors.size(), 2u);
  EXPECT_NE(sum.errors[0].error.find("zz_junk.png"), std::string::npos);
  auto strict = SmallIndex();
  strict.strict = true;
  EXPECT_THROW(BuildIndex(ImageItemsFromFolder(s.db), Tmp("bad_idx2"), strict), Error);
  // Queries: a broken query is reported, the others still run; top-k > |DB| is clamped.
  std::ofstream(s.queries / "q_zero.jpg").close();
  const Index index = Index::Open(idx);
  QueryOptions q;
  q.top_k = 100;
  q.quiet = true;
  const auto run = RunQueries(index, ImageItemsFromFolder(s.queries), q);
  EXPECT_EQ(run.top_k_used, s.n);
  EXPECT_FALSE(run.warnings.empty());
  int ok = 0;
  for (const auto& r : run.results) ok += r.ok;
  EXPECT_EQ(ok, 3);
  // A query identical to a database image is flagged.
  const auto same = RunQueries(index, {{"copy", s.db / "db_02.jpg"}}, q);
  ASSERT_TRUE(same.results[0].ok);
  ASSERT_FALSE(same.results[0].warnings.empty());
  EXPECT_NE(same.results[0].warnings[0].find("db_02.jpg"), std::string::npos);
  EXPECT_TRUE(same.results[0].accepted());
  // Strict mode aborts on the broken query; the caller's OpenCV and OpenMP thread settings are
  // restored on that path too (index and query both set them for their run).
  cv::setNumThreads(3);
  omp_set_num_threads(3);
  q.strict = true;
  for (const char* mode : {"queries", "within"}) {
    q.parallel = mode;
    EXPECT_THROW(RunQueries(index, ImageItemsFromFolder(s.queries), q), Error) << mode;
    EXPECT_EQ(cv::getNumThreads(), 3) << mode;
    EXPECT_EQ(omp_get_max_threads(), 3) << mode;
  }
  EXPECT_THROW(BuildIndex(ImageItemsFromFolder(s.db), Tmp("bad_idx3"), strict), Error);
  EXPECT_EQ(cv::getNumThreads(), 3);
  EXPECT_EQ(omp_get_max_threads(), 3);
}

}  // namespace
}  // namespace underloc
