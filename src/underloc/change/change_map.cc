#include "underloc/change/change_map.h"

#include <opencv2/imgproc.hpp>

#include "underloc/core/error.h"
#include "underloc/core/fs.h"

namespace underloc::change {

void ChangeMapOptions::Check() const {
  auto fail = [](const std::string& m) { throw OptionError("ChangeMapOptions." + m); };
  if (!(alpha >= 0.0 && alpha <= 1.0)) fail("alpha must be in [0, 1]");
  if (!(outside_dim >= 0.0 && outside_dim <= 1.0)) fail("outside_dim must be in [0, 1]");
  if (outline_px < 0 || outline_px > 20) fail("outline_px must be in 0..20");
}

namespace {

void CheckInputs(const cv::Mat& db_bgr, const ChangeResult& r) {
  if (db_bgr.type() != CV_8UC3 || db_bgr.size() != r.db_size || r.overlap.size() != r.db_size) {
    throw Error("change map: the database image does not match the comparison result");
  }
}

void DrawOutline(cv::Mat& img, const ChangeResult& r, int thickness) {
  if (thickness <= 0 || r.query_outline_in_db.size() != 4) return;
  constexpr int kShift = 4;  // sub-pixel drawing: coordinates in 1/16 px
  std::vector<cv::Point> poly;
  for (const auto& p : r.query_outline_in_db) {
    poly.emplace_back(cvRound(p.x * (1 << kShift)), cvRound(p.y * (1 << kShift)));
  }
  cv::polylines(img, poly, true, cv::Scalar(kOutlineBgr), thickness, cv::LINE_AA, kShift);
}

void Dim(cv::Mat& img, const cv::Mat& overlap, double factor) {
  cv::Mat dimmed;
  img.convertTo(dimmed, -1, factor);
  dimmed.copyTo(img, overlap == 0);
}

}  // namespace

cv::Mat RenderChangeMap(const cv::Mat& db_bgr, const ChangeResult& r,
                        const ChangeMapOptions& options) {
  options.Check();
  CheckInputs(db_bgr, r);
  cv::Mat out = db_bgr.clone();
  Dim(out, r.overlap, options.outside_dim);
  const double a = options.alpha;
  for (int y = 0; y < out.rows; ++y) {
    const uchar* q = r.query_mask_warped.ptr<uchar>(y);
    const uchar* d = r.db_mask.ptr<uchar>(y);
    const uchar* o = r.overlap.ptr<uchar>(y);
    cv::Vec3b* px = out.ptr<cv::Vec3b>(y);
    for (int x = 0; x < out.cols; ++x) {
      if (options.overlap_only && !o[x]) continue;
      const cv::Vec3b* c = nullptr;
      if (q[x] && d[x]) {
        c = &kIntersectionBgr;
      } else if (q[x]) {
        c = &kQueryOnlyBgr;
      } else if (d[x]) {
        c = &kDbOnlyBgr;
      }
      if (!c) continue;
      for (int k = 0; k < 3; ++k) {
        px[x][k] = cv::saturate_cast<uchar>((1.0 - a) * px[x][k] + a * (*c)[k]);
      }
    }
  }
  DrawOutline(out, r, options.outline_px);
  return out;
}

cv::Mat RenderWarpOverlay(const cv::Mat& db_bgr, const ChangeResult& r,
                          const std::vector<KeypointPair>& keypoints,
                          const ChangeMapOptions& options) {
  options.Check();
  CheckInputs(db_bgr, r);
  cv::Mat out = db_bgr.clone();
  Dim(out, r.overlap, options.outside_dim);
  if (!r.query_bgr_warped.empty()) {
    cv::Mat blend;
    cv::addWeighted(db_bgr, 0.5, r.query_bgr_warped, 0.5, 0.0, blend);
    blend.copyTo(out, r.overlap);
  }
  DrawOutline(out, r, options.outline_px);
  const cv::Scalar blue(kDbOnlyBgr), orange(kQueryOnlyBgr), yellow(kOutlineBgr);
  for (const auto& kp : keypoints) {
    const cv::Vec3d h = r.H_query_to_db * cv::Vec3d(kp.query_px.x, kp.query_px.y, 1.0);
    if (std::abs(h[2]) < 1e-12) continue;
    const cv::Point2d proj(h[0] / h[2], h[1] / h[2]);
    const cv::Point pd(cvRound(kp.db_px.x), cvRound(kp.db_px.y));
    const cv::Point pp(cvRound(proj.x), cvRound(proj.y));
    cv::line(out, pd, pp, yellow, 1, cv::LINE_AA);
    cv::circle(out, pd, 4, blue, 1, cv::LINE_AA);
    cv::drawMarker(out, pp, orange, cv::MARKER_CROSS, 8, 1, cv::LINE_AA);
  }
  return out;
}

cv::Mat RenderLabels(const cv::Mat& labels, const ClassTable& table) {
  CV_Assert(labels.type() == CV_16U);
  std::vector<cv::Vec3b> lut(65536, cv::Vec3b(0, 0, 0));
  for (const auto& c : table.classes) lut[c.id] = c.colour_bgr;
  cv::Mat out(labels.size(), CV_8UC3);
  for (int y = 0; y < labels.rows; ++y) {
    const auto* l = labels.ptr<uint16_t>(y);
    cv::Vec3b* o = out.ptr<cv::Vec3b>(y);
    for (int x = 0; x < labels.cols; ++x) o[x] = lut[l[x]];
  }
  return out;
}

}  // namespace underloc::change

