#pragma once
// Change measures for every accepted best match of a query run (`underloc query --change`).
#include <filesystem>

#include "underloc/change/compare.h"
#include "underloc/change/mask_source.h"
#include "underloc/pipeline/query.h"

namespace underloc::workflows {

struct QueryChangeOptions {
  change::MaskSourceOptions masks;  // classical (default) or files
  change::ChangeOptions compare;
  int draw_pairs = 10;  // change-map images for the first N pairs (OUT/change/<n>/)
  bool quiet = false;
};

// Writes OUT/change.csv (one row per accepted best match: query, db, IoU, overlap IoU, SSIM,
// changed area) and the change maps. A pair whose images or masks fail is reported in the returned
// list and skipped. Returns the number of pairs compared.
int WriteChangeForQueryRun(const Index& index, const QueryRun& run,
                           const std::filesystem::path& out, const QueryChangeOptions& options,
                           std::vector<std::string>* errors);

}  // namespace underloc::workflows
