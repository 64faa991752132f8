// Readers on small fixture files the test writes (VSLAM-LAB both layouts, calibration YAML, VPR
// folders, generic CSV, COLMAP), malformed inputs, WriteSequence round trip, auto-detection.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <limits>
#include <opencv2/imgcodecs.hpp>

#include "underloc/core/error.h"
#include "underloc/core/fs.h"
#include "underloc/datasets/colmap.h"
#include "underloc/datasets/folders.h"
#include "underloc/datasets/open_dataset.h"
#include "underloc/datasets/vslamlab.h"

namespace underloc::datasets {
namespace {
namespace fs = std::filesystem;

fs::path Fresh(const std::string& name) {
  const fs::path d = fs::path(UNDERLOC_TEST_TMP) / "datasets_readers" / name;
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}
void Touch(const fs::path& p) { WriteFileAtomic(p, "x"); }

// Expects an Error whose message contains every fragment.
template <typename F>
void ExpectErrorWith(F f, std::vector<std::string> fragments) {
  try {
    f();
    ADD_FAILURE() << "no exception";
  } catch (const Error& e) {
    for (const auto& s : fragments) {
      EXPECT_NE(std::string(e.what()).find(s), std::string::npos)
          << "'" << e.what() << "' lacks '" << s << "'";
    }
  }
}

fs::path WriteCurrent(const std::string& name) {
  const fs::path d = Fresh(name);
  fs::create_directories(d / "rgb_0");
  for (const char* f : {"a.png", "b.png", "c.png"}) Touch(d / "rgb_0" / f);
  WriteFileAtomic(d / "rgb.csv",
                  "ts_rgb_0 (ns),path_rgb_0\n"
                  "1000000000,rgb_0/a.png\n"
                  "2000000000,rgb_0/b.png\n"
                  "3000000000,rgb_0/c.png\n");
  // b is 4 ms off its ground truth (inside the 10 ms tolerance); c has none within 10 ms.
  WriteFileAtomic(d / "groundtruth.csv",
                  "ts (ns),tx (m),ty (m),tz (m),qx,qy,qz,qw\n"
                  "1000000000,1.5,2.5,-30,0,0,0,1\n"
                  "2004000000,3,4,-31,0,0,0,1\n"
                  "3100000000,5,6,-32,0,0,0,1\n");
  WriteFileAtomic(d / "calibration.yaml",
                  "%YAML 1.2\n---\ncameras:\n"
                  "  - cam_name: rgb_0\n    cam_type: rgb\n    cam_model: pinhole\n"
                  "    focal_length: [500.0, 501.0]\n    principal_point: [320.0, 240.0]\n"
                  "    distortion_type: radtan4\n"
                  "    distortion_coefficients: [-0.1, 0.01, 0.001, 0.002]\n"
                  "    image_dimension: [640, 480]\n    fps: 1.0\n");
  return d;
}

TEST(VslamLab, CurrentLayout) {
  const fs::path d = WriteCurrent("current");
  const Sequence s = ReadVslamLab(d);
  EXPECT_EQ(s.format, "vslamlab");
  ASSERT_EQ(s.images.size(), 3u);
  EXPECT_TRUE(s.images[0].path.is_absolute());
  EXPECT_EQ(s.images[0].name, "rgb_0/a.png");
  EXPECT_EQ(*s.images[1].timestamp_ns, 2000000000);
  ASSERT_TRUE(s.images[1].position);
  EXPECT_DOUBLE_EQ(s.images[1].position->x_m, 3.0);
  EXPECT_DOUBLE_EQ(*s.images[1].position->z_m, -31.0);
  EXPECT_FALSE(s.images[2].position);  // 100 ms away
  EXPECT_EQ(s.warnings.size(), 1u);
  ASSERT_TRUE(s.calibration);
  EXPECT_DOUBLE_EQ(s.calibration->fy, 501.0);
  EXPECT_DOUBLE_EQ(s.calibration->p2, 0.002);
  EXPECT_DOUBLE_EQ(s.calibration->k3, 0.0);
  EXPECT_EQ(s.calibration->width, 640);
  EXPECT_TRUE(s.calibration->HasDistortion());
  // Exact association only: b loses its position too.
  VslamLabOptions exact;
  exact.association_tolerance_ns = 0;
  EXPECT_FALSE(ReadVslamLab(d, exact).images[1].position);
  EXPECT_EQ(s.PlanarPositions().size(), 2u);
}

TEST(VslamLab, NavCsvGivesHeadingAndAltitude) {
  const fs::path d = WriteCurrent("nav");
  // a: full navigation; b: 3 ms off, heading only (altitude empty); c: none within 10 ms.
  WriteFileAtomic(d / "nav.csv",
                  "ts (ns),tx (m),ty (m),tz (m),heading (rad),pitch (rad),roll (rad),altitude (m)\n"
                  "1000000000,9,9,2.1,1.25,0.01,-0.02,2.1\n"
                  "2003000000,9,9,,-3.0,0,0,\n"
                  "3050000000,9,9,2.2,0.5,0,0,2.2\n");
  const Sequence s = ReadVslamLab(d);
  ASSERT_TRUE(s.images[0].navigation);
  EXPECT_EQ(*s.images[0].navigation, (ImageNav{1.25, 2.1}));
  EXPECT_EQ(s.images[0].Nav(), s.images[0].navigation);
  // The ground truth keeps its own values: positions from groundtruth.csv, no attitude there.
  ASSERT_TRUE(s.images[0].position);
  EXPECT_DOUBLE_EQ(s.images[0].position->x_m, 1.5);
  EXPECT_FALSE(s.images[0].heading_rad);
  EXPECT_FALSE(s.images[0].altitude_m);
  ASSERT_TRUE(s.images[1].navigation);
  EXPECT_EQ(*s.images[1].navigation, (ImageNav{-3.0, std::nullopt}));
  EXPECT_FALSE(s.images[2].navigation);
  EXPECT_FALSE(s.images[2].Nav());
  // Nav() completes the navigation with the ground truth's values.
  SequenceImage im = s.images[1];
  im.altitude_m = 1.9;
  EXPECT_EQ(im.Nav(), (ImageNav{-3.0, 1.9}));
  int said = 0;
  for (const auto& w : s.warnings) said += w.find("no navigation in nav.csv") != std::string::npos;
  EXPECT_EQ(said, 1);
  // A malformed row names the file and row.
  WriteFileAtomic(d / "nav.csv", "ts (ns),heading (rad)\n1000000000,1,2\n");
  ExpectErrorWith([&] { ReadVslamLab(d); }, {"nav.csv", "2", "fields"});
}

TEST(VslamLab, LegacyLayoutTumAndOpenCvYaml) {
  const fs::path d = Fresh("legacy");
  fs::create_directories(d / "rgb");
  Touch(d / "rgb" / "0001.png");
  Touch(d / "rgb" / "0002.png");
  WriteFileAtomic(d / "rgb.txt", "# timestamp filename\n1.000000 rgb/0001.png\n2.5 rgb/0002.png\n");
  WriteFileAtomic(d / "groundtruth.txt",
                  "# ts tx ty tz qx qy qz qw\n1.0 10 20 30 0 0 0 1\n2.500001 11 21 31 0 0 0 1\n");
  WriteFileAtomic(d / "calibration.yaml",
                  "%YAML:1.0\n\nCamera.fx: 400.5\nCamera.fy: 401.5\nCamera.cx: 319.5\n"
                  "Camera.cy: 239.5\nCamera.k1: -0.2\nCamera.k2: 0.05\nCamera.p1: 0.0\n"
                  "Camera.p2: 0.0\nCamera.k3: 0.0\nCamera.w: 640\nCamera.h: 480\nCamera.fps: 2\n");
  const Sequence s = ReadVslamLab(d);
  EXPECT_EQ(s.format, "vslamlab-legacy");
  ASSERT_EQ(s.images.size(), 2u);
  EXPECT_EQ(*s.images[1].timestamp_ns, 2500000000);
  ASSERT_TRUE(s.images[1].position);  // 1 µs apart
  EXPECT_DOUBLE_EQ(s.images[1].position->y_m, 21.0);
  ASSERT_TRUE(s.calibration);
  EXPECT_DOUBLE_EQ(s.calibration->fx, 400.5);
  EXPECT_DOUBLE_EQ(s.calibration->k1, -0.2);
  EXPECT_EQ(s.calibration->height, 480);
  EXPECT_DOUBLE_EQ(s.calibration->fps, 2.0);
  // Legacy groundtruth.csv (seconds) instead of the TUM file.
  fs::remove(d / "groundtruth.txt");
  WriteFileAtomic(d / "groundtruth.csv", "ts,tx,ty,tz,qx,qy,qz,qw\r\n1.0,7,8,9,0,0,0,1\r\n");
  const Sequence s2 = ReadVslamLab(d);
  ASSERT_TRUE(s2.images[0].position);
  EXPECT_DOUBLE_EQ(s2.images[0].position->x_m, 7.0);
  EXPECT_FALSE(s2.images[1].position);
}

TEST(VslamLab, MalformedFilesNameFileAndRow) {
  const fs::path d = WriteCurrent("malformed");
  WriteFileAtomic(d / "groundtruth.csv",
                  "ts (ns),tx (m),ty (m),tz (m),qx,qy,qz,qw\n1000000000,1,nan,3,0,0,0,1\n");
  ExpectErrorWith([&] { ReadVslamLab(d); }, {"groundtruth.csv:2", "ty (m)", "nan"});
  WriteFileAtomic(d / "groundtruth.csv", "ts (ns),tx (m),ty (m),qx,qy,qz,qw\n");  // no tz
  ExpectErrorWith([&] { ReadVslamLab(d); }, {"groundtruth.csv:1", "missing column 'tz (m)'"});
  WriteFileAtomic(d / "groundtruth.csv",
                  "ts (ns),tx (m),ty (m),tz (m),qx,qy,qz,qw\n1000000000,1,2,3,0,0,0\n");
  ExpectErrorWith([&] { ReadVslamLab(d); }, {"groundtruth.csv:2", "7 fields"});
  fs::remove(d / "groundtruth.csv");
  WriteFileAtomic(d / "rgb.csv", "timestamp,path\n1,rgb_0/a.png\n");  // wrong header
  ExpectErrorWith([&] { ReadVslamLab(d); }, {"rgb.csv:1", "ts_rgb_0 (ns)"});
  WriteFileAtomic(d / "rgb.csv", "ts_rgb_0 (ns),path_rgb_0\n1.5,rgb_0/a.png\n");
  ExpectErrorWith([&] { ReadVslamLab(d); }, {"rgb.csv:2", "not an integer"});
  WriteFileAtomic(d / "rgb.csv", "ts_rgb_0 (ns),path_rgb_0\n1,rgb_0/missing.png\n");
  ExpectErrorWith([&] { ReadVslamLab(d); }, {"row 2", "missing.png"});
  WriteFileAtomic(d / "rgb.csv", "ts_rgb_0 (ns),path_rgb_0\n1,rgb_0/a.png\n");
  WriteFileAtomic(d / "calibration.yaml", "cameras:\n  - cam_name: rgb_0\n    focal_length: [1]\n");
  ExpectErrorWith([&] { ReadVslamLab(d); }, {"calibration.yaml", "focal_length"});
  WriteFileAtomic(d / "calibration.yaml", "Camera.fx: 1\n");
  ExpectErrorWith([&] { ReadVslamLab(d); }, {"calibration.yaml", "Camera.fy"});
  const fs::path l = Fresh("malformed_legacy");
  WriteFileAtomic(l / "rgb.txt", "1.0 rgb/a.png\nbad\n");
  ExpectErrorWith([&] { ReadVslamLab(l); }, {"rgb.txt:2"});
  WriteFileAtomic(l / "rgb.txt", "1.0 rgb/a.png\n");
  Touch(l / "rgb" / "a.png");
  fs::create_directories(l / "rgb");
  Touch(l / "rgb" / "a.png");
  WriteFileAtomic(l / "groundtruth.txt", "1.0 1 2 3 0 0 0\n");
  ExpectErrorWith([&] { ReadVslamLab(l); }, {"groundtruth.txt:1", "8 fields"});
}

// Image sizes that do not fit an int (their conversion was undefined behaviour) are refused with
// the file and key, in both dialects.
TEST(VslamLab, CalibrationImageSizeOutOfRangeIsRefused) {
  const fs::path d = Fresh("calibration_size");
  WriteFileAtomic(d / "a.yaml",
                  "cameras:\n  - cam_name: rgb_0\n    focal_length: [500, 500]\n"
                  "    principal_point: [320, 240]\n    image_dimension: [1e30, 480]\n");
  ExpectErrorWith([&] { ReadCalibrationYaml(d / "a.yaml"); }, {"a.yaml", "image_dimension"});
  WriteFileAtomic(d / "b.yaml",
                  "%YAML:1.0\nCamera.fx: 400\nCamera.fy: 400\nCamera.cx: 320\nCamera.cy: 240\n"
                  "Camera.w: .nan\nCamera.h: 480\n");
  ExpectErrorWith([&] { ReadCalibrationYaml(d / "b.yaml"); }, {"b.yaml", "Camera.w"});
  WriteFileAtomic(d / "c.yaml",
                  "%YAML:1.0\nCamera.fx: 400\nCamera.fy: 400\nCamera.cx: 320\nCamera.cy: 240\n"
                  "Camera.w: 640\nCamera.h: -480\n");
  ExpectErrorWith([&] { ReadCalibrationYaml(d / "c.yaml"); }, {"c.yaml", "Camera.h"});
}

TEST(VslamLab, AssociationNearestWithinTolerance) {
  const std::vector<std::int64_t> img = {100, 200, 300, 1000};
  const std::vector<std::int64_t> gt = {310, 95, 190, 205};  // unsorted
  EXPECT_EQ(AssociateByTimestamp(img, gt, 10), (std::vector<int>{1, 3, 0, -1}));
  EXPECT_EQ(AssociateByTimestamp(img, gt, 0), (std::vector<int>{-1, -1, -1, -1}));
  EXPECT_EQ(AssociateByTimestamp({95}, gt, 0), (std::vector<int>{1}));
  // Timestamps at the ends of the int64 range: their distance does not overflow.
  const std::int64_t lo = std::numeric_limits<std::int64_t>::min();
  const std::int64_t hi = std::numeric_limits<std::int64_t>::max();
  EXPECT_EQ(AssociateByTimestamp({lo, hi, 1000000000}, {lo, hi}, 10), (std::vector<int>{0, 1, -1}));
  EXPECT_EQ(AssociateByTimestamp({hi}, {lo}, hi), (std::vector<int>{-1}));
}

TEST(WriteSequence, RoundTripCurrentLayoutWithCropAndResize) {
  const fs::path src = Fresh("write_src");
  cv::imwrite((src / "x.png").string(), cv::Mat(100, 200, CV_8UC3, cv::Scalar(10, 20, 30)));
  cv::imwrite((src / "y.png").string(), cv::Mat(100, 200, CV_8UC3, cv::Scalar(1, 2, 3)));
  Sequence s;
  s.name = "trip";
  s.utm_zone = "52N";
  s.images.push_back({src / "x.png",
                      "x.png",
                      5000000000,
                      Position{1, 2, -3},
                      std::nullopt,
                      30.0,
                      2.0,
                      2,
                      0.5,
                      {},
                      {},
                      ""});
  s.images.push_back(
      {src / "y.png", "y.png", 7000000000, std::nullopt, std::nullopt, {}, {}, 3, {}, {}, {}, ""});
  PinholeCalibration k;
  k.fx = k.fy = 100;
  k.cx = 99.5;
  k.cy = 49.5;
  k.width = 200;
  k.height = 100;
  s.calibration = k;
  const fs::path out = Fresh("write_out");
  WriteSequenceOptions o;
  o.overwrite = true;
  o.crop_px = 10;
  o.max_long_side_px = 90;  // 180×80 after the crop → scale 0.5 → 90×40
  WriteSequence(s, out, o);
  const cv::Mat img = cv::imread((out / "rgb_0" / "x.png").string());
  EXPECT_EQ(img.cols, 90);
  EXPECT_EQ(img.rows, 40);
  const Sequence r = ReadVslamLab(out);
  ASSERT_EQ(r.images.size(), 2u);
  EXPECT_EQ(r.images[0].name, "rgb_0/x.png");
  EXPECT_EQ(*r.images[1].timestamp_ns, 7000000000);
  ASSERT_TRUE(r.images[0].position);
  EXPECT_DOUBLE_EQ(*r.images[0].depth_m, 30.0);
  EXPECT_DOUBLE_EQ(*r.images[0].altitude_m, 2.0);
  EXPECT_DOUBLE_EQ(*r.images[0].position->z_m, -3.0);
  EXPECT_FALSE(r.images[1].position);
  ASSERT_TRUE(r.images[0].heading_rad);  // navigation columns round-trip, empty stays empty
  EXPECT_DOUBLE_EQ(*r.images[0].heading_rad, 0.5);
  EXPECT_FALSE(r.images[0].pitch_rad);
  EXPECT_EQ(r.utm_zone, "52N");
  EXPECT_EQ(r.name, "trip");
  ASSERT_TRUE(r.calibration);
  // Pixel centres at integers: cx' = (99.5 − 10 + 0.5)·0.5 − 0.5 = 44.5; fx' = 50; 90×40.
  EXPECT_DOUBLE_EQ(r.calibration->cx, 44.5);
  EXPECT_DOUBLE_EQ(r.calibration->cy, 19.5);
  EXPECT_DOUBLE_EQ(r.calibration->fx, 50.0);
  EXPECT_EQ(r.calibration->width, 90);
  EXPECT_EQ(r.calibration->height, 40);
  EXPECT_THROW(WriteSequence(s, out), Error);  // not empty, no overwrite
}

TEST(WriteSequence, UndistortKeepsKAndZeroesDistortion) {
  const fs::path src = Fresh("undistort_src");
  // A vertical white line through the principal point stays put; an off-centre one moves.
  cv::Mat img(120, 160, CV_8UC1, cv::Scalar(0));
  img.col(80).setTo(255);
  img.col(150).setTo(255);
  cv::imwrite((src / "u.png").string(), img);
  Sequence s;
  s.images.push_back(
      {src / "u.png", "u.png", 1, Position{0, 0, {}}, std::nullopt, {}, {}, 0, {}, {}, {}, ""});
  PinholeCalibration k;
  k.fx = k.fy = 100;
  k.cx = 80;
  k.cy = 60;
  k.k1 = -0.2;
  k.width = 160;
  k.height = 120;
  s.calibration = k;
  const fs::path out = Fresh("undistort_out");
  WriteSequenceOptions o;
  o.overwrite = true;
  o.undistort = true;
  WriteSequence(s, out, o);
  const Sequence r = ReadVslamLab(out);
  ASSERT_TRUE(r.calibration);
  EXPECT_FALSE(r.calibration->HasDistortion());
  EXPECT_DOUBLE_EQ(r.calibration->fx, 100.0);
  const cv::Mat u = cv::imread((out / "rgb_0" / "u.png").string(), cv::IMREAD_GRAYSCALE);
  ASSERT_EQ(u.cols, 160);
  EXPECT_GT(u.at<uchar>(60, 80), 200);  // the centre column is unchanged
  // Barrel distortion (k1 < 0) pulled x=150 inwards; undistorting pushes it back outwards.
  EXPECT_LT(u.at<uchar>(60, 150), 100);
  s.calibration.reset();
  EXPECT_THROW(WriteSequence(s, Fresh("undistort_none"), o), Error);
}

TEST(VprFolder, ReadsUtmFromNames) {
  const fs::path d = Fresh("vpr");
  fs::create_directories(d / "database");
  Touch(d / "database" / "@0543256.96@4178906.70@10@S@037.75643@-122.51222@@@@@@@@.jpg");
  Touch(d / "database" / "@0543260.00@4178910.00@10@S@@@.jpg");
  EXPECT_TRUE(IsVprFolder(d));
  EXPECT_EQ(DetectDatasetFormat(d), "vpr-folder");
  const Sequence s = OpenDataset(d);
  ASSERT_EQ(s.images.size(), 2u);
  EXPECT_DOUBLE_EQ(s.images[0].position->x_m, 543256.96);
  EXPECT_DOUBLE_EQ(s.images[0].position->y_m, 4178906.70);
  EXPECT_EQ(s.utm_zone, "10S");
  Touch(d / "database" / "plain.jpg");
  ExpectErrorWith([&] { ReadVprFolder(d); }, {"plain.jpg", "@<east>@<north>@"});
}

TEST(VprFolder, ListsSubFoldersAndLeavesHiddenFilesOut) {
  const fs::path d = Fresh("vpr_nested");
  fs::create_directories(d / "queries" / "day1");
  Touch(d / "queries" / "day1" / "@0543256.96@4178906.70@10@S@@@.jpg");
  Touch(d / "queries" / "@0543260.00@4178910.00@10@S@@@.png");
  Touch(d / "queries" / "._@0543260.00@4178910.00@10@S@@@.png");  // hidden: not an image row
  Touch(d / "queries" / "notes.txt");
  const Sequence s = ReadVprFolder(d);
  ASSERT_EQ(s.images.size(), 2u);
  EXPECT_EQ(s.images[0].name,
            (fs::path("queries") / "@0543260.00@4178910.00@10@S@@@.png").string());
  EXPECT_EQ(s.images[1].name,
            (fs::path("queries") / "day1" / "@0543256.96@4178906.70@10@S@@@.jpg").string());
  EXPECT_FALSE(IsVprFolder(d / "missing"));
  EXPECT_FALSE(IsVprFolder(d / "queries" / "notes.txt"));
  EXPECT_FALSE(IsVprFolder(Fresh("vpr_empty")));
  ExpectErrorWith([&] { ReadVprFolder(Fresh("vpr_empty")); }, {"vpr_empty", "no images"});
}

TEST(WriteSequence, ImageCopyModeNamesRoundTrip) {
  for (const ImageCopyMode m :
       {ImageCopyMode::kCopy, ImageCopyMode::kSymlink, ImageCopyMode::kHardlink})
    EXPECT_EQ(ParseImageCopyMode(ImageCopyModeName(m)), m);
  EXPECT_EQ(ImageCopyModeName(WriteSequenceOptions{}.copy_mode), "copy");
  EXPECT_THROW(ParseImageCopyMode("move"), OptionError);
}

TEST(PositionsCsv, MetricAndLatLonAndErrors) {
  const fs::path d = Fresh("generic");
  Touch(d / "a.jpg");
  Touch(d / "b c.jpg");
  WriteFileAtomic(d / "positions.csv", "image,x,y\na.jpg,1,2\n\"b c.jpg\",3.5,-4\n");
  EXPECT_EQ(DetectDatasetFormat(d), "positions-csv");
  const Sequence s = OpenDataset(d);
  ASSERT_EQ(s.images.size(), 2u);
  EXPECT_EQ(s.images[1].name, "b c.jpg");
  EXPECT_DOUBLE_EQ(s.images[1].position->y_m, -4.0);
  WriteFileAtomic(d / "geo.csv", "image,lat,lon\na.jpg,43.2965,5.3698\n");
  const Sequence g = OpenDataset(d / "geo.csv");
  EXPECT_EQ(g.utm_zone, "31N");
  EXPECT_NEAR(g.images[0].position->x_m, 692230.469, 0.003);
  WriteFileAtomic(d / "bad.csv", "image,x,y\na.jpg,1,NaN\n");
  ExpectErrorWith([&] { ReadPositionsCsv(d / "bad.csv"); }, {"bad.csv:2", "not finite"});
  WriteFileAtomic(d / "bad.csv", "image,x\na.jpg,1\n");
  ExpectErrorWith([&] { ReadPositionsCsv(d / "bad.csv"); }, {"bad.csv:1", "image,x,y"});
  WriteFileAtomic(d / "bad.csv", "image,x,y\na.jpg,1\n");
  ExpectErrorWith([&] { ReadPositionsCsv(d / "bad.csv"); }, {"bad.csv:2", "2 fields"});
  WriteFileAtomic(d / "bad.csv", "image,x,y\nnone.jpg,1,2\n");
  ExpectErrorWith([&] { ReadPositionsCsv(d / "bad.csv"); }, {"bad.csv:2", "none.jpg"});
  WriteFileAtomic(d / "bad.csv", "name,x,y\n");
  ExpectErrorWith([&] { DetectDatasetFormat(d / "bad.csv"); }, {"bad.csv:1", "path_best"});
}

TEST(Colmap, CentresFromPosesAndPrefixSplit) {
  const fs::path d = Fresh("colmap");
  const fs::path m = d / "sparse" / "0";
  fs::create_directories(m);
  fs::create_directories(d / "2015" / "images");
  Touch(d / "2015" / "images" / "q.jpg");
  WriteFileAtomic(m / "cameras.txt",
                  "# Camera list\n1 RADIAL 1920 1080 1424.9 960 540 -0.0912 0.1131\n");
  // Image 1: identity rotation, t = (1,2,3) → C = (−1,−2,−3).
  // Image 2: 90° about z (qw = qz = √½), t = (1,0,0) → C = −Rᵀt = (0,1,0). Empty POINTS2D line.
  WriteFileAtomic(m / "images.txt",
                  "# Image list\n"
                  "1 1 0 0 0 1 2 3 1 2015/images/q.jpg\n"
                  "10 20 1 30 2\n"
                  "2 0.7071067811865476 0 0 0.7071067811865476 1 0 0 1 2016/images/d.jpg\n"
                  "\n");
  EXPECT_EQ(DetectDatasetFormat(d), "colmap");
  const Sequence s = OpenDataset(d);
  ASSERT_EQ(s.images.size(), 2u);
  EXPECT_EQ(s.images[0].name, "2015/images/q.jpg");
  EXPECT_EQ(s.images[0].path, fs::absolute(d / "2015/images/q.jpg"));
  EXPECT_NEAR(s.images[0].position->x_m, -1.0, 1e-12);
  EXPECT_NEAR(*s.images[0].position->z_m, -3.0, 1e-12);
  EXPECT_NEAR(s.images[1].position->x_m, 0.0, 1e-12);
  EXPECT_NEAR(s.images[1].position->y_m, 1.0, 1e-12);
  ASSERT_TRUE(s.calibration);
  EXPECT_DOUBLE_EQ(s.calibration->fx, 1424.9);
  EXPECT_DOUBLE_EQ(s.calibration->cx, 959.5);  // COLMAP's (0.5, 0.5) pixel centre → ours
  EXPECT_DOUBLE_EQ(s.calibration->k2, 0.1131);
  DatasetOptions q;
  q.include_prefix = "2015/";
  EXPECT_EQ(OpenDataset(d, q).images.size(), 1u);
  DatasetOptions db;
  db.exclude_prefix = "2015/";
  EXPECT_EQ(OpenDataset(d, db).images[0].name, "2016/images/d.jpg");
  const auto [a, b] = SplitByPrefix(s, "2016/");
  EXPECT_EQ(a.images.size(), 1u);
  EXPECT_EQ(b.images.size(), 1u);
  q.include_prefix = "2099/";
  EXPECT_THROW(OpenDataset(d, q), Error);
  WriteFileAtomic(m / "images.txt", "1 1 0 0 0 1 2 3 7 x.jpg\n\n");
  ExpectErrorWith([&] { ReadColmapText(d); }, {"images.txt:1", "unknown camera"});
  WriteFileAtomic(m / "images.txt", "1 1 0 0 0 1 2 x.jpg\n\n");
  ExpectErrorWith([&] { ReadColmapText(d); }, {"images.txt:1", "IMAGE_ID"});
}

// Image names from COLMAP images.txt, a positions CSV and rgb.csv / rgb.txt that leave their
// folder (or carry control characters) are refused with the file and row, by the one rule of
// core/safe_path.h.
TEST(UntrustedNames, TraversalIsRefusedWithFileAndRow) {
  const fs::path d = Fresh("untrusted");
  const fs::path m = d / "sparse" / "0";
  fs::create_directories(m);
  WriteFileAtomic(m / "cameras.txt", "1 PINHOLE 640 480 500 500 320 240\n");
  for (const char* name : {"../../etc/passwd", "/etc/passwd", "a/../../b.jpg"}) {
    WriteFileAtomic(m / "images.txt", std::string("1 1 0 0 0 1 2 3 1 ") + name + "\n\n");
    ExpectErrorWith([&] { ReadColmapText(d); }, {"images.txt:1: refused: file name", name});
  }
  Touch(d / "ok.jpg");
  WriteFileAtomic(d / "positions.csv", "image,x,y\nok.jpg,1,2\n../up.jpg,3,4\n");
  ExpectErrorWith([&] { ReadPositionsCsv(d / "positions.csv"); },
                  {"positions.csv:3: refused", "'../up.jpg' has a '..' component"});
  WriteFileAtomic(d / "positions.csv", "image,x,y\n\"a\tb.jpg\",1,2\n");
  ExpectErrorWith([&] { ReadPositionsCsv(d / "positions.csv"); },
                  {"positions.csv:2: refused", "control character"});
  const fs::path v = Fresh("untrusted_vslamlab");
  WriteFileAtomic(v / "rgb.csv", "ts_rgb_0 (ns),path_rgb_0\n1,rgb_0/a.png\n2,../../b.png\n");
  ExpectErrorWith([&] { ReadVslamLab(v); }, {"rgb.csv:3: refused", "'../../b.png'"});
  fs::remove(v / "rgb.csv");
  WriteFileAtomic(v / "rgb.txt", "# legacy\n1.0 /abs/a.png\n");
  ExpectErrorWith([&] { ReadVslamLab(v); }, {"rgb.txt:2: refused", "absolute path"});
  // VPR folder names come from the listing: a control character in one is refused too.
  const fs::path vpr = Fresh("untrusted_vpr");
  Touch(vpr / "@1@2@\x01.jpg");
  ExpectErrorWith([&] { ReadVprFolder(vpr); }, {"refused", "control character"});
}

// A symbolic link at OUT/rgb_0 would send every image outside the output folder.
TEST(UntrustedNames, WriteSequenceRefusesASymlinkedImageFolder) {
  const fs::path src = WriteCurrent("symlink_src");
  const fs::path out = Fresh("symlink_out"), elsewhere = Fresh("symlink_elsewhere");
  fs::create_symlink(elsewhere, out / "rgb_0");
  WriteSequenceOptions w;
  w.overwrite = true;
  ExpectErrorWith([&] { WriteSequence(ReadVslamLab(src), out, w); }, {"symbolic link"});
  EXPECT_TRUE(fs::is_empty(elsewhere));
}

// YAML inputs: a size cap and a nesting cap before yaml-cpp parses anything.
TEST(InputLimits, CalibrationYamlDepthAndSize) {
  const fs::path d = Fresh("yaml_limits");
  WriteFileAtomic(d / "calibration.yaml", "cameras: " + std::string(100, '[') + "\n");
  ExpectErrorWith([&] { ReadCalibrationYaml(d / "calibration.yaml"); },
                  {"calibration.yaml", "nested deeper than 64 levels"});
  WriteFileAtomic(d / "calibration.yaml", "# " + std::string((16 << 20) + 1, 'x') + "\n");
  ExpectErrorWith([&] { ReadCalibrationYaml(d / "calibration.yaml"); },
                  {"calibration.yaml", "larger than the limit"});
}

TEST(OpenDataset, UnknownLayoutSaysWhatItLookedFor) {
  const fs::path d = Fresh("unknown");
  Touch(d / "x.txt");
  ExpectErrorWith([&] { OpenDataset(d); }, {"unknown dataset layout", "rgb.csv"});
  ExpectErrorWith([&] { OpenDataset(d / "nope"); }, {"not found"});
  DatasetOptions o;
  o.format = "weird";
  EXPECT_THROW(OpenDataset(d, o), OptionError);
}

}  // namespace
}  // namespace underloc::datasets