namespace underloc::change {

nlohmann::json WriteChangeArtefacts(const std::filesystem::path& dir, const cv::Mat& db_bgr,
                                    const ChangeResult& r, const ChangeOptions& options,
                                    const std::vector<KeypointPair>& keypoints,
                                    const ChangeMapOptions& map_options) {
  std::filesystem::create_directories(dir);
  nlohmann::json files = nlohmann::json::object();
  auto put = [&](const std::string& key, const std::string& name, const cv::Mat& img) {
    WritePngAtomic(dir / name, img);
    files[key] = name;
  };
  put("change_map", "change_map.png", RenderChangeMap(db_bgr, r, map_options));
  put("warp_overlay", "warp_overlay.png", RenderWarpOverlay(db_bgr, r, keypoints, map_options));
  put("query_mask_warped", "query_mask_warped.png", r.query_mask_warped);
  put("db_mask", "db_mask.png", r.db_mask);
  put("overlap", "overlap.png", r.overlap);
  put("changed", "changed.png", r.changed_mask);
  if (!r.detected.changed.empty()) put("detected", "detected.png", r.detected.changed);
  cv::Mat ssim8;
  r.ssim.map.convertTo(ssim8, CV_8U, 255.0);  // saturates negatives to 0
  ssim8.setTo(0, r.overlap == 0);
  put("ssim_map", "ssim_map.png", ssim8);
  if (r.has_classes) {
    put("labels_db", "labels_db.png", RenderLabels(r.db_labels, r.classes));
    put("labels_query_warped", "labels_query_warped.png",
        RenderLabels(r.query_labels_warped, r.classes));
    put("label_changed", "label_changed.png", r.label_changed_mask);
  }
  nlohmann::json j = ChangeResultToJson(r, options);
  j["files"] = files;
  WriteJsonAtomic(dir / "change.json", j);
  return j;
}

cv::Mat RenderDetectedChange(const cv::Mat& db_bgr, const ChangeResult& r,
                             const ChangeMapOptions& o) {
  o.Check();
  cv::Mat out = db_bgr.clone();
  for (int y = 0; y < out.rows; ++y) {
    auto* px = out.ptr<cv::Vec3b>(y);
    const uchar* ov = r.overlap.empty() ? nullptr : r.overlap.ptr<uchar>(y);
    const uchar* ch = r.detected.changed.empty() ? nullptr : r.detected.changed.ptr<uchar>(y);
    for (int x = 0; x < out.cols; ++x) {
      if (ov && !ov[x]) {
        px[x] = px[x] * o.outside_dim;
      } else if (ch && ch[x]) {
        px[x] = px[x] * (1 - o.alpha) + cv::Vec3b(30, 30, 230) * o.alpha;
      }
    }
  }
  return out;
}

report::HtmlPair HtmlPairOf(const std::string& title, const cv::Mat& query_bgr,
                            const cv::Mat& db_bgr, const ChangeResult& r,
                            const TrackResult* tracking, const ChangeMapOptions& o) {
  report::HtmlPair p;
  p.title = title;
  p.query = query_bgr;
  p.db = db_bgr;
  p.query_warped = r.query_bgr_warped;
  p.change_map = RenderChangeMap(db_bgr, r, o);
  p.extra.push_back({"detected change (default detector)", RenderDetectedChange(db_bgr, r, o)});
  if (tracking && tracking->visits.size() > 1)
    p.region_labels = DrawRegionLabels(db_bgr, *tracking, 1);
  char buf[96];
  auto num = [&](double v, const char* fmt) {
    std::snprintf(buf, sizeof buf, fmt, v);
    return std::string(buf);
  };
  p.facts = {{"overlap of the database image", num(100 * r.overlap_fraction, "%.1f %%")},
             {"mask IoU (paper)", num(r.iou.iou, "%.3f")},
             {"mask IoU inside the overlap", num(r.overlap_iou.iou, "%.3f")},
             {"SSIM inside the overlap", num(r.ssim.mean, "%.3f")},
             {"detected change", std::to_string(r.detected.changed_px) + " px in " +
                                     std::to_string(r.detected.regions) + " regions"}};
  if (r.changed_area_m2)
    p.facts.push_back({"mask change area", num(*r.changed_area_m2, "%.4f m²")});
  std::string legend =
      "Change map: green both masks, orange query only, blue database only, yellow the query's "
      "frame; detected change in red.";
  if (tracking) {
    std::string counts;
    const nlohmann::json c = tracking->Counts();
    for (const auto& [label, n] : c.items()) {
      if (n.get<int>() == 0) continue;
      if (!counts.empty()) counts += ", ";
      counts += label;
      counts += ' ';
      counts += std::to_string(n.get<int>());
    }
    p.facts.push_back({"region transitions", counts.empty() ? "none" : counts});
    legend +=
        " Region labels: green born, red dead, blue grow, orange shrink, grey same, magenta "
        "split, yellow fuse.";
  }
  p.legend = legend;
  return p;
}

}  // namespace underloc::change
