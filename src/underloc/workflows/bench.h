#pragma once
// `underloc bench`: the SQUIDLE+ VPR benchmark protocol (paper §V) on two position-tagged image
// sets: ground truth by radius, every method run, all metrics, plots and report
// (docs/benchmark.md).
#include <filesystem>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "underloc/datasets/sequence.h"
#include "underloc/eval/footprint.h"
#include "underloc/eval/ground_truth.h"
#include "underloc/eval/metrics.h"
#include "underloc/pipeline/index.h"
#include "underloc/pipeline/query.h"

namespace underloc::workflows {

struct BenchOptions {
  std::string protocol = "underloc";  // the named preset last applied (recorded only)
  double radius_m = 5.0;              // positive when distance <= radius_m (> 0)
  // "planar": distance in the sequences' metric plane (UTM or local); "haversine": great-circle
  // distance of the latitude/longitude recovered from the UTM positions (the authors' code),
  // 3-D Euclidean for sequences without a UTM zone (their Eiffel Tower SfM frame).
  std::string distance = "planar";
  // Ground truth: "radius" (distance <= radius_m) or "footprint" (the seafloor footprints overlap
  // by >= min_overlap of the smaller one; eval/footprint.h). Footprints need per image a position,
  // an altitude (altitude_m, else z above a seafloor at z = 0 as the simulator writes), an
  // attitude (navigation heading/pitch/roll, else a downward camera-to-world orientation) and the
  // camera (the sequence's calibration with its image size, else footprint_hfov_deg at
  // footprint_aspect). Without them for any image the bench falls back to radius with a note.
  std::string ground_truth = "radius";
  double min_overlap = 0.5;       // (0, 1]
  double footprint_hfov_deg = 0;  // > 0: horizontal field of view for sequences without calibration
  double footprint_aspect = 4.0 / 3.0;   // width / height with footprint_hfov_deg
  std::vector<int> ks = {1, 5, 10, 20};  // Recall@K
  // Confidence of the global methods: "cosine" similarity, or "inverse_squared_l2" =
  // 1 / ||a − b||² of the unit descriptors (the authors' VPR similarity matrices).
  std::string similarity = "cosine";
  std::string recall_denominator = "all";  // all | with_positive (eval::EvalOptions)
  std::string pr_thresholds = "distinct";  // distinct | linspace (eval::EvalOptions)
  int pr_num_thresholds = 100;
  std::string pr_area = "step";  // step | trapezoid (eval::EvalOptions)
  std::string top1 = "first";    // first | argmax (eval::EvalOptions)
  // Methods: global (descriptor alone), rerank (global top-K + inlier rerank), rerank_gate (same,
  // best match dropped when its reprojection error > chi), bruteforce (every query x every DB
  // image, ranked by inliers), random (Monte Carlo + closed form). global, rerank and rerank_gate
  // take an optional global descriptor, "global:NAME" (e.g. global:vlad,global:megaloc): without
  // one they use index.global; with another, an index of it is built in OUT/index-NAME (the local
  // features hard-linked from OUT/index) and its queries written to OUT/query-NAME. The learned
  // model options of index.global.model (file, size, normalisation) serve the learned descriptor
  // asked for; further learned ones find their file in index.global.model.model_dir.
  std::vector<std::string> methods = {"global", "rerank", "rerank_gate", "bruteforce", "random"};
  long long max_pairs = 20000;  // bruteforce is skipped (with a note) above |Q| x |D| pairs
  int trials = 1000;            // random guesser Monte Carlo trials per query
  uint64_t seed = 42;           // random guesser seed
  IndexOptions index;           // database index (built or resumed in OUT/index)
  QueryOptions query;           // top_k = rerank candidates, registration, threads
  bool quiet = false;
  void Check() const;
  eval::EvalOptions Evaluation() const;  // the metric settings above, chi from the registration
};

// The images of a dataset as pipeline items: key = the image's name, its navigation (heading,
// altitude) kept for navigation-normalised views. with_position_only: only the images that have
// a position (benchmarks), their indices in the sequence into `source` when given.
std::vector<ImageItem> SequenceItems(const datasets::Sequence& seq, bool with_position_only = false,
                                     std::vector<std::size_t>* source = nullptr);

// Named benchmark protocols (docs/benchmark.md lists every setting and difference):
//  underloc        our defaults;
//  underloc-code   the authors' public code (bev-gorry/underloc) exactly: K 1..100, queries with
//                  a positive as denominator, haversine, 1/L2² similarity, 100 linspace PR
//                  thresholds and trapezoid area, match-count rerank, RANSAC 5 px from >= 10
//                  matches, mean-distance reprojection error over all matches, area-preserving
//                  640x480 resize, 10 random draws (seeded);
//  underloc-paper  the paper's text: inlier-count rerank, RMSE reprojection error over the
//                  correspondences, every query in the denominator;
//  vpr-eval        gmberton/VPR-methods-evaluation: every query in the denominator, 25 m,
//                  K 1, 5, 10, 20.
std::vector<std::string> BenchProtocolNames();
// Options with `name`'s settings over the defaults; OptionError for an unknown name.
BenchOptions BenchProtocol(const std::string& name);
// The protocol's default radius in metres, 0 when the dataset's radius must be given.
double BenchProtocolRadius(const std::string& name);

struct BenchOutcome {
  eval::GroundTruth ground_truth;
  std::vector<eval::MethodResult> results;
  QueryRun query_run;                    // the hierarchical method's run (for further stages)
  std::vector<std::size_t> db_image;     // index row -> image in the DB sequence
  std::vector<std::size_t> query_image;  // query row -> image in the query sequence
  std::vector<std::string> notes;        // e.g. skipped methods
  std::vector<std::string> skipped;      // methods not run (each with its reason in notes)
  std::string ground_truth_used;         // "radius" or "footprint"
  // With the footprint ground truth: every method again under the radius ground truth.
  std::vector<eval::MethodResult> results_under_radius;
};

// The ground truth of a benchmark as the options ask for it: the radius one always, the footprint
// one when asked and possible (else the radius with a note). Rows are the listed images (those
// with a position), in the given order.
struct BenchGroundTruth {
  eval::GroundTruth gt;                            // the one used
  eval::GroundTruth radius;                        // distance <= radius_m
  std::string kind;                                // "radius" | "footprint"
  std::string distance;                            // "planar" | "haversine" | "euclidean-3d"
  std::vector<std::size_t> db_image, query_image;  // rows -> sequence images
  std::vector<std::optional<eval::Polygon>> db_footprints, query_footprints;
  std::vector<std::string> notes;
  nlohmann::json footprint_info;  // null unless kind == "footprint"
};
BenchGroundTruth MakeBenchGroundTruth(const datasets::Sequence& db,
                                      const datasets::Sequence& queries,
                                      const std::vector<std::size_t>& db_image,
                                      const std::vector<std::size_t>& query_image,
                                      const BenchOptions& options);
// ground_truth.csv: query,db,query_name,db_name,distance_m,overlap,iou for every positive pair
// (overlap and IoU empty where a footprint is missing). Written atomically.
void WriteGroundTruthCsv(const std::filesystem::path& path, const BenchGroundTruth& gt,
                         const datasets::Sequence& db, const datasets::Sequence& queries);

// Runs the benchmark and writes OUT/{results.json, recall.csv, timing.csv, pr_*.csv, best_*.csv,
// plots, report.md}, OUT/index/ and OUT/query/{matches.csv, homographies.json, summary.json}.
// Images without a position are left out (counted in results.json). When a sequence is
// positions-only, only the methods that need no pixels run (random) and the others are listed in
// BenchOutcome::skipped with the reason; no index is built.
BenchOutcome RunBench(const datasets::Sequence& db, const datasets::Sequence& queries,
                      const std::filesystem::path& out, const BenchOptions& options,
                      const std::string& title = "");

// Every later visit against every earlier one (a survey site revisited 3–4 times, e.g. the Eiffel
// Tower 2015/16/18/20 or the simulator's visits): RunBench of (visits[i] as database, visits[j]
// as queries) for each i < j into OUT/v<i+1>_vs_v<j+1>/ (the index of a database visit built once,
// in OUT/index-v<i+1>/, and shared), then OUT/visits.json and OUT/visits.md with one matrix per
// method and K (rows: query visit, columns: database visit). Throws OptionError for fewer than 2.
struct VisitPair {
  int db = 0, query = 0;  // 0-based visit indices, db < query
  BenchOutcome outcome;
};
std::vector<VisitPair> RunMultiVisitBench(const std::vector<datasets::Sequence>& visits,
                                          const std::filesystem::path& out,
                                          const BenchOptions& options);

}  // namespace underloc::workflows
