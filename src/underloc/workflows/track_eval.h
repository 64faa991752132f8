#pragma once
// Region tracking scored against the simulator's known objects (its rocks, algae patches and
// colonies keep one id in every visit, truth/visit_<v>/objects.png).
//
//   TrackingVsTruth s = ScoreTrackingVsSimulator(truth, db_image, 1, {{query, 2}}, {cr}, {});
//   s.segmentation;   // the tracker on the segmenter's labels (ChangeResult), our registration
//   s.true_labels;    // the tracker on the true class maps, warped with our registration
//
// Truth: the objects of every visit seen from the database image's pose (exact), cut to the pixels
// every comparison saw, classes mapped to the segmenter's table by `truth_to_class`; events come
// from object identity (change/regions.h ScoreTracking). "true_labels" separates the tracker's own
// errors (touching objects of one class merge into one region, for instance) from the
// segmenter's; "true_classes" does the same with every simulator class kept apart.
#include <string>
#include <utility>
#include <vector>

#include "underloc/change/compare.h"
#include "underloc/change/regions.h"
#include "underloc/simulate/truth.h"

namespace underloc::workflows {

struct TrackingVsTruth {
  change::TrackingScores segmentation;
  change::TrackingScores true_labels;
  // The tracker on the true maps of all the simulator's classes (sand, rock, colony, algae,
  // bleached, rubble): what a class-aware segmenter could reach at best.
  change::TrackingScores true_classes;
  nlohmann::json ToJson() const;
};

// The simulator's classes (simulate::Label) mapped to the classical segmenter's two classes:
// sand -> background (0), everything else -> structure (1).
std::vector<int> SimulatorToClassicalClasses();

// `later`: (image, visit) of each later visit, with results[k] its comparison with `db_image`
// (ChangeResult with class labels). Throws underloc::Error when the survey has no object ids.
TrackingVsTruth ScoreTrackingVsSimulator(
    const simulate::SurveyTruth& truth, const std::string& db_image, int db_visit,
    const std::vector<std::pair<std::string, int>>& later,
    const std::vector<change::ChangeResult>& results, const change::TrackOptions& options,
    const std::vector<int>& truth_to_class = SimulatorToClassicalClasses());

}  // namespace underloc::workflows
