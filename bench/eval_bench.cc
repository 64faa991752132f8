// Ground-truth construction at survey scale (docs/benchmarks.md):
//   build/bench/bench_eval --benchmark_format=json > eval.json
// |D| = |Q| = N nadir footprints (90° x 68° field of view, 1.5-3 m altitude, any heading) along a
// lawnmower survey of N images spaced 0.5 m, and the radius ground truth of the same positions.
#include <benchmark/benchmark.h>

#include <cmath>
#include <random>

#include "underloc/eval/footprint.h"

namespace {
using namespace underloc::eval;

struct Survey {
  std::vector<std::optional<Polygon>> footprints;
  std::vector<Point2> positions;
};

Survey MakeSurvey(int n, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> jitter(0, 0.3);
  std::uniform_real_distribution<double> head(-3.14159, 3.14159), alt(1.5, 3.0);
  const PinholeIntrinsics cam{320, 320, 319.5, 239.5, 640, 480};
  const int per_line = 200;  // 100 m lines, 0.5 m apart along, 1.5 m between lines
  Survey s;
  for (int i = 0; i < n; ++i) {
    FootprintPose p;
    p.x_m = (i % per_line) * 0.5 + jitter(rng);
    p.y_m = (i / per_line) * 1.5 + jitter(rng);
    p.altitude_m = alt(rng);
    p.R_world_camera = NadirCameraRotation(head(rng), 0.02 * jitter(rng), 0.02 * jitter(rng));
    s.footprints.push_back(GroundFootprint(p, cam));
    s.positions.push_back({p.x_m, p.y_m});
  }
  return s;
}

void BM_FootprintGroundTruth(benchmark::State& state) {
  const int n = static_cast<int>(state.range(0));
  const Survey db = MakeSurvey(n, 1), q = MakeSurvey(n, 2);
  std::size_t pairs = 0;
  for (auto _ : state) {
    const auto g = BuildFootprintGroundTruth(db.footprints, q.footprints, 0.5);
    pairs = g.pairs.size();
    benchmark::DoNotOptimize(pairs);
  }
  state.counters["positive_pairs"] = static_cast<double>(pairs);
}
BENCHMARK(BM_FootprintGroundTruth)->Arg(10000)->Arg(100000)->Unit(benchmark::kMillisecond);

void BM_RadiusGroundTruth(benchmark::State& state) {
  const int n = static_cast<int>(state.range(0));
  const Survey db = MakeSurvey(n, 1), q = MakeSurvey(n, 2);
  for (auto _ : state) {
    const auto g = GroundTruth::Build(db.positions, q.positions, 2.0);
    benchmark::DoNotOptimize(g.NumPositivePairs());
  }
}
BENCHMARK(BM_RadiusGroundTruth)->Arg(10000)->Arg(100000)->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
