#include "underloc/workflows/query_change.h"

#include <sstream>

#include "underloc/change/change_map.h"
#include "underloc/core/fs.h"
#include "underloc/core/progress.h"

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
  for (const auto& r : run.results) {
    if (!r.accepted()) continue;
    const auto& b = r.candidates[r.best];
    try {
      const cv::Mat qb = LoadImageBgr(r.query.path);
      const cv::Mat db = LoadImageBgr(index.path(b.db));
      change::MaskPair mp{masks->Masks(qb, r.query.path), masks->Masks(db, index.path(b.db))};
      const auto cr = change::CompareRegisteredPair(qb, db, b.registration.H, mp, opt.compare);
      csv << change::ChangeCsvRow(r.query.key, index.key(b.db), cr);
      if (n < opt.draw_pairs)
        change::WriteChangeArtefacts(out / "change" / std::to_string(n), db, cr, opt.compare);
      ++n;
    } catch (const std::exception& e) {
      if (errors) errors->push_back(r.query.key + " -> " + index.key(b.db) + ": " + e.what());
    }
    progress.Tick();
  }
  progress.Finish();
  WriteFileAtomic(out / "change.csv", csv.str());
  return n;
}

}  // namespace underloc::workflows
