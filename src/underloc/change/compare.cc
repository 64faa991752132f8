#include "underloc/change/compare.h"

#include <algorithm>
#include <cmath>
#include <iomanip>
#include <map>
#include <opencv2/imgproc.hpp>
#include <sstream>

#include "underloc/core/error.h"
#include "underloc/core/fs.h"
#include "underloc/core/progress.h"
#include "underloc/geometry/homography.h"

namespace underloc::change {
namespace fs = std::filesystem;

void SsimOptions::Check() const {
  auto fail = [](const std::string& m) { throw OptionError("SsimOptions." + m); };
  if (window_px < 1 || window_px > 63 || window_px % 2 == 0) fail("window_px must be odd, 1..63");
  if (gaussian && !(sigma_px > 0.0)) fail("sigma_px must be > 0");
  if (!(k1 > 0.0)) fail("k1 must be > 0");
  if (!(k2 > 0.0)) fail("k2 must be > 0");
  if (!(dynamic_range > 0.0)) fail("dynamic_range must be > 0");
}

ColourNorm ParseColourNorm(const std::string& name) {
  if (name == "none") return ColourNorm::kNone;
  if (name == "mean_std") return ColourNorm::kMeanStd;
  throw OptionError("colour normalisation '" + name + "' unknown; allowed: none, mean_std");
}

std::string ColourNormName(ColourNorm n) { return n == ColourNorm::kNone ? "none" : "mean_std"; }

void ChangeOptions::Check() const {
  auto fail = [](const std::string& m) { throw OptionError("ChangeOptions." + m); };
  if (!(scale_m_per_px >= 0.0) || !std::isfinite(scale_m_per_px)) {
    fail("scale_m_per_px must be >= 0 (0 = unknown)");
  }
  ssim.Check();
  if (!(ssim_change_thresh >= -1.0 && ssim_change_thresh <= 1.0)) {
    fail("ssim_change_thresh must be in [-1, 1]");
  }
  if (!(diff_change_thresh >= 0.0)) fail("diff_change_thresh must be >= 0");
  detect.Check();
}

IouStats MaskIou(const cv::Mat& a, const cv::Mat& b, const cv::Mat& region) {
  CV_Assert(a.size() == b.size() && a.type() == CV_8U && b.type() == CV_8U);
  CV_Assert(region.empty() || (region.size() == a.size() && region.type() == CV_8U));
  IouStats s;
  for (int y = 0; y < a.rows; ++y) {
    const uchar* pa = a.ptr<uchar>(y);
    const uchar* pb = b.ptr<uchar>(y);
    const uchar* pr = region.empty() ? nullptr : region.ptr<uchar>(y);
    int64_t na = 0, nb = 0, ni = 0, nu = 0;
    for (int x = 0; x < a.cols; ++x) {
      if (pr && !pr[x]) continue;
      const bool ia = pa[x] != 0, ib = pb[x] != 0;
      na += ia;
      nb += ib;
      ni += ia && ib;
      nu += ia || ib;
    }
    s.a_px += na;
    s.b_px += nb;
    s.intersection_px += ni;
    s.union_px += nu;
  }
  s.both_empty = s.union_px == 0;
  s.iou = s.both_empty ? 1.0 : static_cast<double>(s.intersection_px) / s.union_px;
  return s;
}

int64_t TransitionMatrix::At(int db_id, int query_id) const {
  const auto r = std::find(ids.begin(), ids.end(), db_id);
  const auto c = std::find(ids.begin(), ids.end(), query_id);
  if (r == ids.end() || c == ids.end()) return 0;
  return counts[(r - ids.begin()) * ids.size() + (c - ids.begin())];
}

int64_t TransitionMatrix::Total() const {
  int64_t t = 0;
  for (int64_t c : counts) t += c;
  return t;
}

int64_t TransitionMatrix::Unchanged() const {
  int64_t t = 0;
  for (std::size_t i = 0; i < ids.size(); ++i) t += counts[i * ids.size() + i];
  return t;
}

ClassTable MergeClassTables(const ClassTable& a, const ClassTable& b) {
  ClassTable out = a;
  for (const auto& c : b.classes) {
    const int i = out.IndexOf(c.id);
    if (i < 0) {
      out.classes.push_back(c);
    } else if (out.classes[i].name != c.name) {
      throw Error("class id " + std::to_string(c.id) + " is '" + out.classes[i].name +
                  "' in the database class table but '" + c.name + "' in the query's");
    }
  }
  std::sort(out.classes.begin(), out.classes.end(),
            [](const ClassInfo& x, const ClassInfo& y) { return x.id < y.id; });
  return out;
}

TransitionMatrix ClassTransitions(const cv::Mat& db_labels, const cv::Mat& query_labels,
                                  const cv::Mat& region, const ClassTable& table) {
  CV_Assert(db_labels.type() == CV_16U && query_labels.type() == CV_16U);
  CV_Assert(db_labels.size() == query_labels.size());
  CV_Assert(region.empty() || (region.size() == db_labels.size() && region.type() == CV_8U));
  TransitionMatrix t;
  std::vector<int> index(65536, -1);
  std::vector<ClassInfo> sorted = table.classes;
  std::sort(sorted.begin(), sorted.end(),
            [](const ClassInfo& x, const ClassInfo& y) { return x.id < y.id; });
  for (const auto& c : sorted) {
    index[c.id] = static_cast<int>(t.ids.size());
    t.ids.push_back(c.id);
    t.names.push_back(c.name);
  }
  const std::size_t n = t.ids.size();
  t.counts.assign(n * n, 0);
  for (int y = 0; y < db_labels.rows; ++y) {
    const auto* d = db_labels.ptr<uint16_t>(y);
    const auto* q = query_labels.ptr<uint16_t>(y);
    const uchar* r = region.empty() ? nullptr : region.ptr<uchar>(y);
    for (int x = 0; x < db_labels.cols; ++x) {
      if (r && !r[x]) continue;
      const int i = index[d[x]], j = index[q[x]];
      if (i < 0 || j < 0) {
        throw Error("label " + std::to_string(i < 0 ? d[x] : q[x]) + " at (" + std::to_string(x) +
                    ", " + std::to_string(y) + ") is not in the class table");
      }
      ++t.counts[i * n + j];
    }
  }
  return t;
}

std::vector<ClassIou> PerClassIou(const cv::Mat& db_labels, const cv::Mat& query_labels,
                                  const cv::Mat& region, const ClassTable& table) {
  return PerClassIou(ClassTransitions(db_labels, query_labels, region, table));
}

std::vector<ClassIou> PerClassIou(const TransitionMatrix& t) {
  const std::size_t n = t.ids.size();
  std::vector<ClassIou> out;
  for (std::size_t k = 0; k < n; ++k) {
    ClassIou c;
    c.id = t.ids[k];
    c.name = t.names[k];
    for (std::size_t j = 0; j < n; ++j) {
      c.stats.b_px += t.counts[k * n + j];  // database class k
      c.stats.a_px += t.counts[j * n + k];  // query class k
    }
    c.stats.intersection_px = t.counts[k * n + k];
    c.stats.union_px = c.stats.a_px + c.stats.b_px - c.stats.intersection_px;
    c.stats.both_empty = c.stats.union_px == 0;
    c.stats.iou =
        c.stats.both_empty ? 1.0 : static_cast<double>(c.stats.intersection_px) / c.stats.union_px;
    out.push_back(c);
  }
  return out;
}

namespace {

// Per-thread scratch images reused from call to call: 640x480 float temporaries are large
// allocations that glibc maps and unmaps every time, and the page faults cost more than the
// arithmetic (measured: about half of the run time of CompareRegisteredPair).
struct Scratch {
  cv::Mat A, B, M, AA, BB, AB, W, SA, SB, SAA, SBB, SAB, inside, outside;
  cv::Mat qf, df, gq, gd, diff, sq;
};
Scratch& ThreadScratch() {
  thread_local Scratch s;
  return s;
}

}  // namespace

SsimResult Ssim(const cv::Mat& a, const cv::Mat& b, const cv::Mat& region,
                const SsimOptions& options) {
  options.Check();
  if (a.size() != b.size() || a.channels() != 1 || b.channels() != 1) {
    throw Error("Ssim: needs two single-channel images of the same size");
  }
  CV_Assert(region.empty() || (region.size() == a.size() && region.type() == CV_8U));
  Scratch& w = ThreadScratch();
  // Float32 filtering of values centred on their region means (the offsets are added back for
  // the luminance term), so (co)variances are differences of small numbers, well within float.
  // Pixels outside the region are zeroed in A, B and the weight image M: every windowed sum then
  // runs over region pixels only (normalised convolution).
  const bool masked = !region.empty();
  if (masked) {
    cv::compare(region, 0, w.outside, cv::CMP_EQ);
    cv::compare(region, 0, w.inside, cv::CMP_NE);
  }
  const cv::Mat inside = masked ? w.inside : cv::Mat();
  const double off_a = cv::mean(a, inside)[0], off_b = cv::mean(b, inside)[0];
  a.convertTo(w.A, CV_32F, 1.0, -off_a);
  b.convertTo(w.B, CV_32F, 1.0, -off_b);
  w.M.create(a.size(), CV_32F);
  w.M.setTo(1.0f);
  if (masked) {
    w.A.setTo(0.0f, w.outside);
    w.B.setTo(0.0f, w.outside);
    w.M.setTo(0.0f, w.outside);
  }
  cv::multiply(w.A, w.A, w.AA);
  cv::multiply(w.B, w.B, w.BB);
  cv::multiply(w.A, w.B, w.AB);
  cv::Mat k;
  if (options.gaussian) {
    k = cv::getGaussianKernel(options.window_px, options.sigma_px, CV_32F);
  } else {
    k = cv::Mat(options.window_px, 1, CV_32F, cv::Scalar(1.0 / options.window_px));
  }
  auto filt = [&](const cv::Mat& src, cv::Mat& dst) {
    cv::sepFilter2D(src, dst, CV_32F, k, k, cv::Point(-1, -1), 0.0, cv::BORDER_CONSTANT);
  };
  filt(w.M, w.W);
  filt(w.A, w.SA);
  filt(w.B, w.SB);
  filt(w.AA, w.SAA);
  filt(w.BB, w.SBB);
  filt(w.AB, w.SAB);
  const float c1 = static_cast<float>(std::pow(options.k1 * options.dynamic_range, 2));
  const float c2 = static_cast<float>(std::pow(options.k2 * options.dynamic_range, 2));
  const float fa = static_cast<float>(off_a), fb = static_cast<float>(off_b);
  SsimResult r;
  r.map.create(a.size(), CV_32F);
  for (int y = 0; y < a.rows; ++y) {
    const float* pw = w.W.ptr<float>(y);
    const float *sa = w.SA.ptr<float>(y), *sb = w.SB.ptr<float>(y);
    const float *saa = w.SAA.ptr<float>(y), *sbb = w.SBB.ptr<float>(y);
    const float* sab = w.SAB.ptr<float>(y);
    float* out = r.map.ptr<float>(y);
    for (int x = 0; x < a.cols; ++x) {
      const float inv = 1.0f / std::max(pw[x], 1e-6f);
      const float ca = sa[x] * inv, cb = sb[x] * inv;  // centred means
      const float va = std::max(0.0f, saa[x] * inv - ca * ca);
      const float vb = std::max(0.0f, sbb[x] * inv - cb * cb);
      const float cov = sab[x] * inv - ca * cb;
      const float ma = ca + fa, mb = cb + fb;
      out[x] = ((2 * ma * mb + c1) * (2 * cov + c2)) / ((ma * ma + mb * mb + c1) * (va + vb + c2));
    }
  }
  if (masked) r.map.setTo(0.0f, w.outside);
  r.pixels = masked ? cv::countNonZero(w.inside) : static_cast<int64_t>(a.total());
  r.mean = r.pixels > 0 ? cv::sum(r.map)[0] / static_cast<double>(r.pixels) : 1.0;
  return r;
}

cv::Mat WarpNearest(const cv::Mat& src, const cv::Matx33d& H_src_to_dst, cv::Size dst_size) {
  cv::Mat dst;
  cv::warpPerspective(src, dst, cv::Mat(H_src_to_dst), dst_size, cv::INTER_NEAREST,
                      cv::BORDER_CONSTANT, cv::Scalar::all(0));
  return dst;
}

cv::Mat WarpedFrameMask(cv::Size src_size, const cv::Matx33d& H_src_to_dst, cv::Size dst_size) {
  return WarpNearest(cv::Mat(src_size, CV_8U, cv::Scalar(255)), H_src_to_dst, dst_size);
}

cv::Mat WarpLinear(const cv::Mat& src, const cv::Matx33d& H_src_to_dst, cv::Size dst_size) {
  cv::Mat dst;
  cv::warpPerspective(src, dst, cv::Mat(H_src_to_dst), dst_size, cv::INTER_LINEAR,
                      cv::BORDER_REPLICATE);
  return dst;
}

std::vector<cv::Point2d> WarpedFrameOutline(cv::Size src_size, const cv::Matx33d& H) {
  const double w = src_size.width - 0.5, h = src_size.height - 0.5;
  std::vector<cv::Point2d> out;
  for (const cv::Point2d& p :
       {cv::Point2d(-0.5, -0.5), cv::Point2d(w, -0.5), cv::Point2d(w, h), cv::Point2d(-0.5, h)}) {
    const cv::Vec3d q = H * cv::Vec3d(p.x, p.y, 1.0);
    out.emplace_back(q[0] / q[2], q[1] / q[2]);
  }
  return out;
}

namespace {

cv::Mat ToMask255(const cv::Mat& m) { return m != 0; }

}  // namespace

ChangeResult CompareRegisteredPair(const cv::Mat& query_bgr, const cv::Mat& db_bgr,
                                   const cv::Matx33d& H_query_to_db, const MaskPair& masks,
                                   const ChangeOptions& options) {
  options.Check();
  Stopwatch sw;
  if (query_bgr.empty() || db_bgr.empty()) throw Error("CompareRegisteredPair: empty image");
  if (query_bgr.type() != CV_8UC3 || db_bgr.type() != CV_8UC3) {
    throw Error("CompareRegisteredPair: images must be 8-bit BGR");
  }
  if (masks.query.merged.size() != query_bgr.size()) {
    throw Error("CompareRegisteredPair: query mask size differs from the query image");
  }
  if (masks.db.merged.size() != db_bgr.size()) {
    throw Error("CompareRegisteredPair: database mask size differs from the database image");
  }
  CheckHomography(H_query_to_db, "CompareRegisteredPair");
  ChangeResult r;
  r.query_size = query_bgr.size();
  r.db_size = db_bgr.size();
  r.H_query_to_db = H_query_to_db;
  r.query_outline_in_db = WarpedFrameOutline(r.query_size, H_query_to_db);
  r.query_mask_source = masks.query.source;
  r.db_mask_source = masks.db.source;
  const cv::Size ds = r.db_size;

  r.overlap = WarpedFrameMask(r.query_size, H_query_to_db, ds);
  r.overlap_px = cv::countNonZero(r.overlap);
  r.overlap_fraction = static_cast<double>(r.overlap_px) / ds.area();

  r.query_mask_warped = WarpNearest(ToMask255(masks.query.merged), H_query_to_db, ds);
  r.db_mask = ToMask255(masks.db.merged);
  r.iou = MaskIou(r.query_mask_warped, r.db_mask);
  r.overlap_iou = MaskIou(r.query_mask_warped, r.db_mask, r.overlap);
  r.changed_mask = (r.query_mask_warped != r.db_mask) & r.overlap;
  r.changed_px = cv::countNonZero(r.changed_mask);
  if (options.scale_m_per_px > 0.0) {
    const double px_m2 = options.scale_m_per_px * options.scale_m_per_px;
    r.changed_area_m2 = r.changed_px * px_m2;
    r.overlap_area_m2 = r.overlap_px * px_m2;
  }
  r.query_instances = CountInstances(masks.query.instances);
  r.db_instances = CountInstances(masks.db.instances);

  if (masks.query.HasLabels() && masks.db.HasLabels()) {
    if (masks.query.labels.size() != query_bgr.size() || masks.db.labels.size() != ds) {
      throw Error("CompareRegisteredPair: label map size differs from its image");
    }
    r.has_classes = true;
    r.classes = MergeClassTables(masks.db.class_table.value_or(ClassTable{}),
                                 masks.query.class_table.value_or(ClassTable{}));
    r.query_labels_warped = WarpNearest(masks.query.labels, H_query_to_db, ds);
    r.db_labels = masks.db.labels;
    r.transitions = ClassTransitions(masks.db.labels, r.query_labels_warped, r.overlap, r.classes);
    r.per_class = PerClassIou(r.transitions);
    r.label_changed_mask = (r.query_labels_warped != masks.db.labels) & r.overlap;
    r.label_changed_px = cv::countNonZero(r.label_changed_mask);
  }

  // Photometric measures inside the overlap. Grey = 0.114 B + 0.587 G + 0.299 R; the colour
  // normalisation (per-channel gain g_c and offset o_c on the query) is folded into one linear
  // transform BGR -> grey.
  r.query_bgr_warped = WarpLinear(query_bgr, H_query_to_db, ds);
  const cv::Vec3d grey_w(0.114, 0.587, 0.299);
  cv::Matx14d tq(grey_w[0], grey_w[1], grey_w[2], 0.0), td(grey_w[0], grey_w[1], grey_w[2], 0.0);
  if (options.colour_norm == ColourNorm::kMeanStd && r.overlap_px > 1) {
    cv::Scalar mq, sq, md, sd;
    cv::meanStdDev(r.query_bgr_warped, mq, sq, r.overlap);
    cv::meanStdDev(db_bgr, md, sd, r.overlap);
    double offset = 0.0;
    for (int c = 0; c < 3; ++c) {
      const double gain = sq[c] > 1e-6 ? sd[c] / sq[c] : 1.0;
      tq(0, c) = grey_w[c] * gain;
      offset += grey_w[c] * (md[c] - gain * mq[c]);
    }
    tq(0, 3) = offset;
  }
  Scratch& w = ThreadScratch();
  r.query_bgr_warped.convertTo(w.qf, CV_32FC3);
  db_bgr.convertTo(w.df, CV_32FC3);
  cv::transform(w.qf, w.gq, cv::Mat(tq));
  cv::transform(w.df, w.gd, cv::Mat(td));
  r.detected =
      DetectChange(db_bgr, r.query_bgr_warped, r.overlap, options.detect, options.scale_m_per_px);
  r.query_bgr_warped.setTo(cv::Scalar::all(0), r.overlap == 0);
  // Ssim uses the same scratch, but not qf/df/gq/gd.
  r.ssim = Ssim(w.gq, w.gd, r.overlap, options.ssim);
  r.ssim_changed_mask = (r.ssim.map < options.ssim_change_thresh) & r.overlap;
  r.ssim_changed_px = cv::countNonZero(r.ssim_changed_mask);
  cv::absdiff(w.gq, w.gd, w.diff);
  if (r.overlap_px > 0) {
    r.mean_abs_diff = cv::mean(w.diff, r.overlap)[0];
    cv::multiply(w.diff, w.diff, w.sq);
    r.rms_diff = std::sqrt(cv::mean(w.sq, r.overlap)[0]);
  }
  r.diff_changed_mask = (w.diff > options.diff_change_thresh) & r.overlap;
  r.diff_changed_px = cv::countNonZero(r.diff_changed_mask);
  r.time_ms = sw.ElapsedMs();
  return r;
}

namespace {

nlohmann::json IouJson(const IouStats& s) {
  return {{"iou", s.iou},
          {"both_empty", s.both_empty},
          {"intersection_px", s.intersection_px},
          {"union_px", s.union_px},
          {"query_px", s.a_px},
          {"db_px", s.b_px}};
}

std::string Num(double v) {
  std::ostringstream ss;
  ss << std::setprecision(6) << v;
  return ss.str();
}

}  // namespace

nlohmann::json ChangeResultToJson(const ChangeResult& r, const ChangeOptions& options) {
  nlohmann::json j;
  j["schema"] = "underloc.change/1";
  j["query_size"] = {r.query_size.width, r.query_size.height};
  j["db_size"] = {r.db_size.width, r.db_size.height};
  j["H_query_to_db"] = std::vector<double>(r.H_query_to_db.val, r.H_query_to_db.val + 9);
  nlohmann::json outline = nlohmann::json::array();
  for (const auto& p : r.query_outline_in_db) outline.push_back({p.x, p.y});
  j["query_outline_in_db"] = outline;
  j["mask_source"] = {{"query", r.query_mask_source}, {"db", r.db_mask_source}};
  j["overlap_px"] = r.overlap_px;
  j["overlap_fraction"] = r.overlap_fraction;
  j["iou"] = IouJson(r.iou);
  j["overlap_iou"] = IouJson(r.overlap_iou);
  j["changed_px"] = r.changed_px;
  j["changed_area_m2"] = r.changed_area_m2 ? nlohmann::json(*r.changed_area_m2) : nlohmann::json();
  j["overlap_area_m2"] = r.overlap_area_m2 ? nlohmann::json(*r.overlap_area_m2) : nlohmann::json();
  j["scale_m_per_px"] =
      options.scale_m_per_px > 0 ? nlohmann::json(options.scale_m_per_px) : nlohmann::json();
  j["instances"] = {{"query", r.query_instances}, {"db", r.db_instances}};
  j["ssim"] = {{"mean", r.ssim.mean},
               {"pixels", r.ssim.pixels},
               {"window", options.ssim.gaussian ? "gaussian" : "uniform"},
               {"window_px", options.ssim.window_px},
               {"sigma_px", options.ssim.sigma_px},
               {"colour_norm", ColourNormName(options.colour_norm)},
               {"change_thresh", options.ssim_change_thresh},
               {"changed_px", r.ssim_changed_px}};
  j["photometric"] = {{"mean_abs_diff", r.mean_abs_diff},
                      {"rms_diff", r.rms_diff},
                      {"change_thresh", options.diff_change_thresh},
                      {"changed_px", r.diff_changed_px}};
  const DetectResult& d = r.detected;
  j["detection"] = {
      {"method", "default"},
      {"changed_px", d.changed_px},
      {"changed_area_m2",
       options.scale_m_per_px > 0
           ? nlohmann::json(d.changed_px * options.scale_m_per_px * options.scale_m_per_px)
           : nlohmann::json()},
      {"regions", d.regions},
      {"threshold_high", d.threshold_high},
      {"threshold_low", d.threshold_low},
      {"min_region_px", d.min_region_px},
      {"noise_colour", {{"median", d.noise_colour_median}, {"sigma", d.noise_colour_sigma}}},
      {"norm_inlier_fraction", d.norm_inlier_fraction},
      {"norm_fit", NormFitName(d.norm_fit)},
      {"contrast_ratio", d.contrast_ratio},
      {"options", options.detect.ToJson()}};
  if (r.has_classes) {
    nlohmann::json pc = nlohmann::json::array();
    for (const auto& c : r.per_class) {
      nlohmann::json e = IouJson(c.stats);
      e["id"] = c.id;
      e["name"] = c.name;
      pc.push_back(e);
    }
    j["per_class_iou"] = pc;
    nlohmann::json rows = nlohmann::json::array();
    const std::size_t n = r.transitions.ids.size();
    for (std::size_t i = 0; i < n; ++i) {
      rows.push_back(std::vector<int64_t>(r.transitions.counts.begin() + i * n,
                                          r.transitions.counts.begin() + (i + 1) * n));
    }
    j["transitions"] = {{"rows", "database class"},
                        {"columns", "query class"},
                        {"ids", r.transitions.ids},
                        {"names", r.transitions.names},
                        {"counts", rows},
                        {"unchanged_px", r.transitions.Unchanged()},
                        {"changed_px", r.label_changed_px}};
  }
  j["time_ms"] = r.time_ms;
  return j;
}

std::string ChangeCsvHeader() {
  return "query,db,iou,overlap_iou,ssim,changed_px,changed_m2,overlap_px,iou_both_empty,"
         "mean_abs_diff\n";
}

std::string ChangeCsvRow(const std::string& query, const std::string& db, const ChangeResult& r) {
  std::ostringstream ss;
  ss << CsvEscape(query) << ',' << CsvEscape(db) << ',' << Num(r.iou.iou) << ','
     << Num(r.overlap_iou.iou) << ',' << Num(r.ssim.mean) << ',' << r.changed_px << ','
     << (r.changed_area_m2 ? Num(*r.changed_area_m2) : std::string()) << ',' << r.overlap_px << ','
     << (r.iou.both_empty ? 1 : 0) << ',' << Num(r.mean_abs_diff) << '\n';
  return ss.str();
}

}  // namespace underloc::change
