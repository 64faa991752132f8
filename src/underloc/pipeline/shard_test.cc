// Sharded indexing: shards writing into one folder, or into their own folders joined by
// MergeShards, give an index byte-identical to a single-machine run; bad shard sets are refused.
#include <gtest/gtest.h>

#include <map>

#include "underloc/core/error.h"
#include "underloc/core/fs.h"
#include "underloc/pipeline/index.h"
#include "underloc/pipeline/query.h"
#include "underloc/pipeline/synthetic_views.h"

namespace underloc {
namespace {
namespace fs = std::filesystem;

fs::path Tmp(const std::string& name) {
  const fs::path d = fs::path(UNDERLOC_TEST_TMP) / "pipeline_shard" / name;
  fs::remove_all(d);
  return d;
}

// Every file of an index folder but the shard reports, by relative path.
std::map<std::string, std::string> Artefacts(const fs::path& dir) {
  std::map<std::string, std::string> out;
  for (const auto& e : fs::recursive_directory_iterator(dir)) {
    const std::string rel = fs::relative(e.path(), dir).generic_string();
    if (!e.is_regular_file() || rel.rfind("shards/", 0) == 0) continue;
    out[rel] = ReadFileToString(e.path());
  }
  return out;
}

IndexOptions Options() {
  IndexOptions o;
  o.global.vlad.num_clusters = 8;
  o.threads = 1;
  o.quiet = true;
  return o;
}

TEST(ShardedIndex, ByteIdenticalToOneMachine) {
  const auto survey = testing::WriteSyntheticSurvey(Tmp("survey"), 10, {});
  const auto items = ImageItemsFromFolder(survey.db);
  ASSERT_EQ(items.size(), 10u);
  const fs::path single = Tmp("single");
  BuildIndex(items, single, Options());
  const auto expected = Artefacts(single);
  ASSERT_TRUE(expected.count("index.json") && expected.count("global.bin"));

  // Three shards into one shared folder, then a plain run finishes it.
  const fs::path shared = Tmp("shared");
  for (int i = 0; i < 3; ++i) {
    IndexOptions o = Options();
    o.shard = i;
    o.shards = 3;
    const IndexSummary s = BuildIndex(items, shared, o);
    EXPECT_EQ(s.extracted, static_cast<int>(10 * (i + 1) / 3 - 10 * i / 3));
    EXPECT_FALSE(fs::exists(shared / "index.json"));  // no shared file from a shard
  }
  EXPECT_TRUE(fs::exists(shared / "shards" / "shard-2-of-3.json"));
  const IndexSummary finish = BuildIndex(items, shared, Options());
  EXPECT_EQ(finish.extracted, 0);
  EXPECT_EQ(finish.reused, 10);
  EXPECT_EQ(Artefacts(shared), expected);

  // Three shards in their own folders, joined.
  std::vector<fs::path> parts;
  for (int i = 0; i < 3; ++i) {
    IndexOptions o = Options();
    o.shard = i;
    o.shards = 3;
    parts.push_back(Tmp("part" + std::to_string(i)));
    BuildIndex(items, parts.back(), o);
  }
  const fs::path merged = Tmp("merged");
  MergeShards(parts, items, merged, Options());
  EXPECT_EQ(Artefacts(merged), expected);

  // With the full-resolution features kept: the shards' are joined too, and the index is the
  // same as one machine's.
  IndexOptions keep = Options();
  keep.keep_full_resolution_features = true;
  keep.full_resolution_keypoints = 256;
  const fs::path single_full = Tmp("single_full");
  BuildIndex(items, single_full, keep);
  const auto expected_full = Artefacts(single_full);
  int full_files = 0;
  for (const auto& [rel, bytes] : expected_full) full_files += rel.ends_with(".full.ulf");
  EXPECT_EQ(full_files, 10);
  std::vector<fs::path> full_parts;
  for (int i = 0; i < 2; ++i) {
    IndexOptions o = keep;
    o.shard = i;
    o.shards = 2;
    full_parts.push_back(Tmp("full_part" + std::to_string(i)));
    BuildIndex(items, full_parts.back(), o);
  }
  const fs::path merged_full = Tmp("merged_full");
  const IndexSummary joined = MergeShards(full_parts, items, merged_full, keep);
  EXPECT_EQ(joined.reused, 10);  // nothing extracted again: the shards' files were joined
  EXPECT_EQ(Artefacts(merged_full), expected_full);

  // A missing, duplicated or mismatched shard is an error naming it, and nothing is written.
  auto expect_error = [&](const std::vector<fs::path>& dirs, const IndexOptions& o,
                          const std::string& text) {
    const fs::path out = Tmp("bad");
    try {
      MergeShards(dirs, items, out, o);
      ADD_FAILURE() << "no error for " << text;
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find(text), std::string::npos) << e.what();
    }
    EXPECT_FALSE(fs::exists(out / "index.json"));
  };
  expect_error({parts[0], parts[2]}, Options(), "shard 1 of 3 is missing");
  expect_error({parts[0], parts[1], parts[1]}, Options(), "shard 1 given twice");
  IndexOptions other = Options();
  other.features.max_keypoints = 1000;
  expect_error(parts, other, "other features or preprocessing");
  expect_error({single}, Options(), "holds 0 shard reports");
  IndexOptions bad = Options();
  bad.shard = 3;
  bad.shards = 3;
  EXPECT_THROW(bad.Check(), OptionError);
}

TEST(ShardedQuery, MergedOutputsEqualOneRun) {
  const auto survey = testing::WriteSyntheticSurvey(Tmp("qsurvey"), 8, {1, 2, 4, 6, 7});
  const fs::path idx = Tmp("qindex");
  BuildIndex(ImageItemsFromFolder(survey.db), idx, Options());
  const Index index = Index::Open(idx);
  const auto queries = ImageItemsFromFolder(survey.queries);
  ASSERT_EQ(queries.size(), 5u);
  QueryOptions qo;
  qo.threads = 1;
  qo.quiet = true;
  const fs::path one = Tmp("qone");
  WriteQueryOutputs(index, RunQueries(index, queries, qo), qo, one);
  std::vector<fs::path> parts;
  for (int i = 0; i < 3; ++i) {
    parts.push_back(Tmp("qpart" + std::to_string(i)));
    const auto slice = QueryShardSlice(queries, i, 3);
    const auto run = RunQueries(index, slice, qo);
    WriteQueryOutputs(index, run, qo, parts.back());
    WriteQueryShardMarker(parts.back(), i, 3, queries.size(), run);
  }
  const fs::path merged = Tmp("qmerged");
  MergeQueryOutputs({parts[2], parts[0], parts[1]}, merged);  // any order of folders
  for (const char* f : {"matches.csv", "homographies.json"})
    EXPECT_EQ(ReadFileToString(merged / f), ReadFileToString(one / f)) << f;
  auto strip = [](nlohmann::json j) {
    j.erase("timing_ms");
    j.erase("parallel");
    j.erase("shards");
    return j;
  };
  EXPECT_EQ(strip(ReadJsonFile(merged / "summary.json")),
            strip(ReadJsonFile(one / "summary.json")));
  try {
    MergeQueryOutputs({parts[0], parts[2]}, Tmp("qbad"));
    ADD_FAILURE();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("shard 1 of 3 is missing"), std::string::npos) << e.what();
  }
  EXPECT_THROW(QueryShardSlice(queries, 3, 3), OptionError);
}

}  // namespace
}  // namespace underloc
