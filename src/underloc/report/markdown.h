#pragma once
// Markdown building blocks for reports: pipe tables and number formatting.
#include <string>
#include <vector>

namespace underloc::report {

struct MarkdownTable {
  std::vector<std::string> header;
  std::vector<std::vector<std::string>> rows;  // each the header's length
  // Columns from this index on are right-aligned (numbers); earlier ones left-aligned.
  std::size_t first_numeric_column = 1;
  // Renders a GitHub-flavoured pipe table; '|' in cells is escaped. Throws underloc::Error when a
  // row's length differs from the header's.
  std::string ToString() const;
};

// 0.3371 → "33.7" (percent, `decimals` places); NaN → "–".
std::string FormatPercent(double fraction, int decimals = 1);
// Fixed-point with `decimals` places; NaN → "–".
std::string FormatFixed(double v, int decimals = 1);

}  // namespace underloc::report
