#include "underloc/change/regions.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <numeric>
#include <opencv2/imgproc.hpp>
#include <optional>
#include <sstream>

#include "underloc/core/error.h"
#include "underloc/core/fs.h"
#include "underloc/core/json_fields.h"

namespace underloc::change {
namespace {

const std::vector<std::pair<RegionLabel, const char*>>& LabelTable() {
  static const std::vector<std::pair<RegionLabel, const char*>> t = {
      {RegionLabel::kBorn, "born"}, {RegionLabel::kDead, "dead"},
      {RegionLabel::kGrow, "grow"}, {RegionLabel::kShrink, "shrink"},
      {RegionLabel::kSame, "same"}, {RegionLabel::kSplit, "split"},
      {RegionLabel::kFuse, "fuse"}};
  return t;
}

cv::Mat ValidOrAll(const cv::Mat& valid, cv::Size size, const char* what) {
  if (valid.empty()) return cv::Mat(size, CV_8U, cv::Scalar(255));
  if (valid.size() != size || valid.type() != CV_8U)
    throw Error(std::string(what) + ": the valid mask must be CV_8U of the label map's size");
  return valid;
}

cv::Mat ToInt32(const cv::Mat& m, const char* what) {
  if (m.channels() != 1 || (m.depth() != CV_8U && m.depth() != CV_16U && m.depth() != CV_32S))
    throw Error(std::string(what) + ": expected a 1-channel 8-, 16- or 32-bit map");
  cv::Mat out;
  m.convertTo(out, CV_32S);
  return out;
}

bool Tracked(int class_id, const ClassTable& table, const TrackOptions& o) {
  if (table.IndexOf(class_id) < 0) return false;
  if (o.classes.empty()) return class_id != table.background_id;
  return std::find(o.classes.begin(), o.classes.end(), class_id) != o.classes.end();
}

// Area, centroid, bounding box and edge contact of every region id 1..n of `ids`.
void Measure(const cv::Mat& ids, const cv::Mat& valid, std::vector<Region>& regions) {
  std::vector<double> sx(regions.size(), 0), sy(regions.size(), 0);
  std::vector<cv::Point> lo(regions.size(), {INT32_MAX, INT32_MAX}), hi(regions.size(), {-1, -1});
  for (auto& r : regions) r.area_px = 0;
  const int w = ids.cols, h = ids.rows;
  for (int y = 0; y < h; ++y) {
    const int* row = ids.ptr<int>(y);
    for (int x = 0; x < w; ++x) {
      const int id = row[x];
      if (id <= 0) continue;
      Region& r = regions[id - 1];
      ++r.area_px;
      sx[id - 1] += x;
      sy[id - 1] += y;
      lo[id - 1] = {std::min(lo[id - 1].x, x), std::min(lo[id - 1].y, y)};
      hi[id - 1] = {std::max(hi[id - 1].x, x), std::max(hi[id - 1].y, y)};
      if (!r.touches_edge) {
        // A 4-neighbour outside the image or outside `valid`: the frame may cut the region.
        const bool edge = x == 0 || y == 0 || x == w - 1 || y == h - 1 ||
                          !valid.at<uchar>(y, x - 1) || !valid.at<uchar>(y, x + 1) ||
                          !valid.at<uchar>(y - 1, x) || !valid.at<uchar>(y + 1, x);
        r.touches_edge = edge;
      }
    }
  }
  for (std::size_t i = 0; i < regions.size(); ++i) {
    Region& r = regions[i];
    if (r.area_px == 0) continue;
    r.centroid = {sx[i] / r.area_px, sy[i] / r.area_px};
    r.bbox = cv::Rect(lo[i], hi[i] + cv::Point(1, 1));
  }
}

// Drops regions below the minimum area and renumbers the rest 1..m in id order.
VisitRegions Compact(cv::Mat ids, std::vector<Region> regions, const cv::Mat& valid,
                     const TrackOptions& o, int visit) {
  Measure(ids, valid, regions);
  std::vector<int> remap(regions.size() + 1, 0);
  VisitRegions out;
  for (std::size_t i = 0; i < regions.size(); ++i) {
    if (regions[i].area_px < o.min_region_px) continue;
    Region r = regions[i];
    r.visit = visit;
    r.id = static_cast<int>(out.regions.size()) + 1;
    remap[i + 1] = r.id;
    out.regions.push_back(r);
  }
  for (int y = 0; y < ids.rows; ++y) {
    int* row = ids.ptr<int>(y);
    for (int x = 0; x < ids.cols; ++x) row[x] = row[x] > 0 ? remap[row[x]] : 0;
  }
  out.ids = std::move(ids);
  return out;
}

using PairCounts = std::map<std::pair<int, int>, int64_t>;

// Pixels shared by every (region of a, region of b) pair of two id maps. Runs of one pair along a
// row are summed before they reach the map (regions are compact, so runs are long).
PairCounts Intersections(const cv::Mat& a, const cv::Mat& b) {
  PairCounts inter;
  for (int y = 0; y < a.rows; ++y) {
    const int* ar = a.ptr<int>(y);
    const int* br = b.ptr<int>(y);
    std::pair<int, int> run{0, 0};
    int64_t n = 0;
    for (int x = 0; x <= a.cols; ++x) {
      const std::pair<int, int> p =
          x < a.cols && ar[x] > 0 && br[x] > 0 ? std::pair{ar[x], br[x]} : std::pair{0, 0};
      if (p != run) {
        if (n) inter[run] += n;
        run = p;
        n = 0;
      }
      if (p.first) ++n;
    }
  }
  return inter;
}

double AreaCm2(int64_t px, double gsd) { return gsd > 0 ? px * gsd * gsd * 1e4 : 0.0; }

std::string VisitName(const std::vector<std::string>& names, int v) {
  return v < static_cast<int>(names.size()) ? names[v] : std::to_string(v);
}

std::string ClassName(const ClassTable& table, int id) {
  const int i = table.IndexOf(id);
  return i >= 0 ? table.classes[i].name : std::to_string(id);
}

std::string JoinIds(const std::vector<int>& ids) {
  std::string s;
  for (std::size_t i = 0; i < ids.size(); ++i) {
    if (i) s += ';';
    s += std::to_string(ids[i]);
  }
  return s;
}

// Union-find over the regions of both visits (a's at 0..na-1, b's at na..na+nb-1).
struct Groups {
  std::vector<int> parent;
  explicit Groups(int n) : parent(n) { std::iota(parent.begin(), parent.end(), 0); }
  int Find(int i) {
    while (parent[i] != i) i = parent[i] = parent[parent[i]];
    return i;
  }
  void Join(int i, int j) {
    i = Find(i);
    j = Find(j);
    if (i != j) parent[std::max(i, j)] = std::min(i, j);
  }
};

}  // namespace

std::string RegionLabelName(RegionLabel label) {
  for (const auto& [l, n] : LabelTable())
    if (l == label) return n;
  return "?";
}

RegionLabel ParseRegionLabel(const std::string& name) {
  for (const auto& [l, n] : LabelTable())
    if (name == n) return l;
  throw OptionError("region label '" + name +
                    "' unknown; allowed: born, dead, grow, shrink, same, split, fuse");
}

const std::vector<RegionLabel>& AllRegionLabels() {
  static const std::vector<RegionLabel> all = [] {
    std::vector<RegionLabel> v;
    for (const auto& [l, n] : LabelTable()) v.push_back(l);
    return v;
  }();
  return all;
}

void TrackOptions::Check() const {
  if (!(min_overlap > 0 && min_overlap <= 1))
    throw OptionError("region tracking: min_overlap must be in (0, 1]");
  if (!(same_ratio > 1 && std::isfinite(same_ratio)))
    throw OptionError("region tracking: same_ratio must be > 1");
  if (min_region_px < 1) throw OptionError("region tracking: min_region_px must be >= 1");
  if (connectivity != 4 && connectivity != 8)
    throw OptionError("region tracking: connectivity must be 4 or 8");
  if (!(gsd_m_per_px >= 0 && std::isfinite(gsd_m_per_px)))
    throw OptionError("region tracking: gsd_m_per_px must be >= 0");
}

nlohmann::json TrackOptions::ToJson() const {
  return {
      {"min_overlap", min_overlap},   {"same_ratio", same_ratio}, {"min_region_px", min_region_px},
      {"connectivity", connectivity}, {"classes", classes},       {"gsd_m_per_px", gsd_m_per_px}};
}

TrackOptions TrackOptions::FromJson(const nlohmann::json& j) {
  const JsonFields f(j, "region_tracking");
  TrackOptions o;
  f.Get("min_overlap", o.min_overlap);
  f.Get("same_ratio", o.same_ratio);
  f.Get("min_region_px", o.min_region_px);
  f.Get("connectivity", o.connectivity);
  f.Get("gsd_m_per_px", o.gsd_m_per_px);
  if (j.contains("classes")) {
    const auto& c = j.at("classes");
    if (!c.is_array()) throw Error(f.Name("classes") + ": expected an array of class ids");
    o.classes.clear();
    for (const auto& v : c) {
      if (!v.is_number_integer()) throw Error(f.Name("classes") + ": expected integer class ids");
      o.classes.push_back(v.get<int>());
    }
  }
  o.Check();
  return o;
}

nlohmann::json TrackResult::Counts() const {
  nlohmann::json c = nlohmann::json::object();
  for (RegionLabel l : AllRegionLabels()) c[RegionLabelName(l)] = 0;
  for (const auto& t : transitions)
    c[RegionLabelName(t.label)] = c[RegionLabelName(t.label)].get<int>() + 1;
  return c;
}

VisitRegions ExtractRegions(const cv::Mat& labels, const cv::Mat& valid_in, const ClassTable& table,
                            const TrackOptions& o, int visit) {
  o.Check();
  const cv::Mat lab = ToInt32(labels, "region tracking: labels");
  const cv::Mat valid = ValidOrAll(valid_in, lab.size(), "region tracking");
  cv::Mat ids = cv::Mat::zeros(lab.size(), CV_32S);
  std::vector<Region> regions;
  // Every tracked class present in the map, in ascending id order.
  std::vector<int> present;
  {
    std::vector<int> seen;
    for (int y = 0; y < lab.rows; ++y) {
      const int* row = lab.ptr<int>(y);
      const uchar* v = valid.ptr<uchar>(y);
      for (int x = 0; x < lab.cols; ++x)
        if (v[x] && (seen.empty() || seen.back() != row[x])) seen.push_back(row[x]);
    }
    std::sort(seen.begin(), seen.end());
    seen.erase(std::unique(seen.begin(), seen.end()), seen.end());
    for (int c : seen)
      if (Tracked(c, table, o)) present.push_back(c);
  }
  for (int c : present) {
    cv::Mat mask = (lab == c) & valid;
    cv::Mat comp;
    const int n = cv::connectedComponents(mask, comp, o.connectivity, CV_32S);
    const int offset = static_cast<int>(regions.size());
    for (int k = 1; k < n; ++k) {
      Region r;
      r.class_id = c;
      regions.push_back(r);
    }
    for (int y = 0; y < comp.rows; ++y) {
      const int* cr = comp.ptr<int>(y);
      int* out = ids.ptr<int>(y);
      for (int x = 0; x < comp.cols; ++x)
        if (cr[x] > 0) out[x] = cr[x] + offset;
    }
  }
  return Compact(std::move(ids), std::move(regions), valid, o, visit);
}

VisitRegions RegionsFromInstances(const cv::Mat& instances, const cv::Mat& labels,
                                  const cv::Mat& valid_in, const ClassTable& table,
                                  const TrackOptions& o, int visit) {
  o.Check();
  const cv::Mat inst = ToInt32(instances, "region tracking: instances");
  const cv::Mat lab = ToInt32(labels, "region tracking: labels");
  if (inst.size() != lab.size())
    throw Error("region tracking: instance and label maps differ in size");
  const cv::Mat valid = ValidOrAll(valid_in, lab.size(), "region tracking");
  // Majority class of each instance inside `valid`.
  std::map<int, std::map<int, int64_t>> votes;
  for (int y = 0; y < inst.rows; ++y) {
    const int* ir = inst.ptr<int>(y);
    const int* lr = lab.ptr<int>(y);
    const uchar* v = valid.ptr<uchar>(y);
    for (int x = 0; x < inst.cols; ++x)
      if (v[x] && ir[x] > 0) ++votes[ir[x]][lr[x]];
  }
  std::map<int, int> instance_to_region;
  std::vector<Region> regions;
  for (const auto& [id, classes] : votes) {
    const auto best = std::max_element(classes.begin(), classes.end(),
                                       [](auto& a, auto& b) { return a.second < b.second; });
    if (!Tracked(best->first, table, o)) continue;
    Region r;
    r.class_id = best->first;
    r.instance = id;
    regions.push_back(r);
    instance_to_region[id] = static_cast<int>(regions.size());
  }
  cv::Mat ids = cv::Mat::zeros(inst.size(), CV_32S);
  for (int y = 0; y < inst.rows; ++y) {
    const int* ir = inst.ptr<int>(y);
    const int* lr = lab.ptr<int>(y);
    const uchar* v = valid.ptr<uchar>(y);
    int* out = ids.ptr<int>(y);
    for (int x = 0; x < inst.cols; ++x) {
      if (!v[x] || ir[x] <= 0) continue;
      const auto it = instance_to_region.find(ir[x]);
      // Pixels of another class than the instance's (e.g. a bleached part) are not the region.
      if (it != instance_to_region.end() && regions[it->second - 1].class_id == lr[x])
        out[x] = it->second;
    }
  }
  return Compact(std::move(ids), std::move(regions), valid, o, visit);
}

namespace {

// MatchRegions given the visits' intersections (Intersections(a.ids, b.ids)).
std::vector<Transition> MatchGroups(VisitRegions& a, VisitRegions& b, const TrackOptions& o,
                                    const PairCounts& inter) {
  const int na = static_cast<int>(a.regions.size()), nb = static_cast<int>(b.regions.size());
  Groups g(na + nb);
  const auto by_identity = [&](const Region& ra, const Region& rb) {
    return ra.instance > 0 && rb.instance > 0;
  };
  for (const auto& [pair, n] : inter) {
    const Region& ra = a.regions[pair.first - 1];
    const Region& rb = b.regions[pair.second - 1];
    if (by_identity(ra, rb) || ra.class_id != rb.class_id) continue;
    if (n >= o.min_overlap * std::min(ra.area_px, rb.area_px))
      g.Join(pair.first - 1, na + pair.second - 1);
  }
  {
    // Known objects: the same instance (and class) in both visits, wherever it is.
    std::map<std::pair<int, int>, int> b_by_instance;
    for (const Region& rb : b.regions)
      if (rb.instance > 0) b_by_instance[{rb.instance, rb.class_id}] = rb.id;
    for (const Region& ra : a.regions) {
      if (ra.instance <= 0) continue;
      const auto it = b_by_instance.find({ra.instance, ra.class_id});
      if (it != b_by_instance.end()) g.Join(ra.id - 1, na + it->second - 1);
    }
  }
  std::map<int, Transition> groups;  // keyed by root (the smallest member index)
  for (int i = 0; i < na + nb; ++i) {
    Transition& t = groups[g.Find(i)];
    if (i < na) {
      t.before.push_back(i + 1);
      t.area_before_px += a.regions[i].area_px;
      t.class_id = a.regions[i].class_id;
      t.touches_edge = t.touches_edge || a.regions[i].touches_edge;
    } else {
      t.after.push_back(i - na + 1);
      t.area_after_px += b.regions[i - na].area_px;
      t.class_id = b.regions[i - na].class_id;
      t.touches_edge = t.touches_edge || b.regions[i - na].touches_edge;
    }
  }
  std::vector<Transition> out;
  for (auto& [root, t] : groups) {
    if (t.before.empty())
      t.label = RegionLabel::kBorn;
    else if (t.after.empty())
      t.label = RegionLabel::kDead;
    else if (t.before.size() > 1)
      t.label = RegionLabel::kFuse;
    else if (t.after.size() > 1)
      t.label = RegionLabel::kSplit;
    else {
      const double ratio = static_cast<double>(t.area_after_px) / t.area_before_px;
      t.label = ratio > o.same_ratio         ? RegionLabel::kGrow
                : ratio < 1.0 / o.same_ratio ? RegionLabel::kShrink
                                             : RegionLabel::kSame;
    }
    for (int id : t.before) {
      a.regions[id - 1].has_next = true;
      a.regions[id - 1].next = t.label;
    }
    for (int id : t.after) {
      b.regions[id - 1].has_label = true;
      b.regions[id - 1].label = t.label;
    }
    out.push_back(std::move(t));
  }
  // Groups in order of the earlier visit's first region, then born regions in id order.
  std::stable_sort(out.begin(), out.end(), [](const Transition& x, const Transition& y) {
    const int kx = x.before.empty() ? INT32_MAX : x.before.front();
    const int ky = y.before.empty() ? INT32_MAX : y.before.front();
    if (kx != ky) return kx < ky;
    const int ax = x.after.empty() ? INT32_MAX : x.after.front();
    const int ay = y.after.empty() ? INT32_MAX : y.after.front();
    return ax < ay;
  });
  return out;
}

}  // namespace

std::vector<Transition> MatchRegions(VisitRegions& a, VisitRegions& b, const TrackOptions& o) {
  o.Check();
  if (a.ids.size() != b.ids.size()) throw Error("region tracking: visits differ in size");
  return MatchGroups(a, b, o, Intersections(a.ids, b.ids));
}

TrackResult TrackRegions(std::vector<VisitRegions> visits, const TrackOptions& o) {
  o.Check();
  if (visits.size() < 2) throw Error("region tracking needs at least 2 visits");
  TrackResult res;
  res.options = o;
  int next_track = 0;
  for (Region& r : visits[0].regions) r.track = ++next_track;
  for (std::size_t v = 0; v + 1 < visits.size(); ++v) {
    VisitRegions& a = visits[v];
    VisitRegions& b = visits[v + 1];
    if (a.ids.size() != b.ids.size()) throw Error("region tracking: visits differ in size");
    // Intersection of every (earlier, later) pair: what matches, and who inherits a track.
    const PairCounts inter = Intersections(a.ids, b.ids);
    std::vector<Transition> ts = MatchGroups(a, b, o, inter);
    const auto overlap = [&](int ia, int ib) {
      const auto it = inter.find({ia, ib});
      return it == inter.end() ? int64_t{0} : it->second;
    };
    for (Transition& t : ts) {
      t.from_visit = static_cast<int>(v);
      t.to_visit = static_cast<int>(v + 1);
      if (t.before.empty()) {
        for (int ib : t.after) b.regions[ib - 1].track = ++next_track;
        t.track = b.regions[t.after.front() - 1].track;
        continue;
      }
      t.track = a.regions[t.before.front() - 1].track;
      if (t.after.empty()) continue;
      if (t.label == RegionLabel::kSplit) {
        const int parent = a.regions[t.before.front() - 1].track;
        int keep = t.after.front();
        for (int ib : t.after)
          if (overlap(t.before.front(), ib) > overlap(t.before.front(), keep)) keep = ib;
        for (int ib : t.after) {
          Region& rb = b.regions[ib - 1];
          if (ib == keep) {
            rb.track = parent;
          } else {
            rb.track = ++next_track;
            rb.parent_track = parent;
          }
        }
        continue;
      }
      // One to one, or fuse: each later region takes the track of the earlier region it shares
      // the most with (a track goes on in one region only; the others start new tracks).
      std::vector<int> taken;
      for (int ib : t.after) {
        int best = t.before.front();
        for (int ia : t.before)
          if (overlap(ia, ib) > overlap(best, ib)) best = ia;
        const int tr = a.regions[best - 1].track;
        Region& rb = b.regions[ib - 1];
        if (std::find(taken.begin(), taken.end(), tr) == taken.end()) {
          rb.track = tr;
          taken.push_back(tr);
        } else {
          rb.track = ++next_track;
          rb.parent_track = tr;
        }
      }
    }
    res.transitions.insert(res.transitions.end(), ts.begin(), ts.end());
  }
  res.visits = std::move(visits);
  res.num_tracks = next_track;
  return res;
}

TrackResult TrackRegions(const std::vector<cv::Mat>& labels, const cv::Mat& valid,
                         const ClassTable& table, const TrackOptions& o) {
  if (labels.size() < 2) throw Error("region tracking needs at least 2 visits");
  std::vector<VisitRegions> visits;
  for (std::size_t v = 0; v < labels.size(); ++v) {
    if (labels[v].size() != labels[0].size())
      throw Error("region tracking: the label map of visit " + std::to_string(v) +
                  " differs in size from visit 0's");
    visits.push_back(ExtractRegions(labels[v], valid, table, o, static_cast<int>(v)));
  }
  return TrackRegions(std::move(visits), o);
}

TrackResult TrackRegisteredVisits(const std::vector<ChangeResult>& results, const TrackOptions& o) {
  if (results.empty()) throw Error("region tracking needs at least one registered later visit");
  const ChangeResult& first = results.front();
  std::vector<cv::Mat> labels;
  cv::Mat valid = first.overlap.clone();
  for (std::size_t k = 0; k < results.size(); ++k) {
    const ChangeResult& r = results[k];
    if (!r.has_classes)
      throw Error("region tracking: later visit " + std::to_string(k + 1) +
                  " has no class label maps on both sides (give label masks or a segmenter "
                  "with classes)");
    if (r.db_size != first.db_size || r.classes.classes.size() != first.classes.classes.size())
      throw Error("region tracking: later visit " + std::to_string(k + 1) +
                  " was compared with another database image or class table");
    if (k == 0) labels.push_back(r.db_labels);
    labels.push_back(r.query_labels_warped);
    cv::bitwise_and(valid, r.overlap, valid);
  }
  return TrackRegions(labels, valid, first.classes, o);
}

cv::Scalar RegionLabelColour(RegionLabel label) {
  switch (label) {
    case RegionLabel::kBorn:
      return {80, 200, 60};  // green
    case RegionLabel::kDead:
      return {40, 40, 230};  // red
    case RegionLabel::kGrow:
      return {230, 200, 40};  // cyan-blue
    case RegionLabel::kShrink:
      return {0, 150, 255};  // orange
    case RegionLabel::kSame:
      return {190, 190, 190};  // grey
    case RegionLabel::kSplit:
      return {220, 60, 220};  // magenta
    case RegionLabel::kFuse:
      return {0, 230, 230};  // yellow
  }
  return {255, 255, 255};
}

cv::Mat DrawRegionLabels(const cv::Mat& bgr, const TrackResult& t, int visit) {
  if (visit < 0 || visit >= static_cast<int>(t.visits.size()))
    throw Error("region drawing: no visit " + std::to_string(visit));
  cv::Mat out = bgr.channels() == 3 ? bgr.clone() : cv::Mat();
  if (out.empty()) cv::cvtColor(bgr, out, cv::COLOR_GRAY2BGR);
  auto draw = [&](const VisitRegions& vr, const Region& r, const cv::Scalar& colour) {
    std::vector<std::vector<cv::Point>> contours;
    cv::findContours(vr.ids == r.id, contours, cv::RETR_EXTERNAL, cv::CHAIN_APPROX_SIMPLE);
    cv::drawContours(out, contours, -1, colour, 2, cv::LINE_AA);
  };
  if (visit > 0)
    for (const Region& r : t.visits[visit - 1].regions)
      if (r.has_next && r.next == RegionLabel::kDead)
        draw(t.visits[visit - 1], r, RegionLabelColour(RegionLabel::kDead));
  for (const Region& r : t.visits[visit].regions)
    draw(t.visits[visit], r,
         r.has_label ? RegionLabelColour(r.label) : RegionLabelColour(RegionLabel::kSame));
  return out;
}

cv::Matx33d NadirPixelToMap(cv::Size image, double easting, double northing, double heading_deg,
                            double gsd) {
  // Pixel offset (dx right, dy down) from the image centre; image-up points along the heading:
  // up = (sin h, cos h), right = (cos h, -sin h) in (east, north).
  const double h = heading_deg * CV_PI / 180.0, c = std::cos(h), s = std::sin(h);
  const double cx = 0.5 * (image.width - 1), cy = 0.5 * (image.height - 1);
  const cv::Matx33d centre(1, 0, -cx, 0, 1, -cy, 0, 0, 1);
  const cv::Matx33d rot(gsd * c, -gsd * s, 0, -gsd * s, -gsd * c, 0, 0, 0, 1);
  const cv::Matx33d shift(1, 0, easting, 0, 1, northing, 0, 0, 1);
  return shift * rot * centre;
}

std::string RegionsCsv(const TrackResult& t, const ClassTable& table,
                       const std::vector<std::string>& names) {
  std::ostringstream s;
  s << "visit,region,track,parent_track,class,label,next,area_px,area_cm2,centroid_x,centroid_y,"
       "bbox_x,bbox_y,bbox_w,bbox_h,touches_edge\n";
  const double gsd = t.options.gsd_m_per_px;
  for (const auto& vr : t.visits)
    for (const Region& r : vr.regions) {
      char buf[160];
      std::snprintf(buf, sizeof buf, ",%.2f,%.2f,%d,%d,%d,%d,%d\n", r.centroid.x, r.centroid.y,
                    r.bbox.x, r.bbox.y, r.bbox.width, r.bbox.height, r.touches_edge ? 1 : 0);
      std::ostringstream cm2;
      if (gsd > 0) cm2 << AreaCm2(r.area_px, gsd);
      s << CsvEscape(VisitName(names, r.visit)) << ',' << r.id << ',' << r.track << ','
        << r.parent_track << ',' << CsvEscape(ClassName(table, r.class_id)) << ','
        << (r.has_label ? RegionLabelName(r.label) : "") << ','
        << (r.has_next ? RegionLabelName(r.next) : "") << ',' << r.area_px << ',' << cm2.str()
        << buf;
    }
  return s.str();
}

std::string TransitionsCsv(const TrackResult& t, const ClassTable& table,
                           const std::vector<std::string>& names) {
  std::ostringstream s;
  s << "from_visit,to_visit,label,class,track,before,after,area_before_px,area_after_px,"
       "area_ratio,area_before_cm2,area_after_cm2,touches_edge\n";
  const double gsd = t.options.gsd_m_per_px;
  for (const Transition& tr : t.transitions) {
    std::ostringstream ratio, cb, ca;
    if (tr.area_before_px > 0 && tr.area_after_px > 0)
      ratio << static_cast<double>(tr.area_after_px) / tr.area_before_px;
    if (gsd > 0) {
      cb << AreaCm2(tr.area_before_px, gsd);
      ca << AreaCm2(tr.area_after_px, gsd);
    }
    s << CsvEscape(VisitName(names, tr.from_visit)) << ','
      << CsvEscape(VisitName(names, tr.to_visit)) << ',' << RegionLabelName(tr.label) << ','
      << CsvEscape(ClassName(table, tr.class_id)) << ',' << tr.track << ',' << JoinIds(tr.before)
      << ',' << JoinIds(tr.after) << ',' << tr.area_before_px << ',' << tr.area_after_px << ','
      << ratio.str() << ',' << cb.str() << ',' << ca.str() << ',' << (tr.touches_edge ? 1 : 0)
      << '\n';
  }
  return s.str();
}

nlohmann::json RegionsGeoJson(const TrackResult& t, const ClassTable& table,
                              const cv::Matx33d& pixel_to_map, const std::string& crs,
                              const std::vector<std::string>& names) {
  nlohmann::json features = nlohmann::json::array();
  const double gsd = t.options.gsd_m_per_px;
  for (const auto& vr : t.visits) {
    for (const Region& r : vr.regions) {
      cv::Mat mask = vr.ids == r.id;
      std::vector<std::vector<cv::Point>> contours;
      cv::findContours(mask, contours, cv::RETR_EXTERNAL, cv::CHAIN_APPROX_SIMPLE);
      nlohmann::json polygons = nlohmann::json::array();
      for (const auto& c : contours) {
        if (c.size() < 3) continue;
        nlohmann::json ring = nlohmann::json::array();
        auto add = [&](const cv::Point& p) {
          const cv::Vec3d q = pixel_to_map * cv::Vec3d(p.x, p.y, 1);
          ring.push_back({q[0] / q[2], q[1] / q[2]});
        };
        for (const auto& p : c) add(p);
        add(c.front());  // GeoJSON rings are closed
        polygons.push_back(nlohmann::json::array({ring}));
      }
      nlohmann::json props = {{"visit", VisitName(names, r.visit)},
                              {"region", r.id},
                              {"track", r.track},
                              {"class", ClassName(table, r.class_id)},
                              {"label", r.has_label ? RegionLabelName(r.label) : ""},
                              {"next", r.has_next ? RegionLabelName(r.next) : ""},
                              {"area_px", r.area_px},
                              {"touches_edge", r.touches_edge}};
      if (gsd > 0) props["area_cm2"] = AreaCm2(r.area_px, gsd);
      features.push_back({{"type", "Feature"},
                          {"geometry", {{"type", "MultiPolygon"}, {"coordinates", polygons}}},
                          {"properties", props}});
    }
  }
  nlohmann::json fc = {{"type", "FeatureCollection"}, {"features", features}};
  if (!crs.empty()) fc["crs"] = {{"type", "name"}, {"properties", {{"name", crs}}}};
  return fc;
}

void TrackingScores::Recompute() {
  for (auto& [l, s] : labels) {
    s.precision = s.predicted ? static_cast<double>(s.predicted_correct) / s.predicted : 1.0;
    s.recall = s.truth ? static_cast<double>(s.truth_found) / s.truth : 1.0;
  }
}

void TrackingScores::Add(const TrackingScores& o) {
  if (labels.empty()) {
    labels = o.labels;
  } else {
    for (std::size_t i = 0; i < labels.size() && i < o.labels.size(); ++i) {
      labels[i].second.predicted += o.labels[i].second.predicted;
      labels[i].second.predicted_correct += o.labels[i].second.predicted_correct;
      labels[i].second.truth += o.labels[i].second.truth;
      labels[i].second.truth_found += o.labels[i].second.truth_found;
    }
  }
  truth_events += o.truth_events;
  predicted_events += o.predicted_events;
  truth_covered += o.truth_covered;
  Recompute();
}

nlohmann::json TrackingScores::ToJson() const {
  nlohmann::json j = nlohmann::json::object();
  for (const auto& [l, s] : labels)
    j[RegionLabelName(l)] = {{"predicted", s.predicted}, {"predicted_correct", s.predicted_correct},
                             {"truth", s.truth},         {"truth_found", s.truth_found},
                             {"precision", s.precision}, {"recall", s.recall}};
  return {{"labels", j},
          {"truth_events", truth_events},
          {"predicted_events", predicted_events},
          {"truth_covered", truth_covered}};
}

namespace {

// The event a region carries in the visit pair (v, v + 1): as a region of v + 1 its label, as a
// region of v whether it died. nullopt: no event in that role.
std::optional<RegionLabel> Event(const Region& r, bool later) {
  if (later) return r.has_label ? std::optional(r.label) : std::nullopt;
  return r.has_next && r.next == RegionLabel::kDead ? std::optional(RegionLabel::kDead)
                                                    : std::nullopt;
}

// For each region of `from` (index id - 1), the region of the other visit sharing the most
// pixels with it when that is at least half of its area, else 0. `inter` counts (first, second)
// pairs; `from_first` says which side `from` is.
std::vector<int> Cover(const PairCounts& inter, const VisitRegions& from, bool from_first) {
  std::vector<int> best(from.regions.size(), 0);
  std::vector<int64_t> best_n(from.regions.size(), 0);
  for (const auto& [pair, n] : inter) {
    const int f = from_first ? pair.first : pair.second;
    const int t = from_first ? pair.second : pair.first;
    if (n > best_n[f - 1]) {
      best_n[f - 1] = n;
      best[f - 1] = t;
    }
  }
  for (std::size_t i = 0; i < best.size(); ++i)
    if (2 * best_n[i] < from.regions[i].area_px) best[i] = 0;
  return best;
}

}  // namespace

TrackingScores ScoreTracking(const TrackResult& predicted, const TrackResult& truth) {
  if (predicted.visits.size() != truth.visits.size())
    throw Error("tracking scores: the prediction and the truth have different numbers of visits");
  TrackingScores s;
  for (RegionLabel l : AllRegionLabels()) s.labels.push_back({l, LabelScore{}});
  auto slot = [&](RegionLabel l) -> LabelScore& {
    return s.labels[static_cast<std::size_t>(l)].second;
  };
  for (std::size_t v = 0; v + 1 < truth.visits.size(); ++v) {
    for (const bool later : {false, true}) {
      const VisitRegions& tv = truth.visits[later ? v + 1 : v];
      const VisitRegions& pv = predicted.visits[later ? v + 1 : v];
      if (tv.ids.size() != pv.ids.size())
        throw Error("tracking scores: the prediction and the truth differ in size");
      const PairCounts inter = Intersections(tv.ids, pv.ids);
      const std::vector<int> t_to_p = Cover(inter, tv, true), p_to_t = Cover(inter, pv, false);
      for (const Region& rt : tv.regions) {
        const auto e = Event(rt, later);
        if (!e || rt.touches_edge) continue;
        ++s.truth_events;
        ++slot(*e).truth;
        const int p = t_to_p[rt.id - 1];
        if (!p) continue;
        ++s.truth_covered;
        if (Event(pv.regions[p - 1], later) == e) ++slot(*e).truth_found;
      }
      for (const Region& rp : pv.regions) {
        const auto e = Event(rp, later);
        if (!e || rp.touches_edge) continue;
        const int t = p_to_t[rp.id - 1];
        if (t && tv.regions[t - 1].touches_edge) continue;
        ++s.predicted_events;
        ++slot(*e).predicted;
        if (t && Event(tv.regions[t - 1], later) == e) ++slot(*e).predicted_correct;
      }
    }
  }
  s.Recompute();
  return s;
}

}  // namespace underloc::change
