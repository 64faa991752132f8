#include "underloc/change/amg.h"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <opencv2/imgproc.hpp>
#include <string>

#include "underloc/core/error.h"

namespace underloc::change {

void AmgOptions::Check() const {
  auto fail = [](const std::string& m) { throw OptionError("AmgOptions." + m); };
  if (points_per_side < 1 || points_per_side > 1024) fail("points_per_side must be in 1..1024");
  if (points_per_batch < 1) fail("points_per_batch must be >= 1");
  if (!(pred_iou_thresh >= 0.0 && pred_iou_thresh <= 1.0))
    fail("pred_iou_thresh must be in [0, 1]");
  if (!(stability_score_thresh >= 0.0 && stability_score_thresh <= 1.0)) {
    fail("stability_score_thresh must be in [0, 1]");
  }
  if (!(stability_score_offset >= 0.0)) fail("stability_score_offset must be >= 0");
  if (!std::isfinite(mask_threshold)) fail("mask_threshold must be finite");
  if (!(box_nms_thresh > 0.0 && box_nms_thresh <= 1.0)) fail("box_nms_thresh must be in (0, 1]");
  if (crop_n_layers != 0) fail("crop_n_layers: only 0 (no crops) is implemented");
  if (min_mask_region_area < 0) fail("min_mask_region_area must be >= 0");
}

std::vector<cv::Point2f> AmgPointGrid(int points_per_side, cv::Size image_size) {
  std::vector<cv::Point2f> pts;
  pts.reserve(static_cast<std::size_t>(points_per_side) * points_per_side);
  // SAM2 build_point_grid: offset 1/(2n), linspace(offset, 1 - offset, n); x varies fastest.
  for (int j = 0; j < points_per_side; ++j) {
    for (int i = 0; i < points_per_side; ++i) {
      const double fx = (i + 0.5) / points_per_side;
      const double fy = (j + 0.5) / points_per_side;
      pts.emplace_back(static_cast<float>(fx * image_size.width),
                       static_cast<float>(fy * image_size.height));
    }
  }
  return pts;
}

float StabilityScore(const cv::Mat& logits, double mask_threshold, double offset) {
  CV_Assert(logits.type() == CV_32F);
  // One pass, in float as SAM2's tensors: count logits above thr + offset and above thr - offset.
  const float hi = static_cast<float>(mask_threshold + offset);
  const float lo = static_cast<float>(mask_threshold - offset);
  int64_t inter = 0, uni = 0;
  for (int y = 0; y < logits.rows; ++y) {
    const float* p = logits.ptr<float>(y);
    int i = 0, u = 0;
    for (int x = 0; x < logits.cols; ++x) {
      i += p[x] > hi;
      u += p[x] > lo;
    }
    inter += i;
    uni += u;
  }
  if (uni == 0) return 0.0f;
  return static_cast<float>(static_cast<double>(inter) / static_cast<double>(uni));
}

cv::Rect2i MaskBox(const cv::Mat& mask) {
  CV_Assert(mask.type() == CV_8U);
  const cv::Rect r = cv::boundingRect(mask);  // nonzero pixels; width = max - min + 1
  if (r.width <= 0 || r.height <= 0) return {0, 0, 0, 0};
  return {r.x, r.y, r.width - 1, r.height - 1};
}

double BoxIou(const cv::Rect2i& a, const cv::Rect2i& b) {
  const double ix = std::max(0, std::min(a.x + a.width, b.x + b.width) - std::max(a.x, b.x));
  const double iy = std::max(0, std::min(a.y + a.height, b.y + b.height) - std::max(a.y, b.y));
  const double inter = ix * iy;
  const double uni = static_cast<double>(a.area()) + b.area() - inter;
  return uni > 0.0 ? inter / uni : 0.0;
}

std::vector<int> BoxNms(const std::vector<cv::Rect2i>& boxes, const std::vector<float>& scores,
                        double iou_thresh) {
  CV_Assert(boxes.size() == scores.size());
  std::vector<int> order(boxes.size());
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(), [&](int a, int b) { return scores[a] > scores[b]; });
  std::vector<int> keep;
  std::vector<char> removed(boxes.size(), 0);
  for (std::size_t k = 0; k < order.size(); ++k) {
    const int i = order[k];
    if (removed[i]) continue;
    keep.push_back(i);
    for (std::size_t l = k + 1; l < order.size(); ++l) {
      const int j = order[l];
      if (!removed[j] && BoxIou(boxes[i], boxes[j]) > iou_thresh) removed[j] = 1;
    }
  }
  return keep;
}

