#include "underloc/report/markdown.h"

#include <cmath>
#include <cstdio>

#include "underloc/core/error.h"

namespace underloc::report {

std::string FormatFixed(double v, int decimals) {
  if (!std::isfinite(v)) return "\xE2\x80\x93";  // en dash
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.*f", decimals, v);
  return buf;
}

std::string FormatPercent(double fraction, int decimals) {
  return FormatFixed(fraction * 100.0, decimals);
}

std::string MarkdownTable::ToString() const {
  auto cell = [](const std::string& s) {
    std::string o;
    for (char c : s) {
      if (c == '|') o += '\\';
      o += (c == '\n' ? ' ' : c);
    }
    return o;
  };
  std::string out = "|";
  for (const auto& h : header) out.append(" ").append(cell(h)).append(" |");
  out += "\n|";
  for (std::size_t i = 0; i < header.size(); ++i) {
    out += i >= first_numeric_column ? " ---: |" : " :--- |";
  }
  out += "\n";
  for (std::size_t r = 0; r < rows.size(); ++r) {
    if (rows[r].size() != header.size()) {
      throw Error("markdown table: row " + std::to_string(r) + " has " +
                  std::to_string(rows[r].size()) + " cells, header has " +
                  std::to_string(header.size()));
    }
    out += "|";
    for (const auto& c : rows[r]) out.append(" ").append(cell(c)).append(" |");
    out += "\n";
  }
  return out;
}

}  // namespace underloc::report
