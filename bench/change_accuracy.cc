// Accuracy of the default change detector (change/detect.h) on `underloc demo` outputs, pair by
// pair, against the simulator's exact change masks: what `summary.json` ->
// change_detection_vs_truth.default pools, without the demo's segmentation of every image.
//
//   build/bench/bench_change_accuracy [--pairs N] [--true-h] [--options JSON] [--rows]
//                                     [--dump OUT_DIR [--crop X,Y,W,H]] DEMO_DIR...
//
// Each DEMO_DIR is the --out of `underloc demo` (DIR/survey, DIR/report/query/homographies.json).
// The first N (20, the demo's --change-pairs default) accepted pairs are scored: the query warped
// into the database image with the pipeline's H (or the exact H with --true-h), DetectChange with
// the default options changed by the keys of --options (DetectOptions::FromJson), scored inside
// the overlap against TrueChangeMaskInImage(visit 2). --rows prints one line per pair.
// Output: one line per DEMO_DIR with the pixel-pooled precision, recall, F1 and IoU, and the mean
// F1 over the DEMO_DIRs. --dump writes per pair OUT_DIR/<demo>_<pair>.png: the database image,
// the warped query, the normalised one and the detection against the truth (green TP, red FP,
// blue FN); --crop shows that rectangle of each, twice enlarged.
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <string>
#include <vector>

#include "underloc/change/accuracy.h"
#include "underloc/change/compare.h"
#include "underloc/change/detect.h"
#include "underloc/core/error.h"
#include "underloc/core/fs.h"
#include "underloc/simulate/truth.h"

namespace fs = std::filesystem;
using namespace underloc;

namespace {

// Where the errors lie, over all pairs: false alarms within 3 / 6 px of a true change, misses
// within 3 px of unchanged pixels (the border of a true change).
struct ErrorPlaces {
  int64_t fp = 0, fp3 = 0, fp6 = 0, fn = 0, fn3 = 0;
};

cv::Matx33d Homography(const nlohmann::json& nine) {
  cv::Matx33d H;
  for (int i = 0; i < 9; ++i) H.val[i] = nine.at(i).get<double>();
  return H;
}

cv::Mat Load(const fs::path& p) {
  cv::Mat m = cv::imread(p.string(), cv::IMREAD_COLOR);
  if (m.empty()) throw Error("cannot read image " + p.string());
  return m;
}

// Database image | warped query | normalised query | outcome (green TP, red FP, blue FN over the
// grey image).
void Dump(const fs::path& file, const cv::Mat& db, const cv::Mat& warped,
          const change::DetectResult& d, const cv::Mat& truth, const cv::Mat& overlap,
          const cv::Rect& crop) {
  cv::Mat grey, outcome;
  cv::cvtColor(db, grey, cv::COLOR_BGR2GRAY);
  cv::cvtColor(grey, outcome, cv::COLOR_GRAY2BGR);
  outcome.setTo(cv::Scalar(0, 200, 0), (d.changed != 0) & (truth != 0));
  outcome.setTo(cv::Scalar(0, 0, 230), (d.changed != 0) & (truth == 0));
  outcome.setTo(cv::Scalar(230, 0, 0), (d.changed == 0) & (truth != 0) & (overlap != 0));
  std::vector<cv::Mat> panels{db, warped, d.query_normalised, outcome};
  if (crop.area() > 0)
    for (auto& p : panels)
      cv::resize(p(crop & cv::Rect(0, 0, db.cols, db.rows)), p, {}, 2, 2, cv::INTER_NEAREST);
  cv::Mat row;
  cv::hconcat(panels, row);
  cv::imwrite(file.string(), row);
}

change::DetectionScores ScoreDir(const fs::path& dir, int pairs, bool true_h,
                                 const change::DetectOptions& o, bool rows, const fs::path& dump,
                                 const cv::Rect& crop, ErrorPlaces& places) {
  const fs::path survey = dir / "survey";
  const auto truth = simulate::LoadSurveyTruth(survey);
  const auto hom = ReadJsonFile(dir / "report" / "query" / "homographies.json");
  change::DetectionScores pooled;
  int n = 0;
  for (const auto& p : hom.at("pairs")) {
    if (n >= pairs) break;
    const std::string qname = "visit_2/" + p.at("query").get<std::string>();
    const std::string dname = "visit_1/" + p.at("db").get<std::string>();
    const cv::Mat qb = Load(survey / qname), db = Load(survey / dname);
    const cv::Matx33d H =
        true_h ? simulate::TrueHomography(truth, qname, dname) : Homography(p.at("H"));
    const cv::Mat warped = change::WarpLinear(qb, H, db.size());
    const cv::Mat overlap = change::WarpedFrameMask(qb.size(), H, db.size());
    const auto d = change::DetectChange(db, warped, overlap, o);
    const cv::Mat true_change = simulate::TrueChangeMaskInImage(truth, dname, 2);
    const auto s = change::ScoreChangeDetection(d.changed, true_change, overlap);
    {
      cv::Mat dist_to_true, dist_to_unchanged;
      cv::distanceTransform(true_change == 0, dist_to_true, cv::DIST_L2, 3);
      cv::distanceTransform(true_change != 0, dist_to_unchanged, cv::DIST_L2, 3);
      const cv::Mat fp = (d.changed != 0) & (true_change == 0) & (overlap != 0);
      const cv::Mat fn = (d.changed == 0) & (true_change != 0) & (overlap != 0);
      places.fp += cv::countNonZero(fp);
      places.fp3 += cv::countNonZero(fp & (dist_to_true <= 3));
      places.fp6 += cv::countNonZero(fp & (dist_to_true <= 6));
      places.fn += cv::countNonZero(fn);
      places.fn3 += cv::countNonZero(fn & (dist_to_unchanged <= 3));
    }
    if (rows)
      std::printf(
          "  %-28s %-22s P %.3f R %.3f F1 %.3f  true %7lld  fp %6lld  fn %6lld  thr %.2f  fit %s "
          "contrast %.2f\n",
          qname.c_str(), dname.c_str(), s.precision, s.recall, s.f1,
          static_cast<long long>(s.tp + s.fn), static_cast<long long>(s.fp),
          static_cast<long long>(s.fn), d.threshold_high, change::NormFitName(d.norm_fit).c_str(),
          d.contrast_ratio);
    if (!dump.empty())
      Dump(dump / (dir.filename().string() + "_" + std::to_string(n) + ".png"), db, warped, d,
           true_change, overlap, crop);
    pooled.Add(s);
    ++n;
  }
  return pooled;
}

}  // namespace

