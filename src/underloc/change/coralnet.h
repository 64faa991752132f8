#pragma once
// CoralNet point annotations: reading and writing CoralNet's annotation CSV, and carrying the
// points of one visit's image into a registered image of another visit.
//
// CoralNet's layout (what its "Export annotations" writes and "Upload annotations" reads): one row
// per point with at least the columns `Name` (image file name), `Row`, `Column` (0-based pixel
// row / column, i.e. y / x in the project's pixel-centre frame: the point (x, y) = (Column, Row))
// and `Label` (the label's short code). Every other column (a leading unnamed index, `Date`,
// `Aux1`…, `Annotator`, `Machine suggestion N`, …) is kept as it was, in its place.
//
//   CoralNetAnnotations a = ReadCoralNetCsv("annotations.csv");   // a.problems: skipped rows
//   PointTransferResult t = TransferPoints(a, "db.jpg", "query.jpg", H_query_to_db, query_size,
//                                          db_size, changed_db, PointTransferOptions{});
//   WriteCoralNetCsv("OUT/annotations_transferred.csv", t.transferred);
//
// Transfer direction: H maps a QUERY pixel to the DATABASE image (geometry/homography.h), so a
// database point p goes to the query at H^-1 p (with the projective division). A point is
// `outside` when its nearest query pixel is outside the query frame (the overlap rule of
// change/compare.h), `changed` when the database pixel under it is in the detected change mask,
// else `inside`.
#include <cstdint>
#include <filesystem>
#include <opencv2/core.hpp>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace underloc::change {

struct CoralNetPoint {
  std::string name;                 // image file name (the `Name` column)
  double row = 0;                   // 0-based pixel row (y)
  double column = 0;                // 0-based pixel column (x)
  std::string label;                // short code
  std::size_t line = 0;             // 1-based line of the source file the row starts on
  std::vector<std::string> fields;  // every field of the row, in header order (extras kept)
};

struct CoralNetAnnotations {
  std::filesystem::path path;       // source file (for messages), "<memory>" for text
  std::vector<std::string> header;  // column names in file order
  int name_col = -1, row_col = -1, column_col = -1, label_col = -1;
  std::vector<CoralNetPoint> points;  // the well-formed rows, in file order
  std::vector<std::string> problems;  // "<file>:<line>: <what>" for every row skipped

  // Points of one image (Name compared by file name: "dir/a.jpg" matches "a.jpg").
  std::vector<const CoralNetPoint*> PointsOf(std::string_view image_name) const;
};

// Parses CoralNet annotation CSV. Throws underloc::Error naming the file when a required column
// (Name, Row, Column, Label) is missing or the CSV itself is malformed (unterminated quote). A row
// with missing fields, an empty Name or Label, or a Row/Column that is not a finite number >= 0 is
// reported in `problems` (by file and line) and skipped; every other row is kept.
CoralNetAnnotations ParseCoralNetCsv(std::string_view text,
                                     const std::filesystem::path& path = "<memory>");
CoralNetAnnotations ReadCoralNetCsv(const std::filesystem::path& path);

struct CoralNetWriteOptions {
  bool integer_pixels = false;  // round Row/Column to integers (what CoralNet's upload takes);
                                // false writes 3 decimals (exact round trips)
  void Check() const {}
};

// CSV text in the layout of `a.header` (points' `fields` with Name/Row/Column/Label replaced by
// the point's values); `extra_columns` are appended to the header (or overwrite a column of that
// name already there) with `extra[i]` as row i's values (both may be empty). Fields are
// CSV-escaped.
std::string CoralNetCsv(const CoralNetAnnotations& a, const CoralNetWriteOptions& options = {},
                        const std::vector<std::string>& extra_columns = {},
                        const std::vector<std::vector<std::string>>& extra = {});
// The same, written atomically.
void WriteCoralNetCsv(const std::filesystem::path& path, const CoralNetAnnotations& a,
                      const CoralNetWriteOptions& options = {},
                      const std::vector<std::string>& extra_columns = {},
                      const std::vector<std::vector<std::string>>& extra = {});

enum class PointStatus { kInside, kOutside, kChanged };
std::string PointStatusName(PointStatus s);  // "inside" | "outside" | "changed"

struct PointTransferOptions {
  // Points transferred to the other image but outside its frame are kept in the output (status
  // `outside`, position as mapped) when true, dropped when false.
  bool keep_outside = true;
  CoralNetWriteOptions write;  // how annotations_transferred.csv writes positions
  void Check() const { write.Check(); }
};

struct TransferredPoint {
  const CoralNetPoint* source = nullptr;  // the database image's point
  cv::Point2d query_xy;                   // its position in the query image (x = Column, y = Row)
  PointStatus status = PointStatus::kInside;
};

struct PointTransferResult {
  std::vector<TransferredPoint> points;         // one per source point of the database image
  CoralNetAnnotations transferred;              // the query image's annotations (Name = query name)
  std::vector<std::vector<std::string>> extra;  // per transferred row: status, source_line
  std::vector<std::string> problems;  // source file problems and points refused here (by line)
  int inside = 0, outside = 0, changed = 0;
};

// Maps every point of `db_name` (by file name) in `a` into the query image through H^-1 (H maps a
// query pixel to the database image). `changed_db`: CV_8U in database pixels, nonzero = detected
// change (may be empty). Points of other images and points outside the database image
// (`db_size`) are reported in `problems` and skipped. Throws underloc::Error on a degenerate H
// or a change mask of the wrong size.
PointTransferResult TransferPoints(const CoralNetAnnotations& a, std::string_view db_name,
                                   std::string_view query_name, const cv::Matx33d& H_query_to_db,
                                   cv::Size query_size, cv::Size db_size, const cv::Mat& changed_db,
                                   const PointTransferOptions& options);

// Columns TransferPoints' output adds to CoralNet's: status (inside|outside|changed) and
// source_line (line of the point in the source file).
std::vector<std::string> TransferExtraColumns();

}  // namespace underloc::change
