#include "underloc/change/masks.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <opencv2/imgcodecs.hpp>

#include "underloc/change/mask_source.h"
#include "underloc/core/error.h"
#include "underloc/core/fs.h"

namespace underloc::change {
namespace {
namespace fs = std::filesystem;

fs::path TmpDir(const std::string& name) {
  const fs::path dir = fs::path(UNDERLOC_TEST_TMP) / "change_masks_test" / name;
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

// Expects `fn` to throw underloc::Error whose message contains `needle`.
template <typename F>
void ExpectErrorContaining(F fn, const std::string& needle) {
  try {
    fn();
    ADD_FAILURE() << "no exception, expected one containing '" << needle << "'";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
  }
}

TEST(ClassTable, ReadsCsvWithBackgroundColumn) {
  const fs::path dir = TmpDir("csv");
  WriteFileAtomic(dir / "classes.csv",
                  "id,name,r,g,b,background\n0,unlabelled,0,0,0,0\n3,sand,200,180,120,1\n"
                  "7,\"coral\",255,0,10,0\n");
  const ClassTable t = ReadClassTable(dir / "classes.csv");
  ASSERT_EQ(t.classes.size(), 3u);
  EXPECT_EQ(t.background_id, 3);
  EXPECT_EQ(t.classes[2].name, "coral");
  EXPECT_EQ(t.classes[2].colour_bgr, cv::Vec3b(10, 0, 255));
  EXPECT_EQ(t.IndexOf(7), 2);
  EXPECT_EQ(t.IndexOf(5), -1);
}

TEST(ClassTable, ReadsYamlDefaultBackgroundZero) {
  const fs::path dir = TmpDir("yaml");
  WriteFileAtomic(dir / "classes.yaml",
                  "classes:\n  - {id: 0, name: sand, colour: [1, 2, 3]}\n"
                  "  - {id: 1, name: coral, colour: [4, 5, 6]}\n");
  const ClassTable t = ReadClassTable(dir / "classes.yaml");
  ASSERT_EQ(t.classes.size(), 2u);
  EXPECT_EQ(t.background_id, 0);
  EXPECT_EQ(t.classes[1].colour_bgr, cv::Vec3b(6, 5, 4));
}

TEST(ClassTable, BadTablesNameTheFile) {
  const fs::path dir = TmpDir("bad_tables");
  WriteFileAtomic(dir / "dup.csv", "id,name,r,g,b\n0,a,0,0,0\n0,b,1,1,1\n");
  ExpectErrorContaining([&] { ReadClassTable(dir / "dup.csv"); }, "duplicate class id 0");
  WriteFileAtomic(dir / "nobg.csv", "id,name,r,g,b\n1,a,0,0,0\n");
  ExpectErrorContaining([&] { ReadClassTable(dir / "nobg.csv"); }, "nobg.csv");
  WriteFileAtomic(dir / "hdr.csv", "id,label,r,g,b\n0,a,0,0,0\n");
  ExpectErrorContaining([&] { ReadClassTable(dir / "hdr.csv"); }, "lacks column 'name'");
  WriteFileAtomic(dir / "row.csv", "id,name,r,g,b\n0,a,0,0\n");
  ExpectErrorContaining([&] { ReadClassTable(dir / "row.csv"); }, "row.csv row 2");
  ExpectErrorContaining([&] { ReadClassTable(dir / "missing.csv"); }, "missing.csv");
}

TEST(MaskFiles, BinaryInstanceAndLabelMaps) {
  const fs::path dir = TmpDir("kinds");
  cv::Mat bin = cv::Mat::zeros(4, 6, CV_8U);
  bin(cv::Rect(1, 1, 2, 2)).setTo(1);
  cv::imwrite((dir / "b.png").string(), bin);
  ImageMasks b = ReadMaskFile(dir / "b.png", MaskKind::kBinary, {6, 4});
  EXPECT_EQ(cv::countNonZero(b.merged), 4);
  EXPECT_EQ(b.merged.at<uchar>(1, 1), 255);
  EXPECT_EQ(b.source, "files:binary");

  cv::Mat ids = cv::Mat::zeros(4, 6, CV_16U);
  ids.at<uint16_t>(0, 0) = 1000;
  ids.at<uint16_t>(3, 5) = 2;
  ids.at<uint16_t>(3, 4) = 2;
  cv::imwrite((dir / "i.png").string(), ids);
  ImageMasks inst = ReadMaskFile(dir / "i.png", MaskKind::kInstance, {6, 4});
  EXPECT_EQ(CountInstances(inst.instances), 2);
  EXPECT_EQ(cv::countNonZero(inst.merged), 3);

  ClassTable t;
  t.classes = {{0, "sand", {0, 0, 0}}, {5, "coral", {0, 0, 255}}, {9, "algae", {0, 255, 0}}};
  cv::Mat lab = cv::Mat::zeros(4, 6, CV_8U);
  lab.row(0).setTo(5);
  lab.row(1).setTo(9);
  cv::imwrite((dir / "l.png").string(), lab);
  ImageMasks l = ReadMaskFile(dir / "l.png", MaskKind::kLabels, {6, 4}, &t);
  ASSERT_TRUE(l.HasLabels());
  EXPECT_EQ(l.labels.at<uint16_t>(1, 3), 9);
  EXPECT_EQ(cv::countNonZero(l.merged), 12);

  // The same map colour-coded.
  cv::Mat colour(4, 6, CV_8UC3, cv::Scalar(0, 0, 0));
  colour.row(0).setTo(cv::Scalar(0, 0, 255));
  colour.row(1).setTo(cv::Scalar(0, 255, 0));
  cv::imwrite((dir / "c.png").string(), colour);
  ImageMasks c = ReadMaskFile(dir / "c.png", MaskKind::kLabels, {6, 4}, &t);
  EXPECT_EQ(cv::countNonZero(c.labels != l.labels), 0);
}

TEST(MaskFiles, ErrorsNameTheFile) {
  const fs::path dir = TmpDir("errors");
  cv::imwrite((dir / "small.png").string(), cv::Mat::zeros(4, 6, CV_8U));
  ExpectErrorContaining(
      [&] {
        ReadMaskFile(dir / "small.png", MaskKind::kBinary, {8, 4});
      },
      "small.png: mask is 6x4 but its image is 8x4");
  cv::imwrite((dir / "rgb.png").string(), cv::Mat::zeros(4, 6, CV_8UC3));
  ExpectErrorContaining(
      [&] {
        ReadMaskFile(dir / "rgb.png", MaskKind::kBinary, {6, 4});
      },
      "rgb.png: binary mask must have 1 channel");
  cv::imwrite((dir / "deep.png").string(), cv::Mat::zeros(4, 6, CV_16U));
  ExpectErrorContaining(
      [&] {
        ReadMaskFile(dir / "deep.png", MaskKind::kBinary, {6, 4});
      },
      "deep.png: binary mask must be 8-bit");
  ExpectErrorContaining(
      [&] {
        ReadMaskFile(dir / "none.png", MaskKind::kBinary, {6, 4});
      },
      "mask file not found: " + (dir / "none.png").string());
  WriteFileAtomic(dir / "garbage.png", "not a png");
  ExpectErrorContaining([&] { ReadMaskFile(dir / "garbage.png", MaskKind::kBinary); },
                        "cannot read mask image: " + (dir / "garbage.png").string());
  ClassTable t;
  t.classes = {{0, "sand", {0, 0, 0}}, {1, "coral", {0, 0, 255}}};
  cv::Mat lab = cv::Mat::zeros(4, 6, CV_8U);
  lab.at<uchar>(2, 3) = 4;
  cv::imwrite((dir / "unknown.png").string(), lab);
  ExpectErrorContaining(
      [&] {
        ReadMaskFile(dir / "unknown.png", MaskKind::kLabels, {6, 4}, &t);
      },
      "unknown.png: pixel (3, 2) has class id 4");
  ExpectErrorContaining(
      [&] {
        ReadMaskFile(dir / "unknown.png", MaskKind::kLabels, {6, 4});
      },
      "needs a class table");
  cv::Mat colour(4, 6, CV_8UC3, cv::Scalar(0, 0, 0));
  colour.at<cv::Vec3b>(1, 2) = cv::Vec3b(9, 9, 9);
  cv::imwrite((dir / "col.png").string(), colour);
  ExpectErrorContaining(
      [&] {
        ReadMaskFile(dir / "col.png", MaskKind::kLabels, {6, 4}, &t);
      },
      "col.png: pixel (2, 1) has colour rgb(9, 9, 9)");
}

TEST(MaskFiles, FindByStem) {
  const fs::path dir = TmpDir("stem");
  cv::imwrite((dir / "img_001.png").string(), cv::Mat::zeros(2, 2, CV_8U));
  EXPECT_EQ(FindMaskByStem(dir, "/data/survey/img_001.jpg"), dir / "img_001.png");
  ExpectErrorContaining([&] { FindMaskByStem(dir, "/data/img_002.jpg"); },
                        (dir / "img_002.png").string());
  cv::imwrite((dir / "img_001.tif").string(), cv::Mat::zeros(2, 2, CV_8U));
  ExpectErrorContaining([&] { FindMaskByStem(dir, "img_001.jpg"); }, "several masks");
  ExpectErrorContaining([&] { FindMaskByStem(dir / "nope", "img_001.jpg"); },
                        "mask folder not found");
}

TEST(MaskSource, FactoryByName) {
  const fs::path dir = TmpDir("factory");
  cv::Mat bin = cv::Mat::zeros(4, 6, CV_8U);
  bin.at<uchar>(0, 0) = 255;
  cv::imwrite((dir / "a.png").string(), bin);
  MaskSourceOptions o;
  o.name = "files";
  o.mask_dir = dir;
  auto src = MaskSource::Create(o);
  EXPECT_EQ(src->Name(), "files:binary");
  const cv::Mat img(4, 6, CV_8UC3, cv::Scalar(0, 0, 0));
  EXPECT_EQ(cv::countNonZero(src->Masks(img, "x/a.jpg").merged), 1);
  ExpectErrorContaining([&] { src->Masks(cv::Mat(5, 6, CV_8UC3), "x/a.jpg"); }, "a.png");

  o.name = "nope";
  EXPECT_THROW(MaskSource::Create(o), OptionError);
  o.name = "sam2";
  EXPECT_THROW(MaskSource::Create(o), OptionError);  // no models given
  o.name = "files";
  o.kind = MaskKind::kLabels;
  EXPECT_THROW(MaskSource::Create(o), OptionError);  // labels without a class table
  o.name = "classical";
  EXPECT_EQ(MaskSource::Create(o)->Name(), "classical:slic");
  EXPECT_THROW(ParseMaskKind("rgb"), OptionError);
}

}  // namespace
}  // namespace underloc::change