int main(int argc, char** argv) {
  int pairs = 20;
  bool true_h = false, rows = false;
  nlohmann::json options = nlohmann::json::object();
  std::vector<fs::path> dirs;
  fs::path dump;
  cv::Rect crop;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--pairs" && i + 1 < argc) {
      pairs = std::atoi(argv[++i]);
    } else if (a == "--true-h") {
      true_h = true;
    } else if (a == "--dump" && i + 1 < argc) {
      dump = argv[++i];
      fs::create_directories(dump);
    } else if (a == "--crop" && i + 1 < argc) {
      std::sscanf(argv[++i], "%d,%d,%d,%d", &crop.x, &crop.y, &crop.width, &crop.height);
    } else if (a == "--rows") {
      rows = true;
    } else if (a == "--options" && i + 1 < argc) {
      options = nlohmann::json::parse(argv[++i]);
    } else if (!a.empty() && a[0] == '-') {
      std::fprintf(stderr, "unknown flag %s\n", a.c_str());
      return 2;
    } else {
      dirs.emplace_back(a);
    }
  }
  try {
    const auto o = change::DetectOptions::FromJson(options);
    double sum_f1 = 0;
    ErrorPlaces places;
    for (const auto& dir : dirs) {
      const auto s = ScoreDir(dir, pairs, true_h, o, rows, dump, crop, places);
      std::printf("%-24s P %.3f R %.3f F1 %.3f IoU %.3f\n", dir.filename().c_str(), s.precision,
                  s.recall, s.f1, s.iou);
      sum_f1 += s.f1;
    }
    std::printf(
        "false alarms %lld: %.2f within 3 px of a true change, %.2f within 6 px; misses "
        "%lld: %.2f within 3 px of its border\n",
        static_cast<long long>(places.fp), places.fp3 / std::max(1.0, 1.0 * places.fp),
        places.fp6 / std::max(1.0, 1.0 * places.fp), static_cast<long long>(places.fn),
        places.fn3 / std::max(1.0, 1.0 * places.fn));
    if (!dirs.empty()) std::printf("mean F1 %.3f over %zu\n", sum_f1 / dirs.size(), dirs.size());
  } catch (const std::exception& e) {
    std::fprintf(stderr, "error: %s\n", e.what());
    return 1;
  }
  return 0;
}
