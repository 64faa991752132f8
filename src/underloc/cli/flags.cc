#include "underloc/cli/flags.h"

namespace underloc::cli {

void AddPreprocessFlags(CLI::App& app, PreprocessOptions& o) {
  app.add_option("--max-long-side", o.max_long_side, "Working image long side, pixels")
      ->default_val(o.max_long_side);
  app.add_option("--max-short-side", o.max_short_side, "Working image short side, pixels")
      ->default_val(o.max_short_side);
  app.add_option("--resize", o.resize,
                 "Working size: fit (inside max-long-side x max-short-side) | area (that pixel "
                 "area at the image's aspect, Lanczos)")
      ->check(CLI::IsMember({"fit", "area"}))
      ->default_val(o.resize);
  app.add_flag("--clahe,!--no-clahe", o.clahe,
               "Contrast-limited histogram equalisation (underwater); = --contrast clahe");
  app.add_option("--contrast", o.contrast,
                 "Contrast normalisation: none | clahe | auto (CLAHE only on images of low local "
                 "contrast)")
      ->check(CLI::IsMember({"none", "clahe", "auto"}))
      ->default_val(o.contrast);
  app.add_option("--contrast-auto-below", o.contrast_auto_below,
                 "auto: CLAHE when the local contrast is below this, grey levels")
      ->default_val(o.contrast_auto_below);
}

void AddViewNormalizeFlags(CLI::App& app, PreprocessOptions& o) {
  app.add_option("--normalize", o.normalize,
                 "Navigation-normalised views: nav (rotate each image north-up by its heading, "
                 "rescale by altitude) | none | auto (nav when the database images have headings)")
      ->check(CLI::IsMember({"none", "nav", "auto"}))
      ->default_val(o.normalize);
  app.add_option("--normalize-altitude", o.normalize_altitude_m,
                 "Altitude the views are rescaled to, m (0: the database's median; < 0: rotate "
                 "only)")
      ->default_val(o.normalize_altitude_m);
  app.add_option("--heading-offset", o.normalize_heading_offset_deg,
                 "Camera mount yaw: the image's up direction minus the vehicle heading, degrees "
                 "clockwise")
      ->default_val(o.normalize_heading_offset_deg);
  app.add_flag("--upright,!--no-upright", o.normalize_upright,
               "Describe north-up views with upright SIFT (orientation from the heading)")
      ->default_val(o.normalize_upright);
}

void AddRerankFlags(CLI::App& app, QueryOptions& o) {
  app.add_option("--rerank-keypoints", o.rerank_keypoints,
                 "Rerank with the strongest N keypoints, then register the winner with all "
                 "(0: all keypoints for every candidate)")
      ->default_val(o.rerank_keypoints);
  app.add_option("--rerank-score", o.rerank_score,
                 "Rerank by: inliers (homography inliers) | matches (matcher correspondences)")
      ->check(CLI::IsMember({"inliers", "matches"}))
      ->default_val(o.rerank_score);
}

void AddFeatureFlags(CLI::App& app, FeatureOptions& o) {
  app.add_option("--features", o.type, "Local features: rootsift | sift | orb | akaze")
      ->default_val(o.type);
  app.add_option("--max-keypoints", o.max_keypoints, "Strongest keypoints kept per image")
      ->default_val(o.max_keypoints);
  app.add_option("--models", o.model_dir,
                 "Folder with ONNX model files for learned features (see `underloc models`)");
}

void AddMatcherFlags(CLI::App& app, MatcherOptions& o) {
  app.add_option("--matcher", o.type, "Matcher: mnn (mutual nearest neighbour + ratio test)")
      ->default_val(o.type);
  app.add_option("--ratio", o.ratio, "Lowe ratio threshold (1 disables)")->default_val(o.ratio);
  app.add_option("--match-backend", o.backend, "Float descriptors: gemm (exact) | flann")
      ->default_val(o.backend);
  app.add_option("--matcher-models", o.model_dir,
                 "Folder with ONNX model files for learned matchers (default: --models)");
}

void AddRegistrationFlags(CLI::App& app, RegistrationOptions& o) {
  app.add_option("--homography", o.homography.method,
                 "Robust estimator: magsac (MAGSAC++) | ransac")
      ->default_val(o.homography.method);
  app.add_option("--ransac-threshold", o.homography.threshold_px,
                 "Inlier threshold, working-image pixels")
      ->default_val(o.homography.threshold_px);
  app.add_option("--magsac-restarts", o.homography.restarts,
                 "Seeded MAGSAC++ runs; the tightest model (truncated error at threshold/3) wins")
      ->default_val(o.homography.restarts);
  app.add_option("--min-inliers", o.homography.min_inliers, "Fewer inliers -> rejected")
      ->default_val(o.homography.min_inliers);
  app.add_option("--chi", o.max_reprojection_error_px,
                 "Reject pairs whose bidirectional reprojection error exceeds this (working px)")
      ->default_val(o.max_reprojection_error_px);
  app.add_option("--min-inlier-ratio", o.min_inlier_ratio,
                 "Reject pairs whose inliers are a smaller share of the matches")
      ->default_val(o.min_inlier_ratio);
  app.add_option("--reprojection-over", o.reprojection_over,
                 "Reprojection error over: inliers | matches")
      ->default_val(o.reprojection_over);
  app.add_option("--reprojection-average", o.reprojection_average,
                 "Per-direction average of the reprojection error: rmse | mean")
      ->check(CLI::IsMember({"rmse", "mean"}))
      ->default_val(o.reprojection_average);
  app.add_option("--min-matches", o.min_matches,
                 "No homography from fewer matches than this (0 = no gate)")
      ->check(CLI::NonNegativeNumber)
      ->default_val(o.min_matches);
  // The final registration of an accepted pair (RefineOptions).
  RefineOptions& r = o.refine;
  app.add_flag("--full-res,!--no-full-res", r.full_resolution,
               "Re-register the final pair from features at the original resolution");
  app.add_option("--full-res-keypoints", r.full_resolution_keypoints,
                 "Strongest keypoints per image at full resolution")
      ->default_val(r.full_resolution_keypoints);
  app.add_option(
         "--refine", r.photometric,
         "Photometric refinement of the final H: ecc (enhanced correlation coefficient) | none")
      ->check(CLI::IsMember({"ecc", "none"}))
      ->default_val(r.photometric);
  app.add_option("--ecc-levels", r.ecc.levels, "ECC pyramid levels (coarse to fine)")
      ->default_val(r.ecc.levels);
  app.add_option("--ecc-iterations", r.ecc.iterations, "ECC iterations per level, at most")
      ->default_val(r.ecc.iterations);
  app.add_option("--ecc-max-long-side", r.ecc.max_long_side,
                 "ECC's finest level fits this long side, pixels")
      ->default_val(r.ecc.max_long_side);
  app.add_option("--ecc-highpass", r.ecc.highpass_sigma,
                 "ECC on images minus their Gaussian blur of this sigma, px (0: off)")
      ->default_val(r.ecc.highpass_sigma);
  app.add_option("--ecc-local-contrast", r.ecc.contrast_sigma_px,
                 "ECC on high-passed images divided by their local RMS over this sigma, px "
                 "(0: off)")
      ->default_val(r.ecc.contrast_sigma_px);
  app.add_option("--ecc-epsilon", r.ecc.epsilon,
                 "ECC stops when the correlation coefficient gains less than this")
      ->default_val(r.ecc.epsilon);
  app.add_option("--ecc-robust-ratio", r.ecc.robust_ncc_ratio,
                 "The robust pass leaves out pixels whose local NCC is below this x the overlap's")
      ->default_val(r.ecc.robust_ncc_ratio);
  app.add_flag("--ecc-robust,!--no-ecc-robust", r.ecc.robust,
               "ECC again without the pixels whose neighbourhood does not correlate (change)")
      ->default_str(r.ecc.robust ? "true" : "false");
  app.add_option("--refine-max-shift", r.max_corner_shift_px,
                 "Keep the ECC result only if the corners move at most this far (working px)")
      ->default_val(r.max_corner_shift_px);
  app.add_option("--refine-max-error-increase", r.max_error_increase_px,
                 "...and the inliers' reprojection error grows at most this much (working px)")
      ->default_val(r.max_error_increase_px);
  app.add_option("--refine-max-error-ratio", r.max_error_increase_ratio,
                 "...plus this fraction of the inliers' reprojection error before ECC")
      ->default_val(r.max_error_increase_ratio);
  app.add_option("--fallback", r.fallback,
                 "When the registration fails or is weak: asift (affine-covariant SIFT) | none")
      ->check(CLI::IsMember({"asift", "none"}))
      ->default_val(r.fallback);
  app.add_option("--fallback-below-inliers", r.fallback_below_inliers,
                 "Weak: fewer inliers than this (0: only rejected pairs)")
      ->default_val(r.fallback_below_inliers);
  app.add_option("--fallback-keypoints", r.fallback_max_keypoints,
                 "Strongest affine-covariant keypoints per image")
      ->default_val(r.fallback_max_keypoints);
}

void AddVladFlags(CLI::App& app, VladOptions& o) {
  app.add_option("--vlad-clusters", o.num_clusters,
                 "VLAD vocabulary size (k-means on the database)")
      ->default_val(o.num_clusters);
  app.add_option("--vlad-seed", o.seed, "Seed of the vocabulary's k-means")->default_val(o.seed);
}

void AddGlobalFlags(CLI::App& app, GlobalOptions& o) {
  std::string names;
  for (const auto& t : GlobalDescriptorTypes()) names += (names.empty() ? "" : " | ") + t;
  app.add_option("--global", o.type, "Global descriptor: " + names)->default_val(o.type);
  AddVladFlags(app, o.vlad);
  auto& m = o.model;
  app.add_option("--global-model", m.model_path,
                 "ONNX file of a learned global descriptor (default: the one <name>*.onnx in "
                 "--models)");
  app.add_option("--global-width", m.width, "Learned global model: input width, px");
  app.add_option("--global-height", m.height, "Learned global model: input height, px");
  app.add_option("--global-multiple", m.multiple,
                 "Learned global model: input = working size rounded to this multiple");
  app.add_option("--global-mean", m.mean, "Learned global model: 3 per-channel means (x / 255)")
      ->delimiter(',')
      ->expected(3);
  app.add_option("--global-std", m.std, "Learned global model: 3 per-channel std deviations")
      ->delimiter(',')
      ->expected(3);
  app.add_option("--global-channel-order", m.channel_order, "Learned global model: rgb | bgr")
      ->check(CLI::IsMember({"rgb", "bgr"}));
  app.add_option("--global-output", m.output_name, "Learned global model: output to read");
  app.add_option("--global-threads", m.threads,
                 "Learned global model: ONNX Runtime intra-op threads")
      ->default_val(m.threads);
}

void AddSearchFlags(CLI::App& app, SearchOptions& o) {
  app.add_option("--search", o.backend,
                 "Search of the global descriptors: exact | ivfpq | hnsw (FAISS, trained on the "
                 "database and stored in the index as search.faiss)")
      ->capture_default_str();
  app.add_option("--search-pca-dim", o.pca_dim,
                 "ivfpq/hnsw: PCA inside the search index to this many dimensions when the "
                 "descriptor is longer (0 = none)")
      ->capture_default_str();
  app.add_option("--ivf-lists", o.ivf_lists, "ivfpq: inverted lists (0 = 4 sqrt(N))")
      ->capture_default_str();
  app.add_option("--pq-m", o.pq_m, "ivfpq: PQ sub-quantisers (0 = dimension / 8, at most 64)")
      ->capture_default_str();
  app.add_option("--hnsw-m", o.hnsw_m, "hnsw: neighbours per node")->capture_default_str();
  app.add_option("--search-factory", o.factory,
                 "ivfpq/hnsw: a FAISS index_factory string instead of the settings above")
      ->capture_default_str();
}

void AddSearchQueryFlags(CLI::App& app, IndexOpenOptions& o) {
  app.add_option("--nprobe", o.nprobe, "ivfpq index: inverted lists visited (0 = the index's)")
      ->capture_default_str();
  app.add_option("--ef-search", o.ef_search, "hnsw index: search breadth (0 = the index's)")
      ->capture_default_str();
  app.add_option("--search-refine", o.refine,
                 "approximate index: candidates re-scored exactly per result (0 = the index's)")
      ->capture_default_str();
}

void AddFeatureCacheFlag(CLI::App& app, IndexOpenOptions& o) {
  app.add_option_function<int64_t>(
         "--feature-cache-mb",
         [&o](const int64_t& mib) {
           if (mib < 0 || mib > (int64_t{1} << 30))
             throw CLI::ValidationError("--feature-cache-mb", "must be in [0, 2^30] MiB");
           o.feature_cache_bytes = mib << 20;
         },
         "Memory of the database features kept between queries, MiB (0: none)")
      ->default_str(std::to_string(o.feature_cache_bytes >> 20));
}

void AddKeepFullResFlag(CLI::App& app, IndexOptions& o) {
  app.add_flag("--keep-full-res-features", o.keep_full_resolution_features,
               "Also store each database image's full-resolution features (--full-res-keypoints "
               "of them), so the final registration of a query extracts only the query's "
               "(classical extractors)");
}

void AddPcaFlags(CLI::App& app, PcaWhiteningOptions& o) {
  app.add_option("--pca-dim", o.dim,
                 "PCA-whitening of the global descriptors to this many dimensions, learned on "
                 "the database (0: off; must be below the number of database images)")
      ->default_val(o.dim);
  app.add_option("--pca-eps", o.eps,
                 "PCA-whitening regulariser, relative to the mean kept eigenvalue (0: exact)")
      ->default_val(o.eps);
}

}  // namespace underloc::cli
