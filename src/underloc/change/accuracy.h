#pragma once
// Accuracy of detected change against a true change mask (e.g. the simulator's), counted over
// the pixels of a region (normally the overlap of the two fields of view: outside it nothing can
// be detected). Conventions for empty sets, so that no score is ever NaN:
//   precision = TP / (TP + FP); with no predicted change it is 1 when there is no true change
//               either, else 0 (`no_prediction` set);
//   recall    = TP / (TP + FN); with no true change it is 1 when nothing was predicted, else 0
//               (`no_truth` set);
//   F1        = 2 P R / (P + R), 0 when P + R = 0;
//   IoU       = TP / (TP + FP + FN), 1 when both are empty.
#include <cstdint>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "underloc/change/compare.h"

namespace underloc::change {

struct DetectionScores {
  int64_t tp = 0, fp = 0, fn = 0, tn = 0;  // pixels inside the region
  double precision = 1.0;
  double recall = 1.0;
  double f1 = 1.0;
  double iou = 1.0;
  bool no_prediction = true;  // no pixel predicted changed
  bool no_truth = true;       // no pixel truly changed

  // Adds another pair's counts and recomputes the scores (pixel-pooled over a data set).
  void Add(const DetectionScores& other);
  void Recompute();
};

// predicted, truth: CV_8U, nonzero = changed; region: CV_8U, nonzero = counted (empty = all).
DetectionScores ScoreChangeDetection(const cv::Mat& predicted, const cv::Mat& truth,
                                     const cv::Mat& region = cv::Mat());

nlohmann::json DetectionScoresToJson(const DetectionScores& s);

// Scores of every change detector a ChangeResult carries, against a true change mask given in
// DATABASE-image pixels (CV_8U, nonzero = changed), counted inside r.overlap:
//   "default"   the default change detector (r.detected, detect.h)
//   "mask_xor"  merged masks disagree (r.changed_mask; the paper's IoU made pixel-wise)
//   "labels"    class differs (r.label_changed_mask; only when both sides had label maps)
//   "ssim"      local SSIM below ChangeOptions::ssim_change_thresh (r.ssim_changed_mask)
//   "photometric" |grey difference| above ChangeOptions::diff_change_thresh
struct MethodScores {
  std::string method;
  DetectionScores scores;
};
std::vector<MethodScores> ScoreChangeMethods(const ChangeResult& r, const cv::Mat& true_change_db);

}  // namespace underloc::change
