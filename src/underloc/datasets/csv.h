#pragma once
// A small RFC 4180 CSV reader for dataset files: UTF-8 BOM stripped, LF / CRLF / CR line ends,
// quoted fields holding commas, doubled quotes and line breaks. Every row keeps the line number it
// starts on, so readers can name "file:row" in their messages. Header names are trimmed.
#include <cstddef>
#include <filesystem>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace underloc::datasets {

struct CsvRow {
  std::size_t line = 0;  // 1-based line of the file where the row starts (header = line 1)
  std::vector<std::string> fields;
};

struct CsvTable {
  std::filesystem::path path;  // for messages
  std::vector<std::string> header;
  std::vector<CsvRow> rows;  // data rows; empty lines are skipped
  // Index of a column (exact name after trimming), or −1.
  int Column(std::string_view name) const;
  // Index of a column; throws underloc::Error naming the file and the header when absent.
  int RequireColumn(std::string_view name) const;
  // Field of a row, "" when the row is shorter than the header.
  const std::string& Field(const CsvRow& row, int column) const;
  // "<file>:<line>" for messages.
  std::string Where(const CsvRow& row) const;
};

// Parses CSV text. The first non-empty row is the header. Throws underloc::Error naming `path` and
// the line on an unterminated quote or a quote inside an unquoted field.
CsvTable ParseCsv(std::string_view text, const std::filesystem::path& path = "<memory>");
CsvTable ReadCsv(const std::filesystem::path& path);

// Splits one line on spaces, tabs and commas (rgb.txt, TUM groundtruth.txt); empty fields between
// repeated delimiters are dropped.
std::vector<std::string> SplitWhitespace(std::string_view line);

std::string Trim(std::string_view s);

// Parses a finite double ("nan", "", "None", "inf" and trailing garbage → nullopt).
std::optional<double> ParseFiniteDouble(std::string_view s);
// Parses a double that may be NaN ("nan", "NaN" → NaN); garbage → nullopt.
std::optional<double> ParseDouble(std::string_view s);
std::optional<long long> ParseInt64(std::string_view s);

}  // namespace underloc::datasets
