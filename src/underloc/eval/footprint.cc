#include "underloc/eval/footprint.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <string>
#include <unordered_map>

#include "underloc/core/error.h"

namespace underloc::eval {

std::array<double, 9> NadirCameraRotation(double h, double p, double r) {
  // Columns of Rh: camera x (image right), y (image down), z (optical axis, down).
  const double ch = std::cos(h), sh = std::sin(h);
  const double Rh[9] = {ch, -sh, 0, -sh, -ch, 0, 0, 0, -1};
  const double cp = std::cos(p), sp = std::sin(p), cr = std::cos(r), sr = std::sin(r);
  const double Rx[9] = {1, 0, 0, 0, cp, -sp, 0, sp, cp};
  const double Ry[9] = {cr, 0, sr, 0, 1, 0, -sr, 0, cr};
  auto mul = [](const double* a, const double* b, double* out) {
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j) {
        double s = 0;
        for (int k = 0; k < 3; ++k) s += a[i * 3 + k] * b[k * 3 + j];
        out[i * 3 + j] = s;
      }
  };
  double t[9];
  std::array<double, 9> out{};
  mul(Rh, Rx, t);
  mul(t, Ry, out.data());
  return out;
}

std::optional<Polygon> GroundFootprint(const FootprintPose& pose, const PinholeIntrinsics& cam) {
  if (!(pose.altitude_m > 0) || !std::isfinite(pose.altitude_m) || !(cam.fx > 0) || !(cam.fy > 0) ||
      cam.width <= 0 || cam.height <= 0)
    return std::nullopt;
  const double corners[4][2] = {{-0.5, -0.5},
                                {cam.width - 0.5, -0.5},
                                {cam.width - 0.5, cam.height - 0.5},
                                {-0.5, cam.height - 0.5}};
  const auto& R = pose.R_world_camera;
  Polygon out;
  for (const auto& c : corners) {
    const double d[3] = {(c[0] - cam.cx) / cam.fx, (c[1] - cam.cy) / cam.fy, 1.0};
    double w[3];
    for (int i = 0; i < 3; ++i) w[i] = R[i * 3] * d[0] + R[i * 3 + 1] * d[1] + R[i * 3 + 2] * d[2];
    if (!(w[2] < -1e-9)) return std::nullopt;  // at or above the horizon
    const double t = pose.altitude_m / -w[2];
    out.push_back({pose.x_m + t * w[0], pose.y_m + t * w[1]});
  }
  for (const auto& p : out)
    if (!std::isfinite(p.x_m) || !std::isfinite(p.y_m)) return std::nullopt;
  return out;
}

namespace {
double SignedArea(const Polygon& p) {
  double a = 0;
  for (std::size_t i = 0; i < p.size(); ++i) {
    const Point2& u = p[i];
    const Point2& v = p[(i + 1) % p.size()];
    a += u.x_m * v.y_m - v.x_m * u.y_m;
  }
  return a / 2;
}

Polygon CounterClockwise(const Polygon& p) {
  if (SignedArea(p) >= 0) return p;
  return Polygon(p.rbegin(), p.rend());
}
}  // namespace

double PolygonArea(const Polygon& p) { return p.size() < 3 ? 0.0 : std::abs(SignedArea(p)); }

namespace {
// Sutherland–Hodgman: convex counter-clockwise `a` clipped by convex counter-clockwise `clip` into
// `out` (empty when they do not overlap), `tmp` the scratch; both keep their capacity, so a loop
// that reuses them allocates nothing once warm.
void ClipConvex(const Polygon& a, const Polygon& clip, Polygon& out, Polygon& tmp) {
  out.assign(a.begin(), a.end());
  for (std::size_t e = 0; e < clip.size() && out.size() >= 3; ++e) {
    const Point2& p0 = clip[e];
    const Point2& p1 = clip[(e + 1) % clip.size()];
    const double ex = p1.x_m - p0.x_m, ey = p1.y_m - p0.y_m;
    // Inside = left of (or on) the directed edge p0 -> p1.
    auto side = [&](const Point2& q) { return ex * (q.y_m - p0.y_m) - ey * (q.x_m - p0.x_m); };
    tmp.clear();
    for (std::size_t i = 0; i < out.size(); ++i) {
      const Point2& cur = out[i];
      const Point2& nxt = out[(i + 1) % out.size()];
      const double sc = side(cur), sn = side(nxt);
      if (sc >= 0) tmp.push_back(cur);
      if ((sc >= 0) != (sn >= 0)) {
        const double t = sc / (sc - sn);
        tmp.push_back({cur.x_m + t * (nxt.x_m - cur.x_m), cur.y_m + t * (nxt.y_m - cur.y_m)});
      }
    }
    out.swap(tmp);
  }
  if (out.size() < 3) out.clear();
}
}  // namespace

Polygon ConvexIntersection(const Polygon& a, const Polygon& b) {
  if (a.size() < 3 || b.size() < 3) return {};
  Polygon out, tmp;
  ClipConvex(CounterClockwise(a), CounterClockwise(b), out, tmp);
  return out;
}

