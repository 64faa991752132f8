#include "underloc/datasets/csv.h"

#include <cerrno>
#include <cmath>
#include <cstdlib>

#include "underloc/core/error.h"
#include "underloc/core/fs.h"

namespace underloc::datasets {

std::string Trim(std::string_view s) {
  std::size_t b = 0, e = s.size();
  while (b < e && (s[b] == ' ' || s[b] == '\t' || s[b] == '\r' || s[b] == '\n')) ++b;
  while (e > b && (s[e - 1] == ' ' || s[e - 1] == '\t' || s[e - 1] == '\r' || s[e - 1] == '\n')) {
    --e;
  }
  return std::string(s.substr(b, e - b));
}

int CsvTable::Column(std::string_view name) const {
  for (std::size_t i = 0; i < header.size(); ++i) {
    if (header[i] == name) return static_cast<int>(i);
  }
  return -1;
}

int CsvTable::RequireColumn(std::string_view name) const {
  const int c = Column(name);
  if (c < 0) {
    std::string h;
    for (const auto& s : header) h += (h.empty() ? "" : ",") + s;
    throw Error(path.string() + ":1: missing column '" + std::string(name) + "' (header is '" + h +
                "')");
  }
  return c;
}

const std::string& CsvTable::Field(const CsvRow& row, int column) const {
  static const std::string kEmpty;
  if (column < 0 || static_cast<std::size_t>(column) >= row.fields.size()) return kEmpty;
  return row.fields[column];
}

std::string CsvTable::Where(const CsvRow& row) const {
  return path.string() + ":" + std::to_string(row.line);
}

CsvTable ParseCsv(std::string_view text, const std::filesystem::path& path) {
  if (text.size() >= 3 && static_cast<unsigned char>(text[0]) == 0xEF &&
      static_cast<unsigned char>(text[1]) == 0xBB && static_cast<unsigned char>(text[2]) == 0xBF) {
    text.remove_prefix(3);
  }
  CsvTable table;
  table.path = path;
  std::vector<CsvRow> rows;
  CsvRow row;
  std::string field;
  std::size_t line = 1;
  row.line = 1;
  bool in_quotes = false, field_was_quoted = false, any = false;
  auto end_field = [&]() {
    row.fields.push_back(field_was_quoted ? field : Trim(field));
    field.clear();
    field_was_quoted = false;
  };
  auto end_row = [&]() {
    end_field();
    const bool empty = row.fields.size() == 1 && row.fields[0].empty() && !any;
    if (!empty) rows.push_back(std::move(row));
    row = CsvRow{};
    any = false;
  };
  for (std::size_t i = 0; i < text.size(); ++i) {
    const char c = text[i];
    if (in_quotes) {
      if (c == '"') {
        if (i + 1 < text.size() && text[i + 1] == '"') {
          field += '"';
          ++i;
        } else {
          in_quotes = false;
        }
      } else {
        if (c == '\n' || (c == '\r' && !(i + 1 < text.size() && text[i + 1] == '\n'))) ++line;
        field += c;
      }
      continue;
    }
    if (c == '"') {
      if (!Trim(field).empty() || field_was_quoted) {
        throw Error(path.string() + ":" + std::to_string(line) +
                    ": stray quote inside an unquoted field");
      }
      field.clear();
      in_quotes = field_was_quoted = any = true;
    } else if (c == ',') {
      end_field();
      any = true;
    } else if (c == '\r' || c == '\n') {
      if (c == '\r' && i + 1 < text.size() && text[i + 1] == '\n') ++i;
      end_row();
      ++line;
      row.line = line;
    } else {
      if (field_was_quoted && c != ' ' && c != '\t') {
        throw Error(path.string() + ":" + std::to_string(line) +
                    ": characters after a closing quote");
      }
      if (!field_was_quoted) field += c;
      any = true;
    }
  }
  if (in_quotes) {
    throw Error(path.string() + ":" + std::to_string(row.line) + ": unterminated quoted field");
  }
  if (any || !field.empty() || !row.fields.empty()) end_row();
  if (rows.empty()) throw Error(path.string() + ": empty CSV file (no header)");
  table.header = std::move(rows.front().fields);
  for (auto& h : table.header) h = Trim(h);
  rows.erase(rows.begin());
  table.rows = std::move(rows);
  return table;
}

CsvTable ReadCsv(const std::filesystem::path& path) {
  return ParseCsv(ReadFileToString(path), path);
}

std::vector<std::string> SplitWhitespace(std::string_view line) {
  std::vector<std::string> out;
  std::string cur;
  for (char c : line) {
    if (c == ' ' || c == '\t' || c == '\r' || c == '\n' || c == ',') {
      if (!cur.empty()) out.push_back(std::move(cur));
      cur.clear();
    } else {
      cur += c;
    }
  }
  if (!cur.empty()) out.push_back(std::move(cur));
  return out;
}

std::optional<double> ParseDouble(std::string_view s) {
  const std::string t = Trim(s);
  if (t.empty()) return std::nullopt;
  errno = 0;
  char* end = nullptr;
  const double v = std::strtod(t.c_str(), &end);
  if (end != t.c_str() + t.size() || errno == ERANGE) return std::nullopt;
  return v;
}

std::optional<double> ParseFiniteDouble(std::string_view s) {
  auto v = ParseDouble(s);
  if (!v || !std::isfinite(*v)) return std::nullopt;
  return v;
}

std::optional<long long> ParseInt64(std::string_view s) {
  const std::string t = Trim(s);
  if (t.empty()) return std::nullopt;
  errno = 0;
  char* end = nullptr;
  const long long v = std::strtoll(t.c_str(), &end, 10);
  if (end != t.c_str() + t.size() || errno == ERANGE) return std::nullopt;
  return v;
}

}  // namespace underloc::datasets
