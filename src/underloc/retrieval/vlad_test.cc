#include "underloc/retrieval/vlad.h"

#include <gtest/gtest.h>
#include <omp.h>

#include <algorithm>
#include <cstdint>
#include <fstream>
#include <random>

#include "underloc/core/error.h"
#include "underloc/core/expect_error.h"
#include "underloc/core/fs.h"
#include "underloc/retrieval/global_descriptor.h"
#include "underloc/retrieval/search.h"

using underloc::testing::ExpectJsonError;
using underloc::testing::ExpectOptionError;

namespace underloc {
namespace {

cv::Mat Rows(const std::vector<std::vector<float>>& r) {
  cv::Mat m(static_cast<int>(r.size()), static_cast<int>(r[0].size()), CV_32F);
  for (int i = 0; i < m.rows; ++i)
    for (int j = 0; j < m.cols; ++j) m.at<float>(i, j) = r[i][j];
  return m;
}

VladVocabulary TwoCentres(bool power, bool intra) {
  RowMatrixXf c(2, 2);
  c << 0, 0, 10, 0;
  VladOptions o;
  o.num_clusters = 2;
  o.power_norm = power;
  o.intra_norm = intra;
  return VladVocabulary(c, o);
}

TEST(Vlad, PlainResidualsByHand) {
  // (4,0),(0,1) -> centre 0, residual sum (4,1); (11,0) -> centre 1, residual (1,0).
  const auto v = TwoCentres(false, false).Encode(Rows({{4, 0}, {0, 1}, {11, 0}}));
  const float n = std::sqrt(16.f + 1.f + 1.f);
  EXPECT_NEAR(v[0], 4 / n, 1e-6);
  EXPECT_NEAR(v[1], 1 / n, 1e-6);
  EXPECT_NEAR(v[2], 1 / n, 1e-6);
  EXPECT_NEAR(v[3], 0, 1e-6);
}

TEST(Vlad, PowerThenIntraByHand) {
  // SSR: (4,1,1,0) -> (2,1,1,0); intra: (2,1)/sqrt5, (1,0); global L2 divides by sqrt2.
  const auto v = TwoCentres(true, true).Encode(Rows({{4, 0}, {0, 1}, {11, 0}}));
  const float s5 = std::sqrt(5.f), s2 = std::sqrt(2.f);
  EXPECT_NEAR(v[0], 2 / s5 / s2, 1e-6);
  EXPECT_NEAR(v[1], 1 / s5 / s2, 1e-6);
  EXPECT_NEAR(v[2], 1 / s2, 1e-6);
  EXPECT_NEAR(v[3], 0, 1e-6);
  EXPECT_NEAR(v.norm(), 1.f, 1e-6);
}

TEST(Vlad, EmptyNaNAndWrongDim) {
  auto voc = TwoCentres(true, true);
  EXPECT_EQ(voc.Encode(cv::Mat(0, 2, CV_32F)).norm(), 0.f);
  const auto v = voc.Encode(Rows({{std::nanf(""), 0}, {11, 0}}));
  EXPECT_TRUE(v.allFinite());
  EXPECT_NEAR(v[2], 1.f, 1e-6);
  EXPECT_THROW(voc.Encode(Rows({{1, 2, 3}})), Error);
}

TEST(KMeans, SameCentresOnAnyNumberOfThreads) {
  // Large enough for the parallel seeding and assignment loops (n >= 4096).
  std::mt19937 rng(9);
  std::normal_distribution<float> g(0.f, 1.f);
  RowMatrixXf data(6000, 16);
  for (Eigen::Index i = 0; i < data.rows(); ++i)
    for (Eigen::Index j = 0; j < data.cols(); ++j) data(i, j) = g(rng) + float(i % 7);
  KMeansOptions o;
  o.num_clusters = 12;
  const int saved = omp_get_max_threads();
  omp_set_num_threads(1);
  const RowMatrixXf one = KMeans(data, o);
  omp_set_num_threads(2);
  const RowMatrixXf two = KMeans(data, o);
  omp_set_num_threads(saved);
  EXPECT_EQ(one, two);
  EXPECT_EQ(AssignNearest(data, one), AssignNearest(data, two));
}

TEST(KMeans, SeparatedBlobsAndDeterminism) {
  std::mt19937_64 rng(3);
  std::normal_distribution<float> g(0, 0.1f);
  const float mu[3][2] = {{0, 0}, {5, 5}, {-5, 5}};
  RowMatrixXf x(300, 2);
  for (int i = 0; i < 300; ++i) x.row(i) << mu[i % 3][0] + g(rng), mu[i % 3][1] + g(rng);
  KMeansOptions o;
  o.num_clusters = 3;
  const auto c = KMeans(x, o);
  for (const auto& m : mu) {
    float best = 1e9;
    for (int j = 0; j < 3; ++j) best = std::min(best, std::hypot(c(j, 0) - m[0], c(j, 1) - m[1]));
    EXPECT_LT(best, 0.05f);
  }
  EXPECT_EQ(c, KMeans(x, o));
  o.num_clusters = 400;
  EXPECT_THROW(KMeans(x, o), Error);
}

TEST(Search, ExactTopKByHand) {
  RowMatrixXf db(4, 2), q(2, 2);
  db << 1, 0, 0, 1, -1, 0, 0.6f, 0.8f;
  q << 1, 0, 0, 1;
  const auto r = ExactTopK(db, q, 10);  // clamped to 4
  ASSERT_EQ(r[0].size(), 4u);
  EXPECT_EQ(r[0][0].index, 0);
  EXPECT_EQ(r[0][1].index, 3);
  EXPECT_NEAR(r[0][1].similarity, 0.6f, 1e-6);
  EXPECT_NEAR(r[0][1].l2_distance(), std::sqrt(0.8f), 1e-6);
  EXPECT_EQ(r[0][3].index, 2);
  EXPECT_EQ(r[1][0].index, 1);
  EXPECT_EQ(r[1][1].index, 3);
  // Tie (0 and 2 both at similarity 0 for query 1) broken by lower index.
  EXPECT_EQ(r[1][2].index, 0);
}

TEST(MatrixFile, RoundTrip) {
  const auto p = std::filesystem::path(UNDERLOC_TEST_TMP) / "retrieval" / "m.bin";
  RowMatrixXf m(2, 3);
  m << 1, 2, 3, 4, 5, 6;
  WriteMatrixFile(p, m, {"a", "b"}, {{"x", 1}});
  std::vector<std::string> names;
  nlohmann::json prov;
  EXPECT_EQ(ReadMatrixFile(p, &names, &prov), m);
  EXPECT_EQ(names[1], "b");
  EXPECT_EQ(prov["x"], 1);
}

// Rows set one at a time, out of order and from several threads, give the bytes of
// WriteMatrixFile; a file with a row never set is not committed, and nothing is left behind.
TEST(MatrixFile, RowWriterGivesTheBytesOfWriteMatrixFile) {
  const auto dir = std::filesystem::path(UNDERLOC_TEST_TMP) / "retrieval" / "row_writer";
  std::filesystem::remove_all(dir);
  RowMatrixXf m(37, 5);
  for (Eigen::Index i = 0; i < m.size(); ++i) m.data()[i] = 0.25f * static_cast<float>(i) - 3.f;
  std::vector<std::string> names;
  for (int i = 0; i < 37; ++i) names.push_back("img" + std::to_string(i));
  const nlohmann::json prov = {{"producer_tag", "t"}};
  WriteMatrixFile(dir / "whole.bin", m, names, prov);
  {
    MatrixFileWriter w(dir / "rows.bin", m.rows(), m.cols(), names, prov);
#pragma omp parallel for num_threads(4) schedule(dynamic, 1)
    for (Eigen::Index k = 0; k < m.rows(); ++k) {
      const Eigen::Index i = m.rows() - 1 - k;
      w.SetRow(i, m.row(i).data());
    }
    EXPECT_FALSE(std::filesystem::exists(dir / "rows.bin"));  // nothing under the name yet
    w.Commit();
  }
  EXPECT_EQ(ReadFileToString(dir / "rows.bin"), ReadFileToString(dir / "whole.bin"));
  {
    MatrixFileWriter w(dir / "gap.bin", m.rows(), m.cols(), names, prov);
    for (Eigen::Index i = 0; i < m.rows(); ++i)
      if (i != 17) w.SetRow(i, m.row(i).data());
    ExpectJsonError([&] { w.Commit(); }, {"gap.bin", "row 17"});
    EXPECT_THROW(w.SetRow(37, m.row(0).data()), Error);
  }
  std::vector<std::string> left;
  for (const auto& e : std::filesystem::directory_iterator(dir))
    left.push_back(e.path().filename().string());
  std::sort(left.begin(), left.end());
  EXPECT_EQ(left, (std::vector<std::string>{"rows.bin", "whole.bin"}));
}

// A matrix file with this header (its length field `header_length` unless 0) and `body_bytes`
// zero bytes after it.
std::filesystem::path CraftedMatrixFile(const std::string& name, const nlohmann::json& header,
                                        std::size_t body_bytes, uint64_t header_length = 0) {
  const auto p = std::filesystem::path(UNDERLOC_TEST_TMP) / "retrieval" / name;
  std::filesystem::create_directories(p.parent_path());
  const std::string h = header.dump();
  std::string s("ULMAT\0\0\0", 8);
  const uint64_t hl = header_length ? header_length : h.size();
  s.append(reinterpret_cast<const char*>(&hl), 8);
  s += h;
  s.append(body_bytes, '\0');
  std::ofstream(p, std::ios::binary) << s;
  return p;
}

void ExpectCorruptMatrixFile(const std::filesystem::path& p, const std::string& fragment) {
  std::vector<std::string> names;
  ExpectJsonError([&] { ReadMatrixFile(p, &names, nullptr); }, {p.filename().string(), fragment});
}

// Corrupt headers and the size limits (fuzz/matrix_fuzzer.cc fuzzes this reader): each is
// refused with the file's name before anything is allocated.
TEST(MatrixFile, HeadersWithBadDimensionsAreRefused) {
  const auto header = [](const nlohmann::json& rows, const nlohmann::json& cols) {
    return nlohmann::json{{"rows", rows}, {"cols", cols}, {"row_names", nlohmann::json::array()}};
  };
  // -1 x -1 = 1 element matched a 4-byte body; Eigen was then asked for a -1 x -1 matrix.
  ExpectCorruptMatrixFile(CraftedMatrixFile("neg.bin", header(-1, -1), 4), "rows is not");
  ExpectCorruptMatrixFile(CraftedMatrixFile("huge.bin", header(1000000000000LL, 8), 0),
                          "rows is not");
  ExpectCorruptMatrixFile(CraftedMatrixFile("str.bin", header(1, "2"), 8), "cols is not");
  ExpectCorruptMatrixFile(CraftedMatrixFile("size.bin", header(2, 2), 12), "size");
  // A header length near 2^64 made 16 + length wrap around and pass the bounds check.
  ExpectCorruptMatrixFile(CraftedMatrixFile("hl.bin", header(0, 0), 0, ~uint64_t{0}), "header");
  auto names = header(1, 1);
  names["row_names"] = {1};
  ExpectCorruptMatrixFile(CraftedMatrixFile("names.bin", names, 4), "row_names");
  ExpectCorruptMatrixFile(CraftedMatrixFile("array.bin", nlohmann::json::array(), 0),
                          "header JSON");
  EXPECT_EQ(
      ReadMatrixFile(CraftedMatrixFile("empty.bin", header(0, 3), 0), nullptr, nullptr).cols(), 3);
}

// The mapped reader refuses the same files, with the file's name, before mapping anything.
TEST(MatrixFile, MappedReaderRefusesWhatTheReaderRefuses) {
  const auto header = [](const nlohmann::json& rows, const nlohmann::json& cols) {
    return nlohmann::json{{"rows", rows}, {"cols", cols}, {"row_names", nlohmann::json::array()}};
  };
  const auto expect_corrupt = [](const std::filesystem::path& p, const std::string& fragment) {
    std::vector<std::string> names;
    ExpectJsonError([&] { MappedMatrixFile::Open(p, &names, nullptr); },
                    {p.filename().string(), fragment});
  };
  expect_corrupt(CraftedMatrixFile("m_neg.bin", header(-1, -1), 4), "rows is not");
  expect_corrupt(CraftedMatrixFile("m_size.bin", header(2, 2), 12), "size");
  expect_corrupt(CraftedMatrixFile("m_hl.bin", header(0, 0), 0, ~uint64_t{0}), "header");
  expect_corrupt(CraftedMatrixFile("m_array.bin", nlohmann::json::array(), 0), "header JSON");
  const auto missing = std::filesystem::path(UNDERLOC_TEST_TMP) / "retrieval" / "m_missing.bin";
  expect_corrupt(missing, "cannot open");
  const auto tiny = std::filesystem::path(UNDERLOC_TEST_TMP) / "retrieval" / "m_tiny.bin";
  std::ofstream(tiny, std::ios::binary) << "ULMAT";
  expect_corrupt(tiny, "not an UnderLoc matrix file");
  EXPECT_EQ(
      MappedMatrixFile::Open(CraftedMatrixFile("m_empty.bin", header(0, 3), 0), nullptr, nullptr)
          .cols(),
      3);
}

TEST(MatrixFile, MappedReaderSeesTheWrittenRowsAlignedAndRefusesATruncatedFile) {
  const auto p = std::filesystem::path(UNDERLOC_TEST_TMP) / "retrieval" / "mapped.bin";
  RowMatrixXf m(5, 7);
  for (Eigen::Index i = 0; i < m.size(); ++i) m.data()[i] = 0.5f * static_cast<float>(i) - 3.f;
  WriteMatrixFile(p, m, {"a", "b", "c", "d", "e"}, {{"x", 2}});
  std::vector<std::string> names;
  nlohmann::json prov;
  const MappedMatrixFile mapped = MappedMatrixFile::Open(p, &names, &prov);
  EXPECT_TRUE(mapped.mapped());
  EXPECT_EQ(RowMatrixXf(mapped.matrix()), m);
  EXPECT_EQ(reinterpret_cast<std::uintptr_t>(mapped.matrix().data()) % 64, 0u);
  EXPECT_EQ(names[4], "e");
  EXPECT_EQ(prov["x"], 2);
  // Copies share the mapping; it outlives the original.
  MappedMatrixFile copy;
  {
    const MappedMatrixFile again = MappedMatrixFile::Open(p, nullptr, nullptr);
    copy = again;
  }
  EXPECT_EQ(RowMatrixXf(copy.matrix()), m);
  // The reader of the whole file agrees.
  EXPECT_EQ(ReadMatrixFile(p, nullptr, nullptr), m);
  // Truncated by a float: refused naming the file, before anything is mapped.
  std::filesystem::resize_file(p, std::filesystem::file_size(p) - 4);
  ExpectJsonError([&] { MappedMatrixFile::Open(p, nullptr, nullptr); }, {"mapped.bin", "size"});
}

// A file whose data does not start at a multiple of 4 bytes (its header length is not padded)
// is read into memory, with the same values.
TEST(MatrixFile, UnalignedDataIsReadIntoMemory) {
  const auto p = std::filesystem::path(UNDERLOC_TEST_TMP) / "retrieval" / "unaligned.bin";
  std::string h = nlohmann::json{{"rows", 2}, {"cols", 2}, {"row_names", {"a", "b"}}}.dump();
  if ((16 + h.size()) % 4 == 0) h += ' ';
  std::string s("ULMAT\0\0\0", 8);
  const uint64_t hl = h.size();
  s.append(reinterpret_cast<const char*>(&hl), 8);
  s += h;
  const float v[] = {1.f, -2.f, 3.5f, 4.f};
  s.append(reinterpret_cast<const char*>(v), sizeof(v));
  std::ofstream(p, std::ios::binary) << s;
  std::vector<std::string> names;
  const MappedMatrixFile m = MappedMatrixFile::Open(p, &names, nullptr);
  EXPECT_FALSE(m.mapped());
  ASSERT_EQ(m.rows(), 2);
  EXPECT_EQ(m.matrix()(1, 0), 3.5f);
  EXPECT_EQ(m.matrix()(0, 1), -2.f);
  EXPECT_EQ(names[1], "b");
  EXPECT_EQ(ReadMatrixFile(p, nullptr, nullptr), RowMatrixXf(m.matrix()));
}

// ---- options <-> JSON -------------------------------------------------------------------------

VladOptions NonDefaultVlad() {
  VladOptions o;
  o.num_clusters = 128;
  o.power_norm = false;
  o.intra_norm = false;
  o.max_training_descriptors = 50000;
  o.kmeans_iterations = 10;
  o.seed = 0xFFFFFFFFFFFFFFF0ULL;  // beyond int64: stored as an unsigned JSON integer
  return o;
}

TEST(VladJson, RoundTripsEveryField) {
  const VladOptions o = NonDefaultVlad();
  const VladOptions d;
  EXPECT_NE(o.num_clusters, d.num_clusters);
  EXPECT_NE(o.power_norm, d.power_norm);
  EXPECT_NE(o.intra_norm, d.intra_norm);
  EXPECT_NE(o.max_training_descriptors, d.max_training_descriptors);
  EXPECT_NE(o.kmeans_iterations, d.kmeans_iterations);
  EXPECT_NE(o.seed, d.seed);
  const nlohmann::json j = o.ToJson();
  EXPECT_EQ(j.at("tag"), o.Tag());
  for (const nlohmann::json& in : {j, nlohmann::json::parse(j.dump())}) {
    const VladOptions r = VladOptions::FromJson(in);
    EXPECT_EQ(r, o);
    EXPECT_EQ(r.Tag(), o.Tag());
  }
}

TEST(VladJson, MissingKeysKeepDefaultsUnknownAndTagIgnored) {
  EXPECT_EQ(VladOptions::FromJson(nlohmann::json::object()), VladOptions{});
  VladOptions want;
  want.seed = 7;
  EXPECT_EQ(VladOptions::FromJson({{"seed", 7}, {"tag", "vlad1"}, {"other", nullptr}}), want);
}

TEST(VladJson, WrongTypesNameTheField) {
  ExpectJsonError(
      [] {
        VladOptions::FromJson({{"num_clusters", "64"}});
      },
      {"vlad.num_clusters", "expected an integer"});
  ExpectJsonError(
      [] {
        VladOptions::FromJson({{"power_norm", 1}});
      },
      {"vlad.power_norm", "expected a boolean"});
  ExpectJsonError(
      [] {
        VladOptions::FromJson({{"intra_norm", "true"}});
      },
      {"vlad.intra_norm", "expected a boolean"});
  ExpectJsonError(
      [] {
        VladOptions::FromJson({{"max_training_descriptors", 1.5}});
      },
      {"vlad.max_training_descriptors", "expected an integer"});
  ExpectJsonError(
      [] {
        VladOptions::FromJson({{"kmeans_iterations", nullptr}});
      },
      {"vlad.kmeans_iterations", "expected an integer"});
  ExpectJsonError(
      [] {
        VladOptions::FromJson({{"seed", -1}});
      },
      {"vlad.seed", "expected an integer in [0, 18446744073709551615]"});
  ExpectJsonError(
      [] {
        VladOptions::FromJson({{"seed", "42"}});
      },
      {"vlad.seed", "expected an integer"});
  ExpectOptionError(
      [] {
        VladOptions::FromJson({{"num_clusters", 0}});
      },
      "vlad.num_clusters must be in [1, 4096]");
}

// The index keeps only TrainingPart of every image while it reads the database; the training
// sample of those parts is the sample of the whole features, row for row.
TEST(Vlad, TrainingPartsGiveTheSameSample) {
  std::vector<LocalFeatures> db;
  cv::RNG rng(3);
  for (const int n : {3, 0, 100, 2048, 700, 1}) {
    LocalFeatures f;
    f.type = "rootsift";
    for (int i = 0; i < n; ++i) {
      f.keypoints.emplace_back(static_cast<float>(i), 0.f);
      f.scores.push_back(static_cast<float>(n - i));
    }
    f.descriptors.create(n, 16, CV_32F);
    if (n > 0) rng.fill(f.descriptors, cv::RNG::UNIFORM, 0.f, 1.f);
    db.push_back(std::move(f));
  }
  const auto vlad = CreateGlobalDescriptor(GlobalOptions{});
  for (const int max_rows : {30, 1000, 100000}) {
    std::vector<LocalFeatures> parts;
    for (const auto& f : db)
      parts.push_back(VladTrainingPart(f, static_cast<int>(db.size()), max_rows));
    std::vector<const LocalFeatures*> whole_ptrs, part_ptrs;
    for (std::size_t i = 0; i < db.size(); ++i) {
      whole_ptrs.push_back(&db[i]);
      part_ptrs.push_back(&parts[i]);
      EXPECT_LE(parts[i].size(), std::max(1, (max_rows + 5) / 6)) << max_rows;
      EXPECT_EQ(parts[i].descriptors.rows, parts[i].size());
    }
    EXPECT_EQ(VladTrainingSample(part_ptrs, max_rows), VladTrainingSample(whole_ptrs, max_rows))
        << max_rows;
  }
  // The vlad descriptor's own part uses its max_training_descriptors.
  const LocalFeatures p = vlad->TrainingPart(db[3], 2);
  EXPECT_EQ(p.size(), 2048);  // 100 000 / 2 rows per image: all of them
  EXPECT_EQ(vlad->TrainingPart(db[3], 1000).size(), 100);
}

}  // namespace
}  // namespace underloc
