// Per-stage speed of the classical default at 640x480 (see docs/benchmarks.md).
#include <benchmark/benchmark.h>
#include <omp.h>

#include <opencv2/core/utility.hpp>
#include <random>

#include "underloc/core/allocator.h"
#include "underloc/geometry/photometric.h"
#include "underloc/pipeline/index.h"
#include "underloc/pipeline/query.h"
#include "underloc/pipeline/synthetic_views.h"
#include "underloc/retrieval/pca.h"
#include "underloc/retrieval/search.h"

namespace underloc {
namespace {
namespace fs = std::filesystem;

struct Pair {
  PreparedImage a, b;
  LocalFeatures fa, fb;
};

const Pair& TestPair() {
  static const Pair p = [] {
    Pair q;
    const cv::Mat floor = testing::RandomSeafloor(5);
    q.a = Preprocess(testing::RenderView(floor, testing::Similarity(-100, -100, 0, 1)), {});
    q.b = Preprocess(testing::RenderView(floor, testing::Similarity(-50, -300, 20, 1.1)), {});
    auto ex = CreateFeatureExtractor(FeatureOptions{});
    q.fa = ex->Extract(q.a);
    q.fb = ex->Extract(q.b);
    return q;
  }();
  return p;
}

void BM_Extract(benchmark::State& st, const char* type) {
  cv::setNumThreads(1);
  FeatureOptions o;
  o.type = type;
  auto ex = CreateFeatureExtractor(o);
  int n = 0;
  for (auto _ : st) n = ex->Extract(TestPair().a).size();
  st.counters["keypoints"] = n;
}
BENCHMARK_CAPTURE(BM_Extract, rootsift, "rootsift")->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_Extract, orb, "orb")->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_Extract, akaze, "akaze")->Unit(benchmark::kMillisecond);

void BM_Match(benchmark::State& st, const char* backend) {
  MatcherOptions o;
  o.backend = backend;
  const auto& p = TestPair();
  std::size_t n = 0;
  for (auto _ : st) n = MatchMutualNearestNeighbour(p.fa, p.fb, o).size();
  st.counters["matches"] = n;
  st.counters["kp_a"] = p.fa.size();
  st.counters["kp_b"] = p.fb.size();
}
BENCHMARK_CAPTURE(BM_Match, gemm, "gemm")->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_Match, flann, "flann")->Unit(benchmark::kMillisecond);

void BM_RegisterPair(benchmark::State& st, const char* method) {
  RegistrationOptions ro;
  ro.homography.method = method;
  const auto m = CreateMatcher(MatcherOptions{});
  const auto& p = TestPair();
  int inl = 0;
  for (auto _ : st) inl = RegisterFeatures(p.fa, p.fb, *m, ro).num_inliers;
  st.counters["inliers"] = inl;
}
BENCHMARK_CAPTURE(BM_RegisterPair, magsac, "magsac")->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_RegisterPair, ransac, "ransac")->Unit(benchmark::kMillisecond);

// The predicted corner error RegisterFeatures adds to every registration (part of
// BM_RegisterPair), over the test pair's inliers.
void BM_PredictedCornerError(benchmark::State& st) {
  const auto& p = TestPair();
  const auto m = CreateMatcher(MatcherOptions{});
  const RegistrationResult r = RegisterFeatures(p.fa, p.fb, *m, RegistrationOptions{});
  for (auto _ : st)
    benchmark::DoNotOptimize(PredictedCornerError(r.H_working, r.points_first, r.points_second,
                                                  r.inlier_mask, 640, 480));
  st.counters["inliers"] = r.num_inliers;
}
BENCHMARK(BM_PredictedCornerError)->Unit(benchmark::kMicrosecond);

void BM_VladEncode(benchmark::State& st) {
  const auto& p = TestPair();
  RowMatrixXf train(p.fa.size(), 128);
  for (int i = 0; i < p.fa.size(); ++i)
    train.row(i) = Eigen::Map<const Eigen::RowVectorXf>(p.fa.descriptors.ptr<float>(i), 128);
  VladOptions vo;
  const auto voc = VladVocabulary::Train(train, vo);
  for (auto _ : st) benchmark::DoNotOptimize(voc.Encode(p.fb.descriptors));
}
BENCHMARK(BM_VladEncode)->Unit(benchmark::kMillisecond);

// The photometric refinement (RefineHomographyEcc, defaults: one level, 640x480) of the test
// pair from its feature homography, on one thread.
void BM_RefineEcc(benchmark::State& st) {
  cv::setNumThreads(1);
  const auto& p = TestPair();
  const auto m = CreateMatcher(MatcherOptions{});
  const RegistrationResult r = RegisterFeatures(p.fa, p.fb, *m, RegistrationOptions{});
  EccOptions o;
  o.levels = static_cast<int>(st.range(0));
  o.robust = st.range(1) != 0;
  if (st.range(2) == 0) o.contrast_sigma_px = 0;
  EccResult e;
  for (auto _ : st) e = RefineHomographyEcc(p.a.gray, p.b.gray, r.H, o);
  st.counters["ncc_gain"] = e.ncc_after - e.ncc_before;
  st.counters["success"] = e.success;
  st.counters["iterations"] = e.iterations;
}
// Args: levels, robust pass (0/1), local contrast normalisation (0/1: the default sigma).
BENCHMARK(BM_RefineEcc)
    ->Args({1, 0, 1})
    ->Args({2, 0, 1})
    ->Args({1, 0, 0})
    ->Args({1, 1, 1})
    ->Args({1, 1, 0})
    ->Unit(benchmark::kMillisecond);

