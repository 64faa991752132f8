#include "underloc/change/regions.h"

#include <gtest/gtest.h>

#include <opencv2/imgproc.hpp>

#include "underloc/core/error.h"

namespace underloc::change {
namespace {

ClassTable Table() {
  ClassTable t;
  t.classes = {{0, "sand", {0, 0, 0}}, {1, "coral", {0, 0, 255}}, {2, "algae", {0, 255, 0}}};
  t.background_id = 0;
  return t;
}

cv::Mat Blank() { return cv::Mat::zeros(200, 400, CV_16U); }

void Disc(cv::Mat& m, cv::Point c, int r, int cls = 1) { cv::circle(m, c, r, cv::Scalar(cls), -1); }

// The label of the region of `v` that covers pixel p.
const Region& At(const TrackResult& t, int v, cv::Point p) {
  const int id = t.visits[v].ids.at<int>(p);
  EXPECT_GT(id, 0) << "no region at " << p << " in visit " << v;
  return t.visits[v].regions.at(id - 1);
}

// Every kind of change at once, with areas known exactly from the drawn maps.
struct Scene {
  cv::Mat a = Blank(), b = Blank();
  Scene() {
    Disc(a, {30, 40}, 15);  // grows
    Disc(b, {30, 40}, 20);
    Disc(a, {90, 40}, 15);  // same
    Disc(b, {90, 40}, 15);
    Disc(a, {150, 40}, 15);  // dies
    Disc(b, {210, 40}, 15);  // is born
    Disc(a, {270, 40}, 20);  // shrinks
    Disc(b, {270, 40}, 14);
    cv::ellipse(a, cv::Point(80, 140), cv::Size(45, 15), 0, 0, 360, cv::Scalar(1), -1);  // splits
    Disc(b, {58, 140}, 12);
    Disc(b, {105, 140}, 10);
    Disc(a, {200, 140}, 14);  // two fuse into one
    Disc(a, {236, 140}, 14);
    cv::ellipse(b, cv::Point(218, 140), cv::Size(36, 16), 0, 0, 360, cv::Scalar(1), -1);
  }
};

TEST(Regions, EveryLabelOnExactShapes) {
  const Scene s;
  const TrackResult t = TrackRegions({s.a, s.b}, cv::Mat(), Table(), TrackOptions{});
  ASSERT_EQ(t.visits.size(), 2u);
  EXPECT_EQ(t.visits[0].regions.size(), 7u);
  EXPECT_EQ(t.visits[1].regions.size(), 7u);
  EXPECT_EQ(RegionLabelName(At(t, 1, {30, 40}).label), "grow");
  EXPECT_EQ(RegionLabelName(At(t, 1, {90, 40}).label), "same");
  EXPECT_EQ(RegionLabelName(At(t, 0, {150, 40}).next), "dead");
  EXPECT_EQ(RegionLabelName(At(t, 1, {210, 40}).label), "born");
  EXPECT_EQ(RegionLabelName(At(t, 1, {270, 40}).label), "shrink");
  EXPECT_EQ(RegionLabelName(At(t, 1, {58, 140}).label), "split");
  EXPECT_EQ(RegionLabelName(At(t, 1, {105, 140}).label), "split");
  EXPECT_EQ(RegionLabelName(At(t, 0, {80, 140}).next), "split");
  EXPECT_EQ(RegionLabelName(At(t, 1, {218, 140}).label), "fuse");
  EXPECT_EQ(RegionLabelName(At(t, 0, {200, 140}).next), "fuse");
  EXPECT_FALSE(At(t, 0, {30, 40}).has_label);  // the first visit has no history
  EXPECT_FALSE(At(t, 1, {30, 40}).has_next);   // nor the last a future

  const nlohmann::json c = t.Counts();
  EXPECT_EQ(c["grow"], 1);
  EXPECT_EQ(c["same"], 1);
  EXPECT_EQ(c["dead"], 1);
  EXPECT_EQ(c["born"], 1);
  EXPECT_EQ(c["shrink"], 1);
  EXPECT_EQ(c["split"], 1);
  EXPECT_EQ(c["fuse"], 1);

  // Areas are the drawn pixels.
  const Region& grown = At(t, 1, {30, 40});
  cv::Mat only = cv::Mat::zeros(s.b.size(), CV_8U);
  cv::circle(only, {30, 40}, 20, cv::Scalar(255), -1);
  EXPECT_EQ(grown.area_px, cv::countNonZero(only));
  EXPECT_NEAR(grown.centroid.x, 30, 1e-9);
  EXPECT_NEAR(grown.centroid.y, 40, 1e-9);
  for (const Transition& tr : t.transitions)
    if (tr.label == RegionLabel::kGrow) {
      EXPECT_GT(static_cast<double>(tr.area_after_px) / tr.area_before_px, 1.05);
      EXPECT_EQ(tr.area_after_px, grown.area_px);
    }
}

TEST(Regions, TracksKeepTheirIdsOverVisits) {
  const Scene s;
  cv::Mat c = Blank();
  Disc(c, {30, 40}, 16);   // the grown colony shrinks back
  Disc(c, {210, 40}, 15);  // the newborn stays
  Disc(c, {58, 140}, 12);  // both parts of the split go on
  Disc(c, {105, 140}, 10);
  const TrackResult t = TrackRegions({s.a, s.b, c}, cv::Mat(), Table(), TrackOptions{});
  ASSERT_EQ(t.visits.size(), 3u);
  const int track = At(t, 0, {30, 40}).track;
  EXPECT_EQ(At(t, 1, {30, 40}).track, track);
  EXPECT_EQ(At(t, 2, {30, 40}).track, track);
  EXPECT_EQ(RegionLabelName(At(t, 2, {30, 40}).label), "shrink");
  EXPECT_EQ(At(t, 1, {210, 40}).track, At(t, 2, {210, 40}).track);
  EXPECT_EQ(RegionLabelName(At(t, 2, {210, 40}).label), "same");
  // The larger part of the split keeps the parent's track; the other starts one and names it.
  const int parent = At(t, 0, {80, 140}).track;
  EXPECT_EQ(At(t, 1, {58, 140}).track, parent);
  EXPECT_NE(At(t, 1, {105, 140}).track, parent);
  EXPECT_EQ(At(t, 1, {105, 140}).parent_track, parent);
  EXPECT_EQ(At(t, 2, {105, 140}).track, At(t, 1, {105, 140}).track);
  // Regions that vanish in visit 2 are dead there.
  EXPECT_EQ(RegionLabelName(At(t, 1, {90, 40}).next), "dead");
  // Tracks are numbered without gaps.
  int max_track = 0;
  for (const auto& v : t.visits)
    for (const auto& r : v.regions) max_track = std::max(max_track, r.track);
  EXPECT_EQ(max_track, t.num_tracks);
}

TEST(Regions, OverlapRuleAndClassesDecideMatches) {
  cv::Mat a = Blank(), b = Blank();
  // Two squares of 40x40 shifted by 20 px: they share half of the smaller's area.
  cv::rectangle(a, cv::Rect(50, 50, 40, 40), cv::Scalar(1), -1);
  cv::rectangle(b, cv::Rect(70, 50, 40, 40), cv::Scalar(1), -1);
  TrackOptions o;
  TrackResult t = TrackRegions({a, b}, cv::Mat(), Table(), o);
  EXPECT_EQ(t.Counts()["dead"], 1);
  EXPECT_EQ(t.Counts()["born"], 1);
  o.min_overlap = 0.5;
  t = TrackRegions({a, b}, cv::Mat(), Table(), o);
  EXPECT_EQ(t.Counts()["same"], 1);
  EXPECT_EQ(t.Counts()["dead"], 0);

  // The same outline of another class is a death and a birth, not a change of the region.
  cv::Mat c = Blank(), d = Blank();
  Disc(c, {100, 100}, 20, 1);
  Disc(d, {100, 100}, 20, 2);
  t = TrackRegions({c, d}, cv::Mat(), Table(), TrackOptions{});
  EXPECT_EQ(t.Counts()["dead"], 1);
  EXPECT_EQ(t.Counts()["born"], 1);
  // Only the classes asked for are tracked.
  o = TrackOptions{};
  o.classes = {2};
  t = TrackRegions({c, d}, cv::Mat(), Table(), o);
  EXPECT_EQ(t.visits[0].regions.size(), 0u);
  EXPECT_EQ(t.Counts()["born"], 1);

  // The same-ratio band is an option.
  cv::Mat e = Blank(), f = Blank();
  Disc(e, {100, 100}, 20);
  Disc(f, {100, 100}, 21);  // area ratio about 1.1
  o = TrackOptions{};
  EXPECT_EQ(TrackRegions({e, f}, cv::Mat(), Table(), o).Counts()["grow"], 1);
  o.same_ratio = 1.2;
  EXPECT_EQ(TrackRegions({e, f}, cv::Mat(), Table(), o).Counts()["same"], 1);
}

TEST(Regions, ValidAreaCutsRegionsAndFlagsTheEdge) {
  cv::Mat a = Blank(), b = Blank();
  Disc(a, {100, 100}, 20);
  Disc(b, {100, 100}, 20);
  Disc(a, {300, 100}, 20);
  Disc(b, {300, 100}, 20);
  cv::Mat valid = cv::Mat::zeros(a.size(), CV_8U);
  valid(cv::Rect(0, 0, 300, 200)).setTo(255);  // cuts the second disc in half
  const TrackResult t = TrackRegions({a, b}, valid, Table(), TrackOptions{});
  ASSERT_EQ(t.visits[0].regions.size(), 2u);
  EXPECT_FALSE(At(t, 0, {100, 100}).touches_edge);
  EXPECT_TRUE(At(t, 0, {290, 100}).touches_edge);
  EXPECT_LT(At(t, 0, {290, 100}).area_px, At(t, 0, {100, 100}).area_px * 0.6);
  EXPECT_EQ(t.visits[0].ids.at<int>(100, 310), 0);
  // Small specks are no regions.
  cv::Mat g = Blank();
  cv::rectangle(g, cv::Rect(10, 10, 5, 5), cv::Scalar(1), -1);  // 25 px < 50
  EXPECT_EQ(ExtractRegions(g, cv::Mat(), Table(), TrackOptions{}).regions.size(), 0u);
}

TEST(Regions, KnownObjectsMatchByIdentityAndScorePerfectly) {
  // Truth of known objects: instance 7 grows, 8 dies, 9 is born; 7 and 9 touch in visit 2 (a
  // segmentation would fuse them; the objects stay apart).
  cv::Mat ia = cv::Mat::zeros(200, 400, CV_16U), ib = ia.clone();
  Disc(ia, {100, 100}, 20, 7);
  Disc(ib, {100, 100}, 26, 7);
  Disc(ia, {300, 100}, 20, 8);
  Disc(ib, {150, 100}, 25, 9);
  cv::Mat la = (ia > 0) / 255, lb = (ib > 0) / 255;
  la.convertTo(la, CV_16U);
  lb.convertTo(lb, CV_16U);
  const TrackOptions o;
  std::vector<VisitRegions> tv = {RegionsFromInstances(ia, la, cv::Mat(), Table(), o, 0),
                                  RegionsFromInstances(ib, lb, cv::Mat(), Table(), o, 1)};
  const TrackResult truth = TrackRegions(tv, o);
  EXPECT_EQ(truth.Counts()["grow"], 1);
  EXPECT_EQ(truth.Counts()["dead"], 1);
  EXPECT_EQ(truth.Counts()["born"], 1);
  EXPECT_EQ(truth.Counts()["fuse"], 0);

  // Scored against itself: every event found, nothing false.
  const TrackingScores self = ScoreTracking(truth, truth);
  EXPECT_EQ(self.truth_events, 3);
  EXPECT_EQ(self.truth_covered, 3);
  for (const auto& [l, s] : self.labels) {
    EXPECT_EQ(s.precision, 1.0) << RegionLabelName(l);
    EXPECT_EQ(s.recall, 1.0) << RegionLabelName(l);
  }

  // A segmentation that merges 7 and 9 in visit 2: the tracker calls that one region "grow"
  // (one earlier region, one later): the grow event is found, the birth is missed (its object is
  // mostly covered by a region labelled grow), the death is found.
  const TrackResult pred = TrackRegions({la, lb}, cv::Mat(), Table(), o);
  EXPECT_EQ(pred.visits[1].regions.size(), 1u);
  const TrackingScores sc = ScoreTracking(pred, truth);
  const auto& born = sc.labels[static_cast<int>(RegionLabel::kBorn)].second;
  const auto& grow = sc.labels[static_cast<int>(RegionLabel::kGrow)].second;
  const auto& dead = sc.labels[static_cast<int>(RegionLabel::kDead)].second;
  EXPECT_EQ(born.truth, 1);
  EXPECT_EQ(born.truth_found, 0);
  EXPECT_EQ(born.recall, 0.0);
  EXPECT_EQ(grow.truth_found, 1);
  EXPECT_EQ(grow.predicted, 1);
  EXPECT_EQ(dead.recall, 1.0);
  EXPECT_EQ(dead.precision, 1.0);
  TrackingScores pooled = sc;
  pooled.Add(self);
  EXPECT_EQ(pooled.truth_events, 6);
  EXPECT_DOUBLE_EQ(pooled.labels[static_cast<int>(RegionLabel::kBorn)].second.recall, 0.5);
}

TEST(Regions, CsvGeoJsonAndOptions) {
  const Scene s;
  TrackOptions o;
  o.gsd_m_per_px = 0.001;  // 1 mm per pixel: 1 px = 0.01 cm^2
  const TrackResult t = TrackRegions({s.a, s.b}, cv::Mat(), Table(), o);
  const std::string csv = RegionsCsv(t, Table(), {"2016", "2017"});
  EXPECT_EQ(csv.rfind("visit,region,track,parent_track,class,label,next,area_px,area_cm2,", 0), 0u);
  EXPECT_EQ(std::count(csv.begin(), csv.end(), '\n'), 1 + 7 + 7);
  EXPECT_NE(csv.find("2017,"), std::string::npos);
  EXPECT_NE(csv.find(",coral,"), std::string::npos);
  const std::string tcsv = TransitionsCsv(t, Table(), {"2016", "2017"});
  EXPECT_EQ(std::count(tcsv.begin(), tcsv.end(), '\n'), 1 + 7);
  EXPECT_NE(tcsv.find("2016,2017,fuse,coral,"), std::string::npos);

  // Outlines in map coordinates: x metres east = 0.001 * px, y north = -0.001 * py.
  const cv::Matx33d px_to_map(0.001, 0, 500000, 0, -0.001, 4000000, 0, 0, 1);
  const nlohmann::json g = RegionsGeoJson(t, Table(), px_to_map, "EPSG:32652", {"2016", "2017"});
  EXPECT_EQ(g["type"], "FeatureCollection");
  ASSERT_EQ(g["features"].size(), 14u);
  const auto& f = g["features"][0];
  const auto& ring = f["geometry"]["coordinates"][0][0];
  EXPECT_EQ(ring.front(), ring.back());
  EXPECT_NEAR(ring[0][0].get<double>(), 500000.0, 1.0);
  EXPECT_GT(f["properties"]["area_cm2"].get<double>(), 0);
  EXPECT_DOUBLE_EQ(f["properties"]["area_cm2"].get<double>(),
                   f["properties"]["area_px"].get<double>() * 0.01);

  const TrackOptions back = TrackOptions::FromJson(o.ToJson());
  EXPECT_EQ(back.ToJson(), o.ToJson());
  o.min_overlap = 0;
  EXPECT_THROW(o.Check(), OptionError);
  o = TrackOptions{};
  o.same_ratio = 1.0;
  EXPECT_THROW(o.Check(), OptionError);
  EXPECT_THROW(TrackOptions::FromJson({{"classes", "coral"}}), Error);
  EXPECT_THROW(TrackRegions({s.a}, cv::Mat(), Table(), TrackOptions{}), Error);
  EXPECT_EQ(ParseRegionLabel("split"), RegionLabel::kSplit);
  EXPECT_THROW(ParseRegionLabel("grown"), OptionError);
}

}  // namespace
}  // namespace underloc::change

