#include "underloc/change/accuracy.h"

#include "underloc/core/error.h"

namespace underloc::change {

void DetectionScores::Recompute() {
  no_prediction = tp + fp == 0;
  no_truth = tp + fn == 0;
  precision = no_prediction ? (no_truth ? 1.0 : 0.0) : static_cast<double>(tp) / (tp + fp);
  recall = no_truth ? (no_prediction ? 1.0 : 0.0) : static_cast<double>(tp) / (tp + fn);
  f1 = precision + recall > 0.0 ? 2.0 * precision * recall / (precision + recall) : 0.0;
  const int64_t u = tp + fp + fn;
  iou = u == 0 ? 1.0 : static_cast<double>(tp) / u;
}

void DetectionScores::Add(const DetectionScores& o) {
  tp += o.tp;
  fp += o.fp;
  fn += o.fn;
  tn += o.tn;
  Recompute();
}

DetectionScores ScoreChangeDetection(const cv::Mat& predicted, const cv::Mat& truth,
                                     const cv::Mat& region) {
  if (predicted.size() != truth.size() || predicted.type() != CV_8U || truth.type() != CV_8U) {
    throw Error("ScoreChangeDetection: predicted and true masks must be CV_8U of the same size");
  }
  if (!region.empty() && (region.size() != truth.size() || region.type() != CV_8U)) {
    throw Error("ScoreChangeDetection: region must be CV_8U of the masks' size");
  }
  DetectionScores s;
  for (int y = 0; y < truth.rows; ++y) {
    const uchar* p = predicted.ptr<uchar>(y);
    const uchar* t = truth.ptr<uchar>(y);
    const uchar* r = region.empty() ? nullptr : region.ptr<uchar>(y);
    for (int x = 0; x < truth.cols; ++x) {
      if (r && !r[x]) continue;
      const bool pp = p[x] != 0, tt = t[x] != 0;
      if (pp && tt) {
        ++s.tp;
      } else if (pp) {
        ++s.fp;
      } else if (tt) {
        ++s.fn;
      } else {
        ++s.tn;
      }
    }
  }
  s.Recompute();
  return s;
}

nlohmann::json DetectionScoresToJson(const DetectionScores& s) {
  return {{"tp", s.tp},
          {"fp", s.fp},
          {"fn", s.fn},
          {"tn", s.tn},
          {"precision", s.precision},
          {"recall", s.recall},
          {"f1", s.f1},
          {"iou", s.iou},
          {"no_prediction", s.no_prediction},
          {"no_truth", s.no_truth}};
}

std::vector<MethodScores> ScoreChangeMethods(const ChangeResult& r, const cv::Mat& true_change_db) {
  if (true_change_db.size() != r.db_size) {
    throw Error("ScoreChangeMethods: the true change mask is not the database image's size");
  }
  std::vector<MethodScores> out;
  out.push_back({"default", ScoreChangeDetection(r.detected.changed, true_change_db, r.overlap)});
  out.push_back({"mask_xor", ScoreChangeDetection(r.changed_mask, true_change_db, r.overlap)});
  if (r.has_classes) {
    out.push_back(
        {"labels", ScoreChangeDetection(r.label_changed_mask, true_change_db, r.overlap)});
  }
  out.push_back({"ssim", ScoreChangeDetection(r.ssim_changed_mask, true_change_db, r.overlap)});
  out.push_back(
      {"photometric", ScoreChangeDetection(r.diff_changed_mask, true_change_db, r.overlap)});
  return out;
}

}  // namespace underloc::change