// Exact top-10 of one query against N database descriptors of 8192-d (VLAD 64 x 128).
void BM_ExactTopK(benchmark::State& st) {
  const int n = static_cast<int>(st.range(0));
  std::mt19937_64 rng(1);
  std::normal_distribution<float> g;
  RowMatrixXf db(n, 8192), q(1, 8192);
  for (Eigen::Index i = 0; i < db.size(); ++i) db.data()[i] = g(rng);
  for (Eigen::Index i = 0; i < q.size(); ++i) q.data()[i] = g(rng);
  db.rowwise().normalize();
  q.rowwise().normalize();
  for (auto _ : st) benchmark::DoNotOptimize(ExactTopK(db, q, 10));
}
BENCHMARK(BM_ExactTopK)->Arg(1000)->Arg(10000)->Unit(benchmark::kMillisecond);

// PCA-whitening training (`index --pca-dim 64`) on N database VLAD-64 vectors (8192-d), on T
// OpenMP/OpenBLAS threads as `index --threads T` sets them. Args: N, T.
void BM_PcaTrain(benchmark::State& st) {
  const int n = static_cast<int>(st.range(0));
  std::mt19937_64 rng(2);
  std::normal_distribution<float> g;
  RowMatrixXf x(n, 8192);
  for (Eigen::Index i = 0; i < x.size(); ++i) x.data()[i] = g(rng);
  x.rowwise().normalize();
  PcaWhiteningOptions o;
  o.dim = 64;
  const int saved = omp_get_max_threads();
  omp_set_num_threads(static_cast<int>(st.range(1)));
  for (auto _ : st) benchmark::DoNotOptimize(PcaWhitening::Train(x, o));
  omp_set_num_threads(saved);
}
BENCHMARK(BM_PcaTrain)
    ->Args({500, 1})
    ->Args({2000, 1})
    ->Args({2000, 2})
    ->Iterations(1)
    ->UseRealTime()
    ->Unit(benchmark::kMillisecond);

// One query end to end (load, extract, VLAD, top-10, 10 x match + MAGSAC++ + gate) against an index
// of 40 synthetic 640x480 views with cached features; one thread.
void BM_QueryEndToEnd(benchmark::State& st) {
  static const fs::path root = fs::temp_directory_path() / "underloc_bench_e2e";
  static const auto survey = [] {
    fs::remove_all(root);  // a previous run's index may hold other default options
    return testing::WriteSyntheticSurvey(root / "survey", 40, {3, 17, 30});
  }();
  static const bool built = [] {
    IndexOptions io;
    io.quiet = true;
    BuildIndex(ImageItemsFromFolder(survey.db), root / "idx", io);
    return true;
  }();
  (void)built;
  const Index index = Index::Open(root / "idx");
  QueryOptions q;
  q.quiet = true;
  q.threads = 1;
  const auto queries = ImageItemsFromFolder(survey.queries);
  RunQueries(index, queries, q);  // warm the feature cache
  StageTimes t;
  int runs = 0;
  for (auto _ : st) {
    const auto run = RunQueries(index, {queries[runs % queries.size()]}, q);
    const auto& r = run.results[0].times;
    t.load_ms += r.load_ms;
    t.extract_ms += r.extract_ms;
    t.global_ms += r.global_ms;
    t.retrieve_ms += r.retrieve_ms;
    t.match_ms += r.match_ms;
    t.verify_ms += r.verify_ms;
    ++runs;
  }
  st.counters["load_ms"] = t.load_ms / runs;
  st.counters["extract_ms"] = t.extract_ms / runs;
  st.counters["vlad_ms"] = t.global_ms / runs;
  st.counters["retrieve_ms"] = t.retrieve_ms / runs;
  st.counters["rerank_ms"] = t.match_ms / runs;
  st.counters["final_registration_ms"] = t.verify_ms / runs;
}
BENCHMARK(BM_QueryEndToEnd)->Unit(benchmark::kMillisecond)->Iterations(12);

// Indexing throughput (images/s) on 2 threads, 40 synthetic views.
void BM_Index(benchmark::State& st) {
  static const fs::path root = fs::temp_directory_path() / "underloc_bench_index";
  static const auto survey = testing::WriteSyntheticSurvey(root / "survey", 40, {1});
  for (auto _ : st) {
    fs::remove_all(root / "idx");
    IndexOptions io;
    io.quiet = true;
    io.threads = static_cast<int>(st.range(0));
    BuildIndex(ImageItemsFromFolder(survey.db), root / "idx", io);
  }
  st.counters["images_per_s"] =
      benchmark::Counter(40.0 * st.iterations(), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_Index)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->Iterations(2)->UseRealTime();

}  // namespace
}  // namespace underloc

int main(int argc, char** argv) {
  underloc::KeepLargeAllocationsInHeap();  // as the CLI does
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