bool RemoveSmallRegions(cv::Mat& mask, int area_thresh, bool holes) {
  CV_Assert(mask.type() == CV_8U);
  cv::Mat working = holes ? (mask == 0) : (mask != 0);
  cv::Mat labels, stats, centroids;
  const int n = cv::connectedComponentsWithStats(working, labels, stats, centroids, 8, CV_32S);
  std::vector<char> small(n, 0);
  bool any_small = false;
  int largest = -1, largest_area = -1;
  for (int i = 1; i < n; ++i) {
    const int a = stats.at<int>(i, cv::CC_STAT_AREA);
    if (a < area_thresh) {
      small[i] = 1;
      any_small = true;
    }
    if (a > largest_area) {
      largest_area = a;
      largest = i;
    }
  }
  if (!any_small) return false;
  // Labels whose pixels end up foreground.
  std::vector<char> fg(n, 0);
  if (holes) {
    fg[0] = 1;  // label 0 of the inverted mask is the original foreground
    for (int i = 1; i < n; ++i) fg[i] = small[i];
  } else {
    bool any = false;
    for (int i = 1; i < n; ++i) {
      fg[i] = !small[i];
      any = any || fg[i];
    }
    if (!any && largest > 0) fg[largest] = 1;  // all islands small: keep the largest
  }
  for (int y = 0; y < mask.rows; ++y) {
    const int* l = labels.ptr<int>(y);
    uchar* m = mask.ptr<uchar>(y);
    for (int x = 0; x < mask.cols; ++x) m[x] = fg[l[x]] ? 255 : 0;
  }
  return true;
}

