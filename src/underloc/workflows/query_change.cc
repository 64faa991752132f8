#include "underloc/workflows/query_change.h"

#include <algorithm>
#include <cstdio>
#include <sstream>

#include "underloc/change/change_map.h"
#include "underloc/change/regions.h"
#include "underloc/core/fs.h"
#include "underloc/core/progress.h"
#include "underloc/report/html.h"

namespace underloc::workflows {

int WriteChangeForQueryRun(const Index& index, const QueryRun& run,
                           const std::filesystem::path& out, const QueryChangeOptions& opt,
                           std::vector<std::string>* errors) {
  auto masks = change::MaskSource::Create(opt.masks);
  std::ostringstream csv;
  csv << change::ChangeCsvHeader();
  int n = 0, total = 0;
  for (const auto& r : run.results) total += r.accepted();
  Progress progress("query: change", total, opt.quiet);
  std::vector<std::vector<std::string>> rows;
  std::vector<report::HtmlPair> pairs;
  for (const auto& r : run.results) {
    if (!r.accepted()) continue;
    const auto& b = r.candidates[r.best];
    try {
      const cv::Mat qb = LoadImageBgr(r.query.path);
      const cv::Mat db = LoadImageBgr(index.path(b.db));
      change::MaskPair mp{masks->Masks(qb, r.query.path), masks->Masks(db, index.path(b.db))};
      const auto cr = change::CompareRegisteredPair(qb, db, b.registration.H, mp, opt.compare);
      csv << change::ChangeCsvRow(r.query.key, index.key(b.db), cr);
      char iou[32], ssim[32];
      std::snprintf(iou, sizeof iou, "%.3f", cr.iou.iou);
      std::snprintf(ssim, sizeof ssim, "%.3f", cr.ssim.mean);
      rows.push_back({r.query.key, index.key(b.db), std::to_string(b.registration.num_inliers), iou,
                      ssim, std::to_string(cr.detected.changed_px)});
      if (n < opt.draw_pairs) {
        change::WriteChangeArtefacts(out / "change" / std::to_string(n), db, cr, opt.compare);
        const change::TrackResult tr =
            cr.has_classes ? change::TrackRegisteredVisits({cr}, change::TrackOptions{})
                           : change::TrackResult{};
        pairs.push_back(change::HtmlPairOf(
            r.query.key + " -> " + index.key(b.db) + " (change/" + std::to_string(n) + ")", qb, db,
            cr, cr.has_classes ? &tr : nullptr));
      }
      ++n;
    } catch (const std::exception& e) {
      if (errors) errors->push_back(r.query.key + " -> " + index.key(b.db) + ": " + e.what());
    }
    progress.Tick();
  }
  progress.Finish();
  WriteFileAtomic(out / "change.csv", csv.str());
  report::HtmlReport page("UnderLoc query: change of the accepted best matches");
  page.Paragraph(std::to_string(n) + " accepted best matches compared; the first " +
                 std::to_string(std::min(n, opt.draw_pairs)) + " are drawn below.");
  page.Table({"query", "database image", "inliers", "mask IoU", "SSIM", "detected change (px)"},
             rows);
  page.Heading("Pairs");
  for (const auto& p : pairs) page.Pair(p);
  page.Write(out / "report.html");
  return n;
}

}  // namespace underloc::workflows
