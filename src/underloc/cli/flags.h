#pragma once
// Flags shared by several subcommands, bound directly to the option structs' fields.
#include <CLI/CLI.hpp>

#include "underloc/pipeline/index.h"
#include "underloc/pipeline/query.h"

namespace underloc::cli {

void AddPreprocessFlags(CLI::App& app, PreprocessOptions& o);
// --normalize, --normalize-altitude, --heading-offset, --upright: navigation-normalised views of
// the images of a dataset (index, bench, demo); a query uses its index's.
void AddViewNormalizeFlags(CLI::App& app, PreprocessOptions& o);
void AddFeatureFlags(CLI::App& app, FeatureOptions& o);
void AddMatcherFlags(CLI::App& app, MatcherOptions& o);
void AddRegistrationFlags(CLI::App& app, RegistrationOptions& o);
// --rerank-keypoints, --rerank-score (query and bench).
void AddRerankFlags(CLI::App& app, QueryOptions& o);
void AddVladFlags(CLI::App& app, VladOptions& o);
// --global NAME and the options of learned global models (--global-model, --global-width, ...).
void AddGlobalFlags(CLI::App& app, GlobalOptions& o);
void AddPcaFlags(CLI::App& app, PcaWhiteningOptions& o);
// How an index searches its global descriptors (index, bench): --search and its build settings.
void AddSearchFlags(CLI::App& app, SearchOptions& o);
// Query-time settings of an approximate search index (query, bench).
void AddSearchQueryFlags(CLI::App& app, IndexOpenOptions& o);
// --keep-full-res-features: the index also stores each database image's full-resolution features
// for the final registration (index, bench).
void AddKeepFullResFlag(CLI::App& app, IndexOptions& o);
// --feature-cache-mb: the bound of an opened index's cache of database features (query).
void AddFeatureCacheFlag(CLI::App& app, IndexOpenOptions& o);

}  // namespace underloc::cli