AmgResult GenerateMasksFromEmbedding(PromptDecoder& decoder, const ImageEmbedding& embedding,
                                     cv::Size image_size, const AmgOptions& options) {
  options.Check();
  if (image_size.empty()) throw Error("GenerateMasks: empty image");
  AmgResult result;
  AmgStats& st = result.stats;
  const std::vector<cv::Point2f> grid = AmgPointGrid(options.points_per_side, image_size);
  st.prompts = static_cast<int>(grid.size());

  std::vector<AmgInstance> cand;
  for (std::size_t start = 0; start < grid.size(); start += options.points_per_batch) {
    const std::size_t n = std::min<std::size_t>(options.points_per_batch, grid.size() - start);
    std::span<const cv::Point2f> batch(grid.data() + start, n);
    DecodedMasks out = decoder.Decode(embedding, image_size, batch);
    ++st.decoder_calls;
    const std::size_t expected = n * static_cast<std::size_t>(out.masks_per_point);
    if (out.masks_per_point < 1 || out.logits.size() != expected ||
        out.iou_predictions.size() != expected) {
      throw Error("PromptDecoder returned " + std::to_string(out.logits.size()) + " masks and " +
                  std::to_string(out.iou_predictions.size()) + " IoU predictions for " +
                  std::to_string(n) + " points x " + std::to_string(out.masks_per_point) +
                  " masks per point");
    }
    for (std::size_t k = 0; k < expected; ++k) {
      const cv::Mat& logit = out.logits[k];
      if (logit.type() != CV_32F || logit.size() != image_size) {
        throw Error("PromptDecoder mask " + std::to_string(k) + " is not CV_32F at the image size");
      }
      ++st.candidates;
      const float iou = out.iou_predictions[k];
      // Compared in float32 as SAM2's torch tensors are (0.8f is not > 0.8f).
      if (!(iou > static_cast<float>(options.pred_iou_thresh))) {
        ++st.removed_pred_iou;
        continue;
      }
      const float stab =
          StabilityScore(logit, options.mask_threshold, options.stability_score_offset);
      if (!(stab >= static_cast<float>(options.stability_score_thresh))) {
        ++st.removed_stability;
        continue;
      }
      AmgInstance inst;
      inst.mask = logit > options.mask_threshold;
      inst.predicted_iou = iou;
      inst.stability = stab;
      inst.box = MaskBox(inst.mask);
      inst.point = batch[k / out.masks_per_point];
      inst.area_px = cv::countNonZero(inst.mask);
      cand.push_back(std::move(inst));
    }
  }

  auto nms = [&](std::vector<AmgInstance>& v, const std::vector<float>& scores) {
    std::vector<cv::Rect2i> boxes;
    for (const auto& c : v) boxes.push_back(c.box);
    const std::vector<int> keep = BoxNms(boxes, scores, options.box_nms_thresh);
    std::vector<AmgInstance> kept;
    for (int i : keep) kept.push_back(std::move(v[i]));
    const int removed = static_cast<int>(v.size() - kept.size());
    v = std::move(kept);
    return removed;
  };
  {
    std::vector<float> scores;
    for (const auto& c : cand) scores.push_back(c.predicted_iou);
    st.removed_nms = nms(cand, scores);
  }
  if (options.min_mask_region_area > 0 && !cand.empty()) {
    std::vector<float> scores;
    for (auto& c : cand) {
      const bool changed_holes = RemoveSmallRegions(c.mask, options.min_mask_region_area, true);
      const bool changed_islands = RemoveSmallRegions(c.mask, options.min_mask_region_area, false);
      const bool unchanged = !changed_holes && !changed_islands;
      if (!unchanged) {
        c.box = MaskBox(c.mask);
        c.area_px = cv::countNonZero(c.mask);
      }
      scores.push_back(unchanged ? 1.0f : 0.0f);
    }
    st.removed_postprocess_nms = nms(cand, scores);
    std::stable_sort(cand.begin(), cand.end(), [](const AmgInstance& a, const AmgInstance& b) {
      return a.predicted_iou > b.predicted_iou;
    });
  }
  st.kept = static_cast<int>(cand.size());
  result.instances = std::move(cand);
  return result;
}

AmgResult GenerateMasks(ImageEncoder& encoder, PromptDecoder& decoder, const cv::Mat& bgr,
                        const AmgOptions& options) {
  options.Check();
  if (bgr.empty()) throw Error("GenerateMasks: empty image");
  const std::shared_ptr<const ImageEmbedding> emb = encoder.Encode(bgr);
  if (!emb) throw Error("ImageEncoder returned no embedding");
  return GenerateMasksFromEmbedding(decoder, *emb, bgr.size(), options);
}

ImageMasks AmgToImageMasks(const AmgResult& result, cv::Size image_size) {
  ImageMasks m;
  m.merged = cv::Mat::zeros(image_size, CV_8U);
  m.instances = cv::Mat::zeros(image_size, CV_16U);
  if (result.instances.size() > 65535) throw Error("more than 65535 SAM2 instances");
  std::vector<int> order(result.instances.size());
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(), [&](int a, int b) {
    return result.instances[a].area_px > result.instances[b].area_px;
  });
  for (int i : order) {
    const AmgInstance& inst = result.instances[i];
    m.instances.setTo(cv::Scalar(i + 1), inst.mask);
    m.merged.setTo(cv::Scalar(255), inst.mask);
  }
  for (const auto& inst : result.instances) m.instance_scores.push_back(inst.predicted_iou);
  m.source = "sam2:amg";
  return m;
}

}  // namespace underloc::change
