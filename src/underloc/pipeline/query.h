#pragma once
// Hierarchical relocalisation of query images against an index (paper §IV): global top-K, rerank
// by homography inlier count, bidirectional-reprojection gate on the best candidate.
#include <filesystem>
#include <limits>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "underloc/pipeline/index.h"
#include "underloc/pipeline/registration.h"

namespace underloc {

struct QueryOptions {
  int top_k = 10;  // candidates from global retrieval that are matched (>= 1; clamped to |DB|)
  // Global neighbours listed per query (>= top_k; 0 = top_k). Those beyond top_k are not matched
  // (CandidateResult::verified = false); benchmarks use them for Recall@K with K > top_k.
  int retrieve_k = 0;
  bool rerank = true;  // false: global ranking only (best = rank 1, still verified)
  // Coarse-to-fine: candidates are reranked by matching only the strongest `rerank_keypoints` of
  // each image (fast), then the winner is registered again with all keypoints for the final H and
  // the reprojection gate. 0 = rerank with all keypoints (slowest, single pass).
  int rerank_keypoints = 1024;
  // What the rerank ranks by: "inliers" (homography inliers, the paper's reading) or "matches"
  // (the correspondences the matcher kept, the authors' code); ties keep the better global rank.
  std::string rerank_score = "inliers";
  // Also record, per query, the lowest global similarity over the whole database
  // (QueryResult::global_score_min; one more pass over the descriptors), for benchmarks whose
  // thresholds span the full similarity matrix.
  bool global_score_range = false;
  // A query without a heading against an index of upright north-up views (--normalize nav) is
  // described at this many evenly spaced headings and the one whose nearest database image is
  // most similar is kept (0: described once, rotation-invariantly, which matches upright views
  // poorly). Costs that many extractions for those queries only. 24 (15° apart, at most 7.5°
  // off): upright SIFT 15° off its heading failed where 0° registered (docs/accuracy.md).
  int heading_search = 24;
  MatcherOptions matcher;
  RegistrationOptions registration;
  int threads = 2;  // worker threads (>= 1), used as `parallel` says
  // How the threads are used: "queries" = one query per thread (throughput: many queries);
  // "within" = all threads on one query at a time (latency: SIFT's parallel detection and
  // description, the top-K candidates matched concurrently, MAGSAC++ restarts concurrently);
  // "auto" = within when there are fewer queries than threads. Results are identical in every mode.
  std::string parallel = "auto";
  bool strict = false;  // a bad query image aborts the run
  bool quiet = false;
  // The query camera's calibration: query images are undistorted with it when it has
  // distortion (the database's own calibration is the index's); none: used as they are.
  std::optional<PinholeCalibration> calibration;
  void Check() const;
  nlohmann::json ToJson() const;
  // Inverse of ToJson; missing keys keep defaults, wrong types throw Error naming the field.
  static QueryOptions FromJson(const nlohmann::json& j);
};

struct CandidateResult {
  int db = -1;             // database row in the index
  int rank = 0;            // 1-based global retrieval rank
  float global_score = 0;  // cosine similarity of the global descriptors
  // Rerank pass (strongest rerank_keypoints); for the best candidate this is replaced by the final
  // full-keypoint registration, so its num_inliers / H / error are the final ones.
  RegistrationResult registration;
  bool final_pass = false;  // registration comes from the full-keypoint pass
  bool verified = true;     // false: listed by retrieval only (rank > top_k), not matched
};

struct StageTimes {
  double load_ms = 0, extract_ms = 0, global_ms = 0, retrieve_ms = 0, match_ms = 0,
         verify_ms = 0;  // verify: final pass on the best
  double total_ms() const {
    return load_ms + extract_ms + global_ms + retrieve_ms + match_ms + verify_ms;
  }
};

struct QueryResult {
  ImageItem query;
  bool ok = false;  // false: the query image itself failed (see error)
  std::string error;
  std::vector<CandidateResult> candidates;  // in global rank order
  int best = -1;  // index into candidates (highest rerank_score; ties: better rank)
  // Lowest cosine similarity to any database image (NaN unless options.global_score_range).
  float global_score_min = std::numeric_limits<float>::quiet_NaN();
  bool accepted() const { return best >= 0 && candidates[best].registration.accepted; }
  std::vector<std::string> warnings;  // e.g. identical to a database image
  StageTimes times;
};

struct QueryRun {
  std::vector<QueryResult> results;
  double wall_ms = 0;
  int top_k_used = 0;
  std::string parallel;  // the mode used: queries | within
  std::vector<std::string> warnings;
};

// Relocalises query images against an index: the library's entry point for one image at a time
// (Query) and for a batch (Run, what `underloc query` does). Holds the matchers and the feature
// extractor, so it is made once per index and options. Refuses an index whose local features
// this build would not make the same way (e.g. another model file): the Error gives both tags.
// The index must outlive the relocalizer. Thread settings are applied per call and restored.
class Relocalizer {
 public:
  explicit Relocalizer(const Index& index, QueryOptions options = {});
  ~Relocalizer();
  Relocalizer(const Relocalizer&) = delete;
  Relocalizer& operator=(const Relocalizer&) = delete;

  // One 8-bit BGR image in original pixels (undistorted with options.calibration when distorted),
  // with its navigation when the index uses navigation-normalised views.
  // Throws Error when the image is unusable. Serialised: concurrent calls wait for each other.
  QueryResult Query(const cv::Mat& bgr, const std::string& key = "query",
                    const std::optional<ImageNav>& nav = std::nullopt) const;
  // Every query file; never throws for a bad query image unless options.strict.
  QueryRun Run(const std::vector<ImageItem>& queries) const;

  const QueryOptions& options() const;
  const Index& index() const;

 private:
  struct State;
  std::unique_ptr<State> state_;
};

// Runs every query: Relocalizer(index, options).Run(queries).
QueryRun RunQueries(const Index& index, const std::vector<ImageItem>& queries,
                    const QueryOptions& options);

// Writes matches.csv, homographies.json and summary.json into `out` (atomically, each).
void WriteQueryOutputs(const Index& index, const QueryRun& run, const QueryOptions& options,
                       const std::filesystem::path& out);

// Sharded queries (docs/scale.md). The I-th of N contiguous slices of `queries` (items
// [I·n/N, (I+1)·n/N)); throws OptionError unless 0 <= I < N.
std::vector<ImageItem> QueryShardSlice(const std::vector<ImageItem>& queries, int shard,
                                       int shards);
// Writes OUT/query_shard.json for the outputs of one shard's run (which queries it holds).
void WriteQueryShardMarker(const std::filesystem::path& out, int shard, int shards,
                           std::size_t queries_total, const QueryRun& run);
// Joins the outputs of the shards 0..N-1 of one query set (each written by WriteQueryOutputs
// and WriteQueryShardMarker) into `out`: matches.csv, homographies.json and summary.json equal
// to those of an unsharded run but for the timings (summed) and the thread mode. A missing,
// duplicated or mismatched shard (other index, options or query set) throws Error naming it.
void MergeQueryOutputs(const std::vector<std::filesystem::path>& parts,
                       const std::filesystem::path& out);

}  // namespace underloc
