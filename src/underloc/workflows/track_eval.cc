#include "underloc/workflows/track_eval.h"

#include <tuple>

#include "underloc/core/error.h"
#include "underloc/simulate/seafloor.h"

namespace underloc::workflows {
namespace {

cv::Mat MapClasses(const cv::Mat& labels, const std::vector<int>& lut) {
  cv::Mat out(labels.size(), CV_16U);
  for (int y = 0; y < labels.rows; ++y) {
    const uchar* in = labels.ptr<uchar>(y);
    auto* o = out.ptr<std::uint16_t>(y);
    for (int x = 0; x < labels.cols; ++x) {
      if (in[x] >= lut.size())
        throw Error("tracking truth: simulator class " + std::to_string(in[x]) +
                    " has no entry in the class mapping");
      o[x] = static_cast<std::uint16_t>(lut[in[x]]);
    }
  }
  return out;
}

}  // namespace

nlohmann::json TrackingVsTruth::ToJson() const {
  return {{"segmentation", segmentation.ToJson()},
          {"true_labels", true_labels.ToJson()},
          {"true_classes", true_classes.ToJson()}};
}

std::vector<int> SimulatorToClassicalClasses() { return {0, 1, 1, 1, 1, 1}; }

TrackingVsTruth ScoreTrackingVsSimulator(const simulate::SurveyTruth& truth,
                                         const std::string& db_image, int db_visit,
                                         const std::vector<std::pair<std::string, int>>& later,
                                         const std::vector<change::ChangeResult>& results,
                                         const change::TrackOptions& options,
                                         const std::vector<int>& truth_to_class) {
  if (later.size() != results.size() || results.empty())
    throw Error("tracking truth: one comparison per later visit is needed");
  const change::TrackResult predicted = change::TrackRegisteredVisits(results, options);
  const change::ClassTable& table = results.front().classes;
  cv::Mat valid = results.front().overlap.clone();
  for (const auto& r : results) cv::bitwise_and(valid, r.overlap, valid);

  // Truth: every visit's objects seen from the database image's pose, and the tracker on the true
  // class maps (the later ones brought into the database image by OUR registration).
  const auto on_true_maps = [&](const std::vector<int>& lut, const change::ClassTable& tab,
                                const change::TrackResult& pred) {
    std::vector<change::VisitRegions> objects;
    std::vector<cv::Mat> true_labels;
    std::vector<int> visits = {db_visit};
    for (const auto& [image, visit] : later) visits.push_back(visit);
    for (std::size_t k = 0; k < visits.size(); ++k) {
      const cv::Mat labels =
          MapClasses(simulate::TrueLabelsInImage(truth, db_image, visits[k]), lut);
      objects.push_back(
          change::RegionsFromInstances(simulate::TrueObjectsInImage(truth, db_image, visits[k]),
                                       labels, valid, tab, options, static_cast<int>(k)));
      if (k == 0) {
        true_labels.push_back(labels);
      } else {
        const cv::Mat own =
            MapClasses(simulate::TrueLabelsInImage(truth, later[k - 1].first, visits[k]), lut);
        true_labels.push_back(change::WarpNearest(own, results[k - 1].H_query_to_db, valid.size()));
      }
    }
    const change::TrackResult truth_tracks = change::TrackRegions(std::move(objects), options);
    return std::pair{change::ScoreTracking(pred, truth_tracks),
                     change::ScoreTracking(change::TrackRegions(true_labels, valid, tab, options),
                                           truth_tracks)};
  };
  TrackingVsTruth s;
  std::tie(s.segmentation, s.true_labels) = on_true_maps(truth_to_class, table, predicted);
  change::ClassTable full;
  const auto& names = simulate::LabelNames();
  std::vector<int> identity;
  for (std::size_t i = 0; i < names.size(); ++i) {
    full.classes.push_back({static_cast<int>(i), names[i], {0, 0, 0}});
    identity.push_back(static_cast<int>(i));
  }
  full.background_id = simulate::kSand;
  s.true_classes = on_true_maps(identity, full, predicted).second;
  return s;
}

}  // namespace underloc::workflows