FootprintOverlap Overlap(const Polygon& a, const Polygon& b) {
  const double aa = PolygonArea(a), ab = PolygonArea(b);
  if (aa <= 0 || ab <= 0) return {};
  const double inter = PolygonArea(ConvexIntersection(a, b));
  FootprintOverlap o;
  o.overlap = inter / std::min(aa, ab);
  o.iou = inter / (aa + ab - inter);
  return o;
}

namespace {
struct Box {
  double x0, y0, x1, y1;
};
Box Bounds(const Polygon& p) {
  Box b{std::numeric_limits<double>::infinity(), std::numeric_limits<double>::infinity(),
        -std::numeric_limits<double>::infinity(), -std::numeric_limits<double>::infinity()};
  for (const auto& v : p) {
    b.x0 = std::min(b.x0, v.x_m);
    b.y0 = std::min(b.y0, v.y_m);
    b.x1 = std::max(b.x1, v.x_m);
    b.y1 = std::max(b.y1, v.y_m);
  }
  return b;
}
}  // namespace

FootprintGroundTruth BuildFootprintGroundTruth(const std::vector<std::optional<Polygon>>& db,
                                               const std::vector<std::optional<Polygon>>& queries,
                                               double min_overlap) {
  if (!(min_overlap > 0 && min_overlap <= 1))
    throw OptionError("footprint ground truth: min_overlap must be in (0, 1], got " +
                      std::to_string(min_overlap));
  // Grid cell = the median database footprint's larger bounding-box side: each footprint then
  // touches a few cells and each cell holds a few footprints.
  std::vector<Box> boxes(db.size());
  std::vector<double> sizes, db_area(db.size(), 0.0);
  std::vector<Polygon> db_ccw(db.size());
  for (std::size_t i = 0; i < db.size(); ++i) {
    if (!db[i]) continue;
    db_ccw[i] = CounterClockwise(*db[i]);
    db_area[i] = PolygonArea(db_ccw[i]);
    boxes[i] = Bounds(*db[i]);
    sizes.push_back(std::max(boxes[i].x1 - boxes[i].x0, boxes[i].y1 - boxes[i].y0));
  }
  FootprintGroundTruth out;
  std::vector<std::vector<int>> positives(queries.size());
  if (!sizes.empty()) {
    std::nth_element(sizes.begin(), sizes.begin() + sizes.size() / 2, sizes.end());
    const double cell = std::max(1e-6, sizes[sizes.size() / 2]);
    auto cell_of = [cell](double v) {
      const double c = std::floor(v / cell);
      if (std::abs(c) > 1.0e9) throw Error("footprint ground truth: coordinate too large");
      return static_cast<std::int64_t>(c);
    };
    auto key = [](std::int64_t cx, std::int64_t cy) {
      return (static_cast<std::uint64_t>(cx) << 32) ^ static_cast<std::uint32_t>(cy);
    };
    std::unordered_map<std::uint64_t, std::vector<int>> grid;
    for (std::size_t i = 0; i < db.size(); ++i) {
      if (!db[i]) continue;
      const Box& b = boxes[i];
      // A footprint many cells wide (a far-off-nadir view) is rare; it is listed in every cell.
      for (std::int64_t cx = cell_of(b.x0); cx <= cell_of(b.x1); ++cx)
        for (std::int64_t cy = cell_of(b.y0); cy <= cell_of(b.y1); ++cy)
          grid[key(cx, cy)].push_back(static_cast<int>(i));
    }
    std::vector<std::size_t> seen(db.size(), static_cast<std::size_t>(-1));
    Polygon clipped, scratch;  // reused by every pair
    for (std::size_t q = 0; q < queries.size(); ++q) {
      if (!queries[q]) continue;
      const Box b = Bounds(*queries[q]);
      std::vector<int> candidates;
      for (std::int64_t cx = cell_of(b.x0); cx <= cell_of(b.x1); ++cx)
        for (std::int64_t cy = cell_of(b.y0); cy <= cell_of(b.y1); ++cy) {
          const auto it = grid.find(key(cx, cy));
          if (it == grid.end()) continue;
          for (int d : it->second) {
            if (seen[d] == q) continue;
            seen[d] = q;
            const Box& o = boxes[d];
            if (o.x1 < b.x0 || o.x0 > b.x1 || o.y1 < b.y0 || o.y0 > b.y1) continue;
            candidates.push_back(d);
          }
        }
      std::sort(candidates.begin(), candidates.end());
      const Polygon qp = CounterClockwise(*queries[q]);
      const double qa = PolygonArea(qp);
      for (int d : candidates) {
        if (!(qa > 0 && db_area[d] > 0)) continue;
        const double smaller = std::min(qa, db_area[d]);
        ClipConvex(qp, db_ccw[d], clipped, scratch);
        const double inter = PolygonArea(clipped);
        FootprintOverlap ov;
        ov.overlap = inter / smaller;
        ov.iou = inter / (qa + db_area[d] - inter);
        if (ov.overlap >= min_overlap) {
          positives[q].push_back(d);
          out.pairs.push_back({d, q, ov});
        }
      }
    }
  }
  out.gt = GroundTruth::FromPositives(std::move(positives), db.size());
  return out;
}

}  // namespace underloc::eval
