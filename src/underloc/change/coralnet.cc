#include "underloc/change/coralnet.h"

#include <algorithm>
#include <cmath>
#include <iomanip>
#include <sstream>

#include "underloc/core/error.h"
#include "underloc/core/fs.h"
#include "underloc/datasets/csv.h"
#include "underloc/geometry/homography.h"

namespace underloc::change {
namespace fs = std::filesystem;

namespace {

std::string FileName(std::string_view name) {
  return fs::path(std::string(name)).filename().string();
}

std::string Where(const fs::path& path, std::size_t line) {
  std::ostringstream ss;
  ss << path.string() << ':' << line;
  return ss.str();
}

std::string Pixel(double v, bool integer) {
  std::ostringstream ss;
  if (integer) {
    ss << std::llround(v);
  } else {
    ss << std::fixed << std::setprecision(3) << v;
  }
  return ss.str();
}

}  // namespace

std::vector<const CoralNetPoint*> CoralNetAnnotations::PointsOf(std::string_view image_name) const {
  const std::string want = FileName(image_name);
  std::vector<const CoralNetPoint*> out;
  for (const auto& p : points)
    if (FileName(p.name) == want) out.push_back(&p);
  return out;
}

CoralNetAnnotations ParseCoralNetCsv(std::string_view text, const fs::path& path) {
  const datasets::CsvTable t = datasets::ParseCsv(text, path);
  CoralNetAnnotations a;
  a.path = path;
  a.header = t.header;
  std::string missing;
  for (auto [name, col] : {std::pair<const char*, int*>{"Name", &a.name_col},
                           {"Row", &a.row_col},
                           {"Column", &a.column_col},
                           {"Label", &a.label_col}}) {
    *col = t.Column(name);
    if (*col < 0) missing += missing.empty() ? name : std::string(", ") + name;
  }
  if (!missing.empty()) {
    std::string cols;
    for (const auto& h : t.header) cols += (cols.empty() ? "" : ", ") + h;
    throw Error(path.string() + ": not a CoralNet annotation file, missing column(s) " + missing +
                " (header: " + cols + ")");
  }
  for (const auto& row : t.rows) {
    auto problem = [&](const std::string& what) {
      a.problems.push_back(Where(path, row.line) + ": " + what + "; row skipped");
    };
    if (row.fields.size() < t.header.size()) {
      std::ostringstream ss;
      ss << row.fields.size() << " fields, the header has " << t.header.size();
      problem(ss.str());
      continue;
    }
    CoralNetPoint p;
    p.line = row.line;
    p.fields = row.fields;
    p.name = datasets::Trim(row.fields[a.name_col]);
    p.label = datasets::Trim(row.fields[a.label_col]);
    const std::string rs = datasets::Trim(row.fields[a.row_col]);
    const std::string cs = datasets::Trim(row.fields[a.column_col]);
    const auto r = datasets::ParseFiniteDouble(rs), c = datasets::ParseFiniteDouble(cs);
    if (p.name.empty()) {
      problem("empty Name");
    } else if (p.label.empty()) {
      problem("empty Label");
    } else if (!r || !c) {
      problem("Row '" + rs + "' / Column '" + cs + "' is not a number");
    } else if (*r < 0 || *c < 0) {
      problem("Row '" + rs + "' / Column '" + cs + "' is negative");
    } else {
      p.row = *r;
      p.column = *c;
      a.points.push_back(std::move(p));
    }
  }
  return a;
}

CoralNetAnnotations ReadCoralNetCsv(const fs::path& path) {
  return ParseCoralNetCsv(ReadFileToString(path), path);
}

std::string CoralNetCsv(const CoralNetAnnotations& a, const CoralNetWriteOptions& options,
                        const std::vector<std::string>& extra_columns,
                        const std::vector<std::vector<std::string>>& extra) {
  options.Check();
  if (!extra.empty() && extra.size() != a.points.size())
    throw Error("CoralNetCsv: " + std::to_string(extra.size()) + " extra rows for " +
                std::to_string(a.points.size()) + " points");
  // An extra column already in the header (a file that went through a transfer before) is
  // overwritten in place; the others are appended.
  std::vector<std::string> header = a.header;
  std::vector<std::size_t> extra_at;
  for (const auto& name : extra_columns) {
    const auto it = std::find(header.begin(), header.end(), name);
    extra_at.push_back(static_cast<std::size_t>(it - header.begin()));
    if (it == header.end()) header.push_back(name);
  }
  std::ostringstream ss;
  auto line = [&](const std::vector<std::string>& fields) {
    for (std::size_t i = 0; i < fields.size(); ++i) ss << (i ? "," : "") << CsvEscape(fields[i]);
    ss << '\n';
  };
  line(header);
  for (std::size_t i = 0; i < a.points.size(); ++i) {
    const CoralNetPoint& p = a.points[i];
    std::vector<std::string> f = p.fields;
    f.resize(header.size());
    f[a.name_col] = p.name;
    f[a.row_col] = Pixel(p.row, options.integer_pixels);
    f[a.column_col] = Pixel(p.column, options.integer_pixels);
    f[a.label_col] = p.label;
    if (!extra.empty())
      for (std::size_t k = 0; k < extra_at.size() && k < extra[i].size(); ++k)
        f[extra_at[k]] = extra[i][k];
    line(f);
  }
  return ss.str();
}

void WriteCoralNetCsv(const fs::path& path, const CoralNetAnnotations& a,
                      const CoralNetWriteOptions& options,
                      const std::vector<std::string>& extra_columns,
                      const std::vector<std::vector<std::string>>& extra) {
  WriteFileAtomic(path, CoralNetCsv(a, options, extra_columns, extra));
}

std::string PointStatusName(PointStatus s) {
  switch (s) {
    case PointStatus::kInside:
      return "inside";
    case PointStatus::kOutside:
      return "outside";
    case PointStatus::kChanged:
      return "changed";
  }
  return "inside";
}

std::vector<std::string> TransferExtraColumns() { return {"status", "source_line"}; }

PointTransferResult TransferPoints(const CoralNetAnnotations& a, std::string_view db_name,
                                   std::string_view query_name, const cv::Matx33d& H_query_to_db,
                                   cv::Size query_size, cv::Size db_size, const cv::Mat& changed_db,
                                   const PointTransferOptions& options) {
  options.Check();
  CheckHomography(H_query_to_db, "TransferPoints");
  if (!changed_db.empty() && (changed_db.type() != CV_8U || changed_db.size() != db_size))
    throw Error("TransferPoints: the change mask must be CV_8U of the database image's size");
  const cv::Matx33d H_db_to_query = H_query_to_db.inv();
  const std::string db_file = FileName(db_name);
  PointTransferResult r;
  r.problems = a.problems;
  r.transferred.path = a.path;
  r.transferred.header = a.header;
  r.transferred.name_col = a.name_col;
  r.transferred.row_col = a.row_col;
  r.transferred.column_col = a.column_col;
  r.transferred.label_col = a.label_col;
  // Pixel indices by the rounding rule of the mask warps (cvRound: nearest, ties to even).
  auto inside = [](cv::Point2d p, cv::Size s, cv::Point& px) {
    if (!std::isfinite(p.x) || !std::isfinite(p.y)) return false;
    if (std::abs(p.x) > 1e9 || std::abs(p.y) > 1e9) return false;
    px = {cvRound(p.x), cvRound(p.y)};
    return px.x >= 0 && px.y >= 0 && px.x < s.width && px.y < s.height;
  };
  for (const auto& p : a.points) {
    if (FileName(p.name) != db_file) {
      r.problems.push_back(Where(a.path, p.line) + ": image '" + p.name +
                           "' is not the database image '" + db_file + "'; row skipped");
      continue;
    }
    const cv::Point2d xy(p.column, p.row);
    cv::Point db_px;
    if (!inside(xy, db_size, db_px)) {
      std::ostringstream ss;
      ss << Where(a.path, p.line) << ": point (Row " << p.row << ", Column " << p.column
         << ") is outside the " << db_size.width << "x" << db_size.height << " image '" << db_file
         << "'; row skipped";
      r.problems.push_back(ss.str());
      continue;
    }
    TransferredPoint t;
    t.source = &p;
    const cv::Vec3d q = H_db_to_query * cv::Vec3d(xy.x, xy.y, 1.0);
    t.query_xy = q[2] != 0.0 ? cv::Point2d(q[0] / q[2], q[1] / q[2])
                             : cv::Point2d(std::nan(""), std::nan(""));
    cv::Point q_px;
    if (q[2] <= 0.0 || !inside(t.query_xy, query_size, q_px)) {
      t.status = PointStatus::kOutside;
      ++r.outside;
    } else if (!changed_db.empty() && changed_db.at<uchar>(db_px) != 0) {
      t.status = PointStatus::kChanged;
      ++r.changed;
    } else {
      t.status = PointStatus::kInside;
      ++r.inside;
    }
    r.points.push_back(t);
    if (t.status == PointStatus::kOutside && !options.keep_outside) continue;
    if (t.status == PointStatus::kOutside && !std::isfinite(t.query_xy.x)) continue;
    CoralNetPoint out = p;
    out.name = FileName(query_name);
    out.column = t.query_xy.x;
    out.row = t.query_xy.y;
    r.transferred.points.push_back(std::move(out));
    r.extra.push_back({PointStatusName(t.status), std::to_string(p.line)});
  }
  return r;
}

}  // namespace underloc::change
