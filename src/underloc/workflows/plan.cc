#include "underloc/workflows/plan.h"

#include <algorithm>
#include <map>
#include <nlohmann/json.hpp>
#include <queue>
#include <sstream>

#include "underloc/core/error.h"
#include "underloc/core/fs.h"
#include "underloc/datasets/csv.h"

namespace underloc::workflows {
namespace fs = std::filesystem;

void PlanOptions::Check() const { bench.Check(); }

std::vector<int> GreedyCover(const eval::GroundTruth& gt, std::vector<std::size_t>* gains) {
  std::vector<std::vector<std::size_t>> covers(
      gt.num_db());  // db row -> queries it is positive for
  for (std::size_t q = 0; q < gt.num_queries(); ++q)
    for (int d : gt.Positives(q)) covers[d].push_back(q);
  std::vector<char> covered(gt.num_queries(), 0);
  // Lazy greedy: a stale gain is recomputed when it reaches the top (gains only shrink).
  using Entry = std::pair<std::size_t, int>;  // (gain, -row): larger gain, then lower row first
  std::priority_queue<Entry> heap;
  for (std::size_t d = 0; d < covers.size(); ++d)
    if (!covers[d].empty()) heap.push({covers[d].size(), -static_cast<int>(d)});
  std::vector<int> out;
  if (gains) gains->clear();
  while (!heap.empty()) {
    const auto [gain, neg] = heap.top();
    heap.pop();
    const int d = -neg;
    std::size_t now = 0;
    for (std::size_t q : covers[d]) now += covered[q] ? 0 : 1;
    if (now == 0) continue;
    if (now < gain) {
      heap.push({now, neg});
      continue;
    }
    for (std::size_t q : covers[d]) covered[q] = 1;
    out.push_back(d);
    if (gains) gains->push_back(now);
  }
  return out;
}

namespace {
// import_map.csv (path_rgb_0 -> source_path) when the sequence was imported, else empty.
std::map<std::string, std::string> Sources(const datasets::Sequence& seq) {
  std::map<std::string, std::string> out;
  const fs::path p = seq.root / "import_map.csv";
  if (!fs::is_regular_file(p)) return out;
  const auto t = datasets::ReadCsv(p);
  const int name = t.Column("path_rgb_0"), src = t.Column("source_path");
  if (name < 0 || src < 0) return out;
  for (const auto& row : t.rows) out[t.Field(row, name)] = t.Field(row, src);
  return out;
}

}  // namespace

PlanOutcome RunPlan(const datasets::Sequence& db, const datasets::Sequence& queries,
                    const fs::path& out, const PlanOptions& options) {
  options.Check();
  std::vector<std::size_t> db_image, query_image;
  for (std::size_t i = 0; i < db.images.size(); ++i)
    if (db.images[i].position) db_image.push_back(i);
  for (std::size_t i = 0; i < queries.images.size(); ++i)
    if (queries.images[i].position) query_image.push_back(i);
  if (db_image.empty())
    throw Error("plan: no database image has a position (" + db.root.string() + ")");
  if (query_image.empty())
    throw Error("plan: no query image has a position (" + queries.root.string() + ")");
  PlanOutcome o;
  o.ground_truth = MakeBenchGroundTruth(db, queries, db_image, query_image, options.bench);
  const eval::GroundTruth& gt = o.ground_truth.gt;
  for (int k : options.bench.ks) o.random_recall.push_back(eval::RandomRecallClosedForm(gt, k));
  o.cover = GreedyCover(gt, &o.cover_gain);
  std::vector<char> any(gt.num_db(), 0);
  for (std::size_t q = 0; q < gt.num_queries(); ++q)
    for (int d : gt.Positives(q)) any[d] = 1;
  o.db_with_any_positive = static_cast<std::size_t>(std::count(any.begin(), any.end(), 1));

  fs::create_directories(out);
  const auto sources = Sources(db);
  std::ostringstream csv;
  csv << "db_row,name,source,queries_newly_covered\n";
  for (std::size_t i = 0; i < o.cover.size(); ++i) {
    const auto& im = db.images[o.ground_truth.db_image[o.cover[i]]];
    const auto it = sources.find(im.name);
    csv << o.cover[i] << ',' << CsvEscape(im.name) << ','
        << CsvEscape(it != sources.end() ? it->second : im.path.string()) << ',' << o.cover_gain[i]
        << '\n';
  }
  WriteFileAtomic(out / "download.csv", csv.str());
  WriteGroundTruthCsv(out / "ground_truth.csv", o.ground_truth, db, queries);
  std::vector<std::size_t> counts;
  for (std::size_t q = 0; q < gt.num_queries(); ++q) counts.push_back(gt.Positives(q).size());
  std::sort(counts.begin(), counts.end());
  nlohmann::json random = nlohmann::json::object();
  for (std::size_t i = 0; i < options.bench.ks.size(); ++i)
    random[std::to_string(options.bench.ks[i])] = o.random_recall[i];
  const nlohmann::json j = {
      {"schema", "underloc.plan/1"},
      {"db", {{"name", db.name}, {"root", db.root.string()}, {"images", gt.num_db()}}},
      {"queries",
       {{"name", queries.name}, {"root", queries.root.string()}, {"images", gt.num_queries()}}},
      {"ground_truth", o.ground_truth.kind},
      {"distance", o.ground_truth.distance},
      {"radius_m", options.bench.radius_m},
      {"min_overlap", options.bench.min_overlap},
      {"footprint", o.ground_truth.footprint_info},
      {"queries_with_positive", gt.NumQueriesWithPositive()},
      {"positive_pairs", gt.NumPositivePairs()},
      {"positives_per_query",
       {{"mean",
         gt.num_queries() ? static_cast<double>(gt.NumPositivePairs()) / gt.num_queries() : 0.0},
        {"median", counts.empty() ? 0 : counts[counts.size() / 2]},
        {"max", counts.empty() ? 0 : counts.back()}}},
      {"random_recall_closed_form", random},
      {"db_with_any_positive", o.db_with_any_positive},
      {"cover_size", o.cover.size()},
      {"notes", o.ground_truth.notes}};
  WriteJsonAtomic(out / "plan.json", j);
  return o;
}

}  // namespace underloc::workflows