namespace underloc::change {
namespace {

TEST(Regions, NadirPixelToMapFollowsTheHeading) {
  const cv::Size im(101, 51);  // centre pixel (50, 25)
  auto map = [](const cv::Matx33d& H, cv::Point2d p) {
    const cv::Vec3d q = H * cv::Vec3d(p.x, p.y, 1);
    return cv::Point2d(q[0] / q[2], q[1] / q[2]);
  };
  // North-up: one pixel up is 1 cm north, one pixel right 1 cm east.
  cv::Matx33d H = NadirPixelToMap(im, 1000, 2000, 0, 0.01);
  EXPECT_NEAR(map(H, {50, 25}).x, 1000, 1e-9);
  EXPECT_NEAR(map(H, {50, 24}).y, 2000.01, 1e-9);
  EXPECT_NEAR(map(H, {51, 25}).x, 1000.01, 1e-9);
  // Heading east: image-up points east, image-right points south.
  H = NadirPixelToMap(im, 1000, 2000, 90, 0.01);
  EXPECT_NEAR(map(H, {50, 24}).x, 1000.01, 1e-9);
  EXPECT_NEAR(map(H, {50, 24}).y, 2000, 1e-9);
  EXPECT_NEAR(map(H, {51, 25}).y, 1999.99, 1e-9);
}

}  // namespace
}  // namespace underloc::change
