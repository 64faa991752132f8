#include "underloc/change/coralnet.h"

#include <gtest/gtest.h>

#include <opencv2/imgcodecs.hpp>

#include "underloc/core/error.h"
#include "underloc/core/fs.h"

namespace underloc::change {
namespace {
namespace fs = std::filesystem;

// CoralNet's export layout: a leading unnamed index column, extras around Row/Column/Label.
const char* kCsv =
    ",Name,Date,Row,Column,Label,Annotator,Comments\n"
    "0,db.jpg,2008-04-15,10,20,Sand,Imported,\"quoted, with comma\"\n"
    "1,db.jpg,2008-04-15,100,150,Porit,Imported,\n"
    "2,db.jpg,2008-04-15,200,30,CCA,Imported,\n";

TEST(CoralNet, ReadsTheExportLayoutAndKeepsEveryColumn) {
  const CoralNetAnnotations a = ParseCoralNetCsv(kCsv, "a.csv");
  ASSERT_EQ(a.points.size(), 3u);
  EXPECT_TRUE(a.problems.empty());
  EXPECT_EQ(a.header.size(), 8u);
  EXPECT_EQ(a.points[0].name, "db.jpg");
  EXPECT_EQ(a.points[0].row, 10);
  EXPECT_EQ(a.points[0].column, 20);
  EXPECT_EQ(a.points[1].label, "Porit");
  EXPECT_EQ(a.points[0].line, 2u);
  EXPECT_EQ(a.points[0].fields[7], "quoted, with comma");
  // Written back with integer pixels, the file is the same text.
  CoralNetWriteOptions w;
  w.integer_pixels = true;
  EXPECT_EQ(CoralNetCsv(a, w), kCsv);
  EXPECT_EQ(a.PointsOf("some/folder/db.jpg").size(), 3u);
  EXPECT_TRUE(a.PointsOf("other.jpg").empty());
}

TEST(CoralNet, MalformedRowsAreReportedByLineAndSkipped) {
  const std::string text =
      "Name,Row,Column,Label,Extra\n"
      "db.jpg,1,2,Sand,x\n"
      "db.jpg,abc,2,Sand,x\n"  // line 3: non-numeric row
      "db.jpg,5\n"             // line 4: missing fields
      "db.jpg,-1,2,Sand,x\n"   // line 5: negative
      "db.jpg,3,4,,x\n"        // line 6: empty label
      ",3,4,Sand,x\n"          // line 7: empty name
      "db.jpg,7,8,CCA,y\n";    // kept
  const CoralNetAnnotations a = ParseCoralNetCsv(text, "bad.csv");
  ASSERT_EQ(a.points.size(), 2u);
  EXPECT_EQ(a.points[1].label, "CCA");
  ASSERT_EQ(a.problems.size(), 5u);
  EXPECT_NE(a.problems[0].find("bad.csv:3"), std::string::npos) << a.problems[0];
  EXPECT_NE(a.problems[0].find("not a number"), std::string::npos);
  EXPECT_NE(a.problems[1].find("bad.csv:4"), std::string::npos) << a.problems[1];
  EXPECT_NE(a.problems[2].find("bad.csv:5"), std::string::npos);
  EXPECT_NE(a.problems[3].find("empty Label"), std::string::npos);
  EXPECT_NE(a.problems[4].find("empty Name"), std::string::npos);
  try {
    ParseCoralNetCsv("Name,Row,Col,Label\n", "x.csv");
    ADD_FAILURE() << "expected an Error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("x.csv"), std::string::npos);
    EXPECT_NE(std::string(e.what()).find("Column"), std::string::npos);
  }
}

// A similarity with a little perspective: query pixel -> database pixel.
cv::Matx33d TestH() {
  const double a = 0.2, s = 1.1;
  return cv::Matx33d(s * std::cos(a), -s * std::sin(a), 40, s * std::sin(a), s * std::cos(a), -25,
                     1e-5, -2e-5, 1);
}

TEST(CoralNet, TransferAndBackWithinHalfAPixel) {
  const cv::Size qs(320, 240), ds(320, 240);
  std::string text = "Name,Row,Column,Label\n";
  for (int r = 0; r < 240; r += 17)
    for (int c = 0; c < 320; c += 23)
      text += "db.jpg," + std::to_string(r) + "," + std::to_string(c) + ",Sand\n";
  const CoralNetAnnotations a = ParseCoralNetCsv(text, "grid.csv");
  const cv::Matx33d H = TestH();
  const PointTransferResult fwd =
      TransferPoints(a, "db.jpg", "dir/query.jpg", H, qs, ds, cv::Mat(), PointTransferOptions{});
  ASSERT_EQ(fwd.points.size(), a.points.size());
  EXPECT_GT(fwd.inside, 0);
  EXPECT_GT(fwd.outside, 0);
  EXPECT_EQ(fwd.inside + fwd.outside + fwd.changed, static_cast<int>(a.points.size()));
  // Through the written CSV (3 decimals) and back: the query is now the "database" image. Points
  // outside the query frame may have negative positions there, which a reader refuses (reported).
  const CoralNetAnnotations written =
      ParseCoralNetCsv(CoralNetCsv(fwd.transferred, {}, TransferExtraColumns(), fwd.extra), "t");
  EXPECT_EQ(written.points.size() + written.problems.size(), a.points.size());
  EXPECT_EQ(written.points[0].name, "query.jpg");
  EXPECT_EQ(written.header.back(), "source_line");
  CoralNetAnnotations inside_only = written;
  inside_only.points.clear();
  std::vector<const CoralNetPoint*> sources;
  for (const auto& p : written.points) {
    if (p.fields[written.header.size() - 2] != "inside") continue;
    inside_only.points.push_back(p);
    const std::size_t line = std::stoul(p.fields.back());
    for (const auto& s : a.points)
      if (s.line == line) sources.push_back(&s);
  }
  ASSERT_EQ(sources.size(), static_cast<std::size_t>(fwd.inside));
  const PointTransferResult back = TransferPoints(inside_only, "query.jpg", "db.jpg", H.inv(), ds,
                                                  qs, cv::Mat(), PointTransferOptions{});
  ASSERT_EQ(back.points.size(), sources.size());
  EXPECT_EQ(back.outside, 0);
  for (std::size_t i = 0; i < sources.size(); ++i) {
    EXPECT_NEAR(back.points[i].query_xy.x, sources[i]->column, 0.5);
    EXPECT_NEAR(back.points[i].query_xy.y, sources[i]->row, 0.5);
  }
}

TEST(CoralNet, StatusAndRefusedPoints) {
  const cv::Size qs(100, 100), ds(100, 100);
  const cv::Matx33d H(1, 0, 30, 0, 1, 0, 0, 0, 1);  // query x + 30 = database x
  const std::string text =
      "Name,Row,Column,Label\n"
      "db.jpg,50,10,Sand\n"    // x 10 -> query x -20: outside
      "db.jpg,50,60,Sand\n"    // -> query x 30, on the change mask
      "db.jpg,20,80,Porit\n"   // -> query x 50: inside
      "other.jpg,5,5,Sand\n"   // line 5: another image
      "db.jpg,150,20,Sand\n";  // line 6: outside the database image
  const CoralNetAnnotations a = ParseCoralNetCsv(text, "s.csv");
  cv::Mat changed = cv::Mat::zeros(ds, CV_8U);
  changed(cv::Rect(55, 45, 10, 10)).setTo(255);
  const PointTransferResult r =
      TransferPoints(a, "db.jpg", "q.jpg", H, qs, ds, changed, PointTransferOptions{});
  ASSERT_EQ(r.points.size(), 3u);
  EXPECT_EQ(r.points[0].status, PointStatus::kOutside);
  EXPECT_EQ(r.points[1].status, PointStatus::kChanged);
  EXPECT_EQ(r.points[2].status, PointStatus::kInside);
  EXPECT_DOUBLE_EQ(r.points[2].query_xy.x, 50);
  EXPECT_DOUBLE_EQ(r.points[2].query_xy.y, 20);
  EXPECT_EQ(r.outside, 1);
  EXPECT_EQ(r.changed, 1);
  EXPECT_EQ(r.inside, 1);
  ASSERT_EQ(r.problems.size(), 2u);
  EXPECT_NE(r.problems[0].find("s.csv:5"), std::string::npos) << r.problems[0];
  EXPECT_NE(r.problems[1].find("s.csv:6"), std::string::npos) << r.problems[1];
  ASSERT_EQ(r.extra.size(), 3u);
  EXPECT_EQ(r.extra[1][0], "changed");
  EXPECT_EQ(r.extra[1][1], "3");
  PointTransferOptions drop;
  drop.keep_outside = false;
  EXPECT_EQ(
      TransferPoints(a, "db.jpg", "q.jpg", H, qs, ds, changed, drop).transferred.points.size(), 2u);
  EXPECT_THROW(TransferPoints(a, "db.jpg", "q.jpg", cv::Matx33d::zeros(), qs, ds, changed, {}),
               Error);
  EXPECT_THROW(TransferPoints(a, "db.jpg", "q.jpg", H, qs, ds, cv::Mat::zeros(5, 5, CV_8U), {}),
               Error);
}

TEST(CoralNet, RealCoralNetExport) {
  const fs::path dir = fs::path(UNDERLOC_SHARED_DATA) / "coralnet";
  const fs::path csv = dir / "mcr_lter1_fringingreef_pole1-2_qu1_20080415.csv";
  if (!fs::exists(csv)) GTEST_SKIP() << "needs ../shared/data/coralnet (real CoralNet export)";
  const CoralNetAnnotations a = ReadCoralNetCsv(csv);
  EXPECT_TRUE(a.problems.empty()) << a.problems.front();
  ASSERT_GE(a.points.size(), 100u);
  EXPECT_EQ(a.header.front(), "");  // the unnamed index column
  const fs::path jpg = dir / a.points.front().name;
  const cv::Mat img = cv::imread(jpg.string());
  ASSERT_FALSE(img.empty()) << jpg;
  // Every point lies in its image; transferred through a pure translation of the whole frame
  // they come back exactly, and all extra columns are kept.
  const cv::Matx33d H(1, 0, 0.25, 0, 1, -0.5, 0, 0, 1);
  const PointTransferResult r = TransferPoints(a, jpg.filename().string(), "next_visit.jpg", H,
                                               img.size(), img.size(), cv::Mat(), {});
  EXPECT_EQ(r.problems.size(), 0u) << r.problems.front();
  ASSERT_EQ(r.points.size(), a.points.size());
  for (const auto& p : r.points) {
    if (p.status == PointStatus::kOutside) continue;
    EXPECT_NEAR(p.query_xy.x, p.source->column - 0.25, 1e-9);
    EXPECT_NEAR(p.query_xy.y, p.source->row + 0.5, 1e-9);
  }
  const std::string out = CoralNetCsv(r.transferred, {}, TransferExtraColumns(), r.extra);
  const CoralNetAnnotations back = ParseCoralNetCsv(out, "transferred.csv");
  EXPECT_EQ(back.header.size(), a.header.size() + 2);
  ASSERT_EQ(back.points.size(), r.transferred.points.size());
  EXPECT_EQ(back.points[0].fields[a.header.size() - 1], a.points[0].fields.back());
}

}  // namespace
}  // namespace underloc::change
