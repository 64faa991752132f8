#pragma once
// Region tracking over visits, TagLab's model of change: the connected regions of each class are
// the colonies (or patches) of one visit; regions of two visits are matched when they share a
// class and overlap, and every match group is labelled
//   born    a region of the later visit that matches nothing earlier
//   dead    a region of the earlier visit that matches nothing later
//   grow    one to one, area ratio later / earlier >  same_ratio
//   shrink  one to one, area ratio later / earlier <  1 / same_ratio
//   same    one to one, area ratio within [1 / same_ratio, same_ratio]
//   split   one earlier region matches several later ones
//   fuse    several earlier regions match one (or several) later ones
// Two regions match when they share a class and their intersection is at least `min_overlap`
// times the smaller one's area (TagLab's rule, 0.6 by default).
//
//   std::vector<cv::Mat> labels = {db_labels, query_labels_warped};   // all in ONE pixel frame
//   TrackResult t = TrackRegions(labels, overlap, table, TrackOptions{});
//   t.visits[1].regions[k].track;     // the track id it shares with its predecessor
//   t.transitions;                    // one row per match group, visit to next visit
//
// Frame: every label map is in the reference image's pixels (normally the database image, with
// the later visits warped into it by their H, change/compare.h). Regions are cut to `valid`, the
// pixels every visit saw (what the overlap of all visits covers): a region that reaches the edge
// of `valid` is flagged `touches_edge`, its area (and so grow/shrink) may be cut by the frame.
//
// Tracks: the regions of the first visit start tracks 1..n. A one-to-one successor keeps its
// predecessor's track; of a split, the later region with the largest intersection keeps it and
// the others start new tracks (parent recorded); of a fuse, the later region takes the track of
// its earlier region with the largest intersection; a born region starts a new track. Tracks
// persist over any number of visits. Deterministic.
#include <cstdint>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "underloc/change/compare.h"
#include "underloc/change/masks.h"

namespace underloc::change {

enum class RegionLabel { kBorn, kDead, kGrow, kShrink, kSame, kSplit, kFuse };
std::string RegionLabelName(RegionLabel label);
RegionLabel ParseRegionLabel(const std::string& name);  // "born" | "dead" | ... | "fuse"
// Every label, in the order above.
const std::vector<RegionLabel>& AllRegionLabels();

struct TrackOptions {
  double min_overlap = 0.6;    // share of the smaller region two regions must share, (0, 1]
  double same_ratio = 1.05;    // area ratios within [1 / same_ratio, same_ratio] are "same", > 1
  int64_t min_region_px = 50;  // connected regions smaller than this are ignored, >= 1
  int connectivity = 8;        // pixel connectivity of a region, 4 or 8
  // Classes tracked (ids of the class table); empty = every class except the background.
  std::vector<int> classes = {};
  // Ground sampling of the reference image, metres per pixel (0 = unknown: areas in pixels only).
  double gsd_m_per_px = 0;

