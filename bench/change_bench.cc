// Speed of the change stage on a 640x480 pair (the paper's working resolution):
// warp + IoU + SSIM, the full CompareRegisteredPair, the default change detector, the classical
// segmenter and the host-side SAM2 automatic-mask-generator loop around a fake decoder (model time
// excluded).
// Link: underloc_change benchmark::benchmark_main.
#include <benchmark/benchmark.h>

#include <cmath>
#include <opencv2/imgproc.hpp>
#include <random>

#include "underloc/change/amg.h"
#include "underloc/change/classical.h"
#include "underloc/change/compare.h"
#include "underloc/change/detect.h"

namespace {
using namespace underloc::change;

const cv::Size kSize(640, 480);

// A mild homography: 5 degrees, 1.05 scale, shift, slight perspective.
cv::Matx33d BenchH() {
  const double a = 5.0 * CV_PI / 180.0, s = 1.05;
  return cv::Matx33d(s * std::cos(a), -s * std::sin(a), 20, s * std::sin(a), s * std::cos(a), -15,
                     1e-5, 2e-5, 1);
}

cv::Mat Texture(uint64_t seed) {
  cv::RNG rng(seed);  // explicit seed, local generator
  cv::Mat img(kSize, CV_8UC3);
  rng.fill(img, cv::RNG::UNIFORM, 0, 255);
  cv::GaussianBlur(img, img, {0, 0}, 2.0);
  return img;
}

cv::Mat Blobs(uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_int_distribution<int> x(0, kSize.width - 1), y(0, kSize.height - 1), r(10, 60);
  cv::Mat m = cv::Mat::zeros(kSize, CV_8U);
  for (int i = 0; i < 25; ++i) cv::circle(m, {x(rng), y(rng)}, r(rng), 255, cv::FILLED);
  return m;
}

struct PairData {
  cv::Mat q = Texture(1), d = Texture(2);
  MaskPair masks{MasksFromBinary(Blobs(3), "q"), MasksFromBinary(Blobs(4), "d")};
  cv::Matx33d H = BenchH();
};

const PairData& Data() {
  static const PairData d;
  return d;
}

void BM_WarpMaskNearest(benchmark::State& st) {
  const auto& d = Data();
  for (auto _ : st) benchmark::DoNotOptimize(WarpNearest(d.masks.query.merged, d.H, kSize));
}
BENCHMARK(BM_WarpMaskNearest)->Unit(benchmark::kMillisecond);

void BM_MaskIou(benchmark::State& st) {
  const auto& d = Data();
  const cv::Mat w = WarpNearest(d.masks.query.merged, d.H, kSize);
  const cv::Mat o = WarpedFrameMask(kSize, d.H, kSize);
  for (auto _ : st) {
    benchmark::DoNotOptimize(MaskIou(w, d.masks.db.merged));
    benchmark::DoNotOptimize(MaskIou(w, d.masks.db.merged, o));
  }
}
BENCHMARK(BM_MaskIou)->Unit(benchmark::kMillisecond);

void BM_SsimGaussian(benchmark::State& st) {
  const auto& d = Data();
  cv::Mat a, b;
  cv::cvtColor(d.q, a, cv::COLOR_BGR2GRAY);
  cv::cvtColor(d.d, b, cv::COLOR_BGR2GRAY);
  const cv::Mat o = WarpedFrameMask(kSize, d.H, kSize);
  for (auto _ : st) benchmark::DoNotOptimize(Ssim(a, b, o, SsimOptions{}).mean);
}
BENCHMARK(BM_SsimGaussian)->Unit(benchmark::kMillisecond);

// Warp (masks, frame, image) + IoU (whole, overlap) + colour normalisation + SSIM + difference.
void BM_CompareRegisteredPair(benchmark::State& st) {
  const auto& d = Data();
  for (auto _ : st) {
    benchmark::DoNotOptimize(CompareRegisteredPair(d.q, d.d, d.H, d.masks, ChangeOptions{}).iou);
  }
}
BENCHMARK(BM_CompareRegisteredPair)->Unit(benchmark::kMillisecond);

// The default change detector alone on the warped pair; arguments = DetectOptions::refit_passes
// and norm_fit (0 auto, 1 database_on_query, 2 query_on_database).
void BM_DetectChange(benchmark::State& st) {
  const auto& d = Data();
  const cv::Mat warped = WarpLinear(d.q, d.H, kSize);
  const cv::Mat overlap = WarpedFrameMask(kSize, d.H, kSize);
  DetectOptions o;
  o.refit_passes = static_cast<int>(st.range(0));
  o.norm_fit = st.range(1) == 1   ? NormFit::kDatabaseOnQuery
               : st.range(1) == 2 ? NormFit::kQueryOnDatabase
                                  : NormFit::kAuto;
  for (auto _ : st) benchmark::DoNotOptimize(DetectChange(d.d, warped, overlap, o).changed_px);
}
BENCHMARK(BM_DetectChange)
    ->Args({0, 0})
    ->Args({1, 0})
    ->Args({1, 1})
    ->Args({1, 2})
    ->Unit(benchmark::kMillisecond);

void BM_CompareWithLabelMaps(benchmark::State& st) {
  const auto& d = Data();
  ClassTable t;
  t.classes = {{0, "sand", {}}, {1, "coral", {}}, {2, "algae", {}}};
  cv::Mat lq = cv::Mat::zeros(kSize, CV_16U), ld = lq.clone();
  lq.setTo(1, d.masks.query.merged);
  ld.setTo(2, d.masks.db.merged);
  MaskPair m{MasksFromLabels(lq, t, "q"), MasksFromLabels(ld, t, "d")};
  for (auto _ : st) {
    benchmark::DoNotOptimize(CompareRegisteredPair(d.q, d.d, d.H, m, ChangeOptions{}).iou);
  }
}
BENCHMARK(BM_CompareWithLabelMaps)->Unit(benchmark::kMillisecond);

void BM_ClassicalSegment(benchmark::State& st) {
  const auto& d = Data();
  for (auto _ : st) benchmark::DoNotOptimize(SegmentClassical(d.q, ClassicalOptions{}).merged);
}
BENCHMARK(BM_ClassicalSegment)->Unit(benchmark::kMillisecond);

// Host-side AMG loop: 32x32 points, 3 masks each at 640x480, a fake decoder returning a disc
// around each point (its own cost, filling 3 logit maps per point, is included).
struct Emb : ImageEmbedding {};
class DiscDecoder : public PromptDecoder {
 public:
  DecodedMasks Decode(const ImageEmbedding&, cv::Size size,
                      std::span<const cv::Point2f> pts) override {
    DecodedMasks out;
    for (const auto& p : pts) {
      for (int k = 0; k < 3; ++k) {
        cv::Mat l(size, CV_32F, cv::Scalar(-8.0f));
        cv::circle(l, cv::Point(cvRound(p.x), cvRound(p.y)), 6 + 6 * k, 8.0f, cv::FILLED);
        out.logits.push_back(l);
        out.iou_predictions.push_back(0.79f + 0.05f * k);
      }
    }
    return out;
  }
};
class EmbEncoder : public ImageEncoder {
 public:
  std::shared_ptr<const ImageEmbedding> Encode(const cv::Mat&) override {
    return std::make_shared<Emb>();
  }
};

void BM_AmgLoopFakeDecoder(benchmark::State& st) {
  const auto& d = Data();
  EmbEncoder enc;
  DiscDecoder dec;
  for (auto _ : st) benchmark::DoNotOptimize(GenerateMasks(enc, dec, d.q, AmgOptions{}).stats);
}
BENCHMARK(BM_AmgLoopFakeDecoder)->Unit(benchmark::kMillisecond)->Iterations(3);

}  // namespace
