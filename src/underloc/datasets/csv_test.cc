#include "underloc/datasets/csv.h"

#include <gtest/gtest.h>

#include <cmath>

#include "underloc/core/error.h"

namespace underloc::datasets {
namespace {

TEST(Csv, BomCrlfAndQuotedFields) {
  const std::string text =
      "\xEF\xBB\xBF"
      "image, x ,y\r\n"
      "\"a,b.jpg\",1.5,2\r\n"
      "\r\n"
      "\"say \"\"hi\"\".png\",3,4\r\n"
      "\"multi\nline.png\",5,6\n"
      "last.png,7,8";
  const CsvTable t = ParseCsv(text, "f.csv");
  ASSERT_EQ(t.header, (std::vector<std::string>{"image", "x", "y"}));
  ASSERT_EQ(t.rows.size(), 4u);
  EXPECT_EQ(t.rows[0].fields[0], "a,b.jpg");
  EXPECT_EQ(t.rows[0].line, 2u);
  EXPECT_EQ(t.rows[1].fields[0], "say \"hi\".png");
  EXPECT_EQ(t.rows[1].line, 4u);  // the empty line 3 is skipped but counted
  EXPECT_EQ(t.rows[2].fields[0], "multi\nline.png");
  EXPECT_EQ(t.rows[2].line, 5u);
  EXPECT_EQ(t.rows[3].line, 7u);  // the quoted line break counts
  EXPECT_EQ(t.rows[3].fields[2], "8");
  EXPECT_EQ(t.Column("x"), 1);
  EXPECT_EQ(t.Where(t.rows[3]), "f.csv:7");
}

TEST(Csv, EmptyTrailingFieldsAreKept) {
  const CsvTable t = ParseCsv("a,b,c\n1,,\n", "f.csv");
  ASSERT_EQ(t.rows.size(), 1u);
  EXPECT_EQ(t.rows[0].fields.size(), 3u);
}

TEST(Csv, MalformedInputNamesFileAndLine) {
  try {
    ParseCsv("a,b\n1,\"open\n2,3\n", "bad.csv");
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("bad.csv:2"), std::string::npos) << e.what();
  }
  try {
    ParseCsv("a,b\n1,x\"y\n", "bad.csv");
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("bad.csv:2"), std::string::npos) << e.what();
  }
  EXPECT_THROW(ParseCsv("", "empty.csv"), Error);
  const CsvTable t = ParseCsv("a,b\n", "h.csv");
  try {
    t.RequireColumn("image");
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("h.csv:1: missing column 'image'"), std::string::npos)
        << e.what();
  }
}

TEST(Csv, NumberParsing) {
  EXPECT_EQ(ParseFiniteDouble(" 1.25 "), 1.25);
  EXPECT_FALSE(ParseFiniteDouble("nan"));
  EXPECT_FALSE(ParseFiniteDouble("NaN"));
  EXPECT_FALSE(ParseFiniteDouble(""));
  EXPECT_FALSE(ParseFiniteDouble("1.2.3"));
  EXPECT_FALSE(ParseFiniteDouble("inf"));
  EXPECT_TRUE(std::isnan(*ParseDouble("NaN")));
  EXPECT_EQ(ParseInt64("1700000000123456789"), 1700000000123456789LL);
  EXPECT_FALSE(ParseInt64("1.5"));
  EXPECT_EQ(SplitWhitespace(" 1.0\t rgb/a.png \r"), (std::vector<std::string>{"1.0", "rgb/a.png"}));
}

}  // namespace
}  // namespace underloc::datasets
