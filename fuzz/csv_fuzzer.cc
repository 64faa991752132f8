// Generic CSV (datasets/csv.h): the RFC 4180 reader every CSV dataset file goes through, and the
// number parsers applied to its fields.
#include "fuzz/fuzz_support.h"
#include "underloc/datasets/csv.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace underloc::datasets;
  const std::string_view text = underloc::fuzz::AsText(data, size);
  underloc::fuzz::RefuseCleanly("ParseCsv", [&] {
    const CsvTable t = ParseCsv(text);
    for (const CsvRow& row : t.rows)
      for (int c = 0; c < static_cast<int>(t.header.size()); ++c) {
        const std::string& f = t.Field(row, c);
        (void)ParseFiniteDouble(f);
        (void)ParseDouble(f);
        (void)ParseInt64(f);
      }
    if (!t.header.empty()) (void)t.RequireColumn(t.header.front());
  });
  // rgb.txt / groundtruth.txt lines.
  std::size_t start = 0;
  while (start <= text.size()) {
    std::size_t end = text.find('\n', start);
    if (end == std::string_view::npos) end = text.size();
    for (const std::string& f : SplitWhitespace(text.substr(start, end - start)))
      (void)ParseFiniteDouble(f);
    start = end + 1;
  }
  return 0;
}