  void Check() const;
  nlohmann::json ToJson() const;
  // Inverse of ToJson: missing keys keep the defaults, wrong types throw naming the field.
  static TrackOptions FromJson(const nlohmann::json& j);
};

struct Region {
  int visit = 0;     // 0-based index of the visit in the sequence given to TrackRegions
  int id = 0;        // 1.. within its visit (the value in VisitRegions::ids)
  int class_id = 0;  // class of the table
  int64_t area_px = 0;
  cv::Point2d centroid;       // reference-image pixels
  cv::Rect bbox;              // reference-image pixels
  bool touches_edge = false;  // reaches the edge of `valid` or of the image
  int track = 0;              // track id (1..), shared with its predecessor
  int parent_track = 0;       // of a region split off another track: that track (else 0)
  int instance = 0;           // instance id it was made from (RegionsFromInstances), else 0
  // How the region came from the previous visit (born, grow, shrink, same, split, fuse; the first
  // visit's regions have none: `has_label` false) and what became of it in the next visit (dead,
  // or the label of the group it is in; `has_next` false for the last visit).
  bool has_label = false, has_next = false;
  RegionLabel label = RegionLabel::kBorn, next = RegionLabel::kDead;
};

struct VisitRegions {
  cv::Mat ids;                  // CV_32S region ids (0 = no tracked region), reference pixels
  std::vector<Region> regions;  // regions[id - 1]
};

struct Transition {
  int from_visit = 0, to_visit = 0;  // 0-based visits (to_visit = from_visit + 1)
  RegionLabel label = RegionLabel::kSame;
  int class_id = 0;
  std::vector<int> before, after;                 // region ids in each visit (ascending)
  int64_t area_before_px = 0, area_after_px = 0;  // summed over the group
  int track = 0;                                  // track of the group's first region
  bool touches_edge = false;                      // any region of the group does
};

struct TrackResult {
  TrackOptions options;
  std::vector<VisitRegions> visits;
  std::vector<Transition> transitions;  // by from_visit, then by first region id
  int num_tracks = 0;
  // Count of each label over all transitions, keyed by RegionLabelName.
  nlohmann::json Counts() const;
};

// Connected regions of each tracked class of `labels` (CV_16U or CV_8U class ids) inside `valid`
// (CV_8U nonzero; empty = whole image). Throws underloc::Error when sizes differ.
VisitRegions ExtractRegions(const cv::Mat& labels, const cv::Mat& valid, const ClassTable& table,
                            const TrackOptions& options, int visit = 0);

// Regions given as instances (CV_16U or CV_32S ids, 0 = none; e.g. known objects): each instance
// inside `valid` is one region, of the class most of its pixels have in `labels`.
VisitRegions RegionsFromInstances(const cv::Mat& instances, const cv::Mat& labels,
                                  const cv::Mat& valid, const ClassTable& table,
                                  const TrackOptions& options, int visit = 0);

// Matches the regions of two consecutive visits and labels every group (sets `label` on b's
// regions and `next` on a's; tracks are not assigned here). Regions made from instances on both
// sides (known objects) match by identity: same instance id and class; others by overlap.
std::vector<Transition> MatchRegions(VisitRegions& a, VisitRegions& b, const TrackOptions& options);

// Tracks regions over visits: labels[v] is visit v's class map in the reference frame; `valid`
// the pixels every visit saw. Throws underloc::Error on fewer than 2 visits or mismatched sizes.
TrackResult TrackRegions(const std::vector<cv::Mat>& labels, const cv::Mat& valid,
                         const ClassTable& table, const TrackOptions& options);
// The same over regions already extracted (e.g. RegionsFromInstances).
TrackResult TrackRegions(std::vector<VisitRegions> visits, const TrackOptions& options);

// Tracks over the visits of one place registered into one database image: visit 0 is the
// database image (its labels), visit k the query of results[k - 1] warped into it. All results must
// share the database image and have label maps (has_classes) of one class table; `valid` is the
// intersection of their overlaps. Throws underloc::Error otherwise.
TrackResult TrackRegisteredVisits(const std::vector<ChangeResult>& results,
                                  const TrackOptions& options);

// Outlines of the regions of `visit` drawn on a copy of `bgr` (reference image), coloured by their
// label from the previous visit, plus the previous visit's regions that died (drawn in the dead
// colour). Colours (BGR) come from RegionLabelColour.
cv::Mat DrawRegionLabels(const cv::Mat& bgr, const TrackResult& t, int visit);
cv::Scalar RegionLabelColour(RegionLabel label);

// Reference-image pixel -> map coordinates of a nadir image centred on (easting, northing) with
// image-up at compass `heading_deg` (clockwise from north) and `gsd_m_per_px` metres per pixel.
cv::Matx33d NadirPixelToMap(cv::Size image, double easting, double northing, double heading_deg,
                            double gsd_m_per_px);

// One row per region and visit: visit,region,track,parent_track,class,label,next,area_px,area_cm2,
// centroid_x,centroid_y,bbox_x,bbox_y,bbox_w,bbox_h,touches_edge. `visit_names` name the visits
// (one per visit; empty = "0", "1", ...); class names come from `table`.
std::string RegionsCsv(const TrackResult& t, const ClassTable& table,
                       const std::vector<std::string>& visit_names = {});
// One row per transition: from_visit,to_visit,label,class,track,before,after (ids joined by
// ';'),area_before_px,area_after_px,area_ratio,area_before_cm2,area_after_cm2,touches_edge.
std::string TransitionsCsv(const TrackResult& t, const ClassTable& table,
                           const std::vector<std::string>& visit_names = {});

// Outlines of every region as a GeoJSON FeatureCollection. `pixel_to_map` maps a reference-image
// pixel (x, y, 1) to map coordinates (e.g. UTM easting/northing, or local metres); `crs` names them
// (written as the collection's "crs" member, e.g. "EPSG:32652"; empty: none). Properties: visit,
// region, track, class, label, next, area_px, area_cm2.
nlohmann::json RegionsGeoJson(const TrackResult& t, const ClassTable& table,
                              const cv::Matx33d& pixel_to_map, const std::string& crs = "",
                              const std::vector<std::string>& visit_names = {});

// Scores of the tracker's labels against the truth of known objects. An event is a region with a
// label in a pair of consecutive visits: a region of the later visit with its label (born, grow,
// shrink, same, split, fuse), or a region of the earlier visit that died.
struct LabelScore {
  int64_t predicted = 0;             // predicted events with the label
  int64_t predicted_correct = 0;     // of those, on a true object whose event has the label
  int64_t truth = 0;                 // true events with the label
  int64_t truth_found = 0;           // of those, whose object the prediction labels the same
  double precision = 1, recall = 1;  // 1 when the denominator is 0
};
struct TrackingScores {
  std::vector<std::pair<RegionLabel, LabelScore>> labels;  // every label, AllRegionLabels order
  int64_t truth_events = 0, predicted_events = 0;
  int64_t truth_covered = 0;              // true events whose object a predicted region covers
  void Add(const TrackingScores& other);  // pools the counts and recomputes the ratios
  void Recompute();
  nlohmann::json ToJson() const;
};
// `truth`: the tracker run on the true object regions (RegionsFromInstances on the object ids);
// `predicted`: the tracker run on a segmentation; both in one frame with the same visits. A true
// event is found when the predicted region covering most of its object (at least half of the
// object's area) carries the same event; a predicted event is correct when the true object
// covering at least half of its region carries it. Regions touching the edge of the valid area
// are left out on both sides (their areas may be cut).
TrackingScores ScoreTracking(const TrackResult& predicted, const TrackResult& truth);

}  // namespace underloc::change
