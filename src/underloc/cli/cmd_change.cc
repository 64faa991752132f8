// requires: underloc_change underloc_pipeline
// `underloc change --query Q --db D --H FILE [--masks ...] --out DIR`: compare one registered pair
// (the query warped into the database image with H) and write change.json, change.csv and images.
#include <spdlog/spdlog.h>

#include <filesystem>
#include <iostream>
#include <memory>
#include <opencv2/imgcodecs.hpp>
#include <optional>

#include "underloc/change/change_map.h"
#include "underloc/change/compare.h"
#include "underloc/change/coralnet.h"
#include "underloc/change/cover.h"
#include "underloc/change/mask_source.h"
#include "underloc/change/regions.h"
#include "underloc/cli/command.h"
#include "underloc/core/error.h"
#include "underloc/core/fs.h"
#include "underloc/geometry/homography.h"
#include "underloc/pipeline/registration.h"
#include "underloc/report/html.h"
#ifdef UNDERLOC_CHANGE_SAM2
#include "underloc/change/sam2_masks.h"
#endif

namespace underloc::cli {
namespace {
namespace fs = std::filesystem;
using namespace underloc::change;

struct ChangeArgs {
  std::string query, db, h_file, out;
  bool register_pair = false;  // estimate H with the classical default instead of --H
  std::string masks_query, masks_db, masks_dir;
  std::string segmenter;                   // "" = files when any mask flag is given, else classical
  std::string sam2_encoder, sam2_decoder;  // ONNX files for --segmenter sam2
  // Text forms of enum options, defaulting to the option structs' defaults.
  std::string mask_kind = MaskKindName(MaskSourceOptions{}.kind);
  std::string classes;
  std::string colour_norm = ColourNormName(ChangeOptions{}.colour_norm);
  std::string detect_threshold = ThresholdMethodName(DetectOptions{}.threshold);
  std::string detect_norm_fit = NormFitName(DetectOptions{}.norm_fit);
  std::string transfer_points;       // CoralNet annotations to carry to the other image
  std::string transfer_from = "db";  // whose annotations they are: db | query
  bool transfer_integer = false;
  bool track = false;                             // region tracking outputs
  std::vector<std::string> later_query, later_h;  // further visits registered to --db
  std::vector<double> map_pose;  // easting, northing, heading of the database image
  std::string crs;
  int cover_points = 0;  // point-count cover with N points per image (0 = off)
  std::string cover_sampling = CoverSamplingName(CoverPointOptions{}.sampling);
  bool json = false;
  ChangeOptions change;
  ClassicalOptions classical;
  TrackOptions tracking;
};

std::string Stem(const std::string& path) { return fs::path(path).stem().string(); }

cv::Mat LoadBgr(const std::string& path) {
  cv::Mat img = cv::imread(path, cv::IMREAD_COLOR);
  if (img.empty()) throw Error("cannot read image: " + path);
  return img;
}

int Run(ChangeArgs a) {
  a.change.colour_norm = ParseColourNorm(a.colour_norm);
  a.change.detect.threshold = ParseThresholdMethod(a.detect_threshold);
  a.change.detect.norm_fit = ParseNormFit(a.detect_norm_fit);
  a.change.Check();
  const bool any_mask_flag = !a.masks_query.empty() || !a.masks_db.empty() || !a.masks_dir.empty();
  std::string segmenter =
      a.segmenter.empty() ? (any_mask_flag ? "files" : "classical") : a.segmenter;
  if (segmenter == "classical" && any_mask_flag) {
    throw OptionError(
        "--segmenter classical makes its own masks; drop --masks/--masks-query/--masks-db");
  }
  if (segmenter == "files") {
    if (a.masks_dir.empty() && (a.masks_query.empty() || a.masks_db.empty())) {
      throw OptionError("--segmenter files needs --masks DIR or both --masks-query and --masks-db");
    }
  } else if (segmenter == "sam2") {
#ifndef UNDERLOC_CHANGE_SAM2
    throw OptionError(
        "--segmenter sam2 needs a build with ONNX Runtime (scripts/setup-onnxruntime.sh)");
#endif
    if (a.sam2_encoder.empty() || a.sam2_decoder.empty())
      throw OptionError("--segmenter sam2 needs --sam2-encoder FILE and --sam2-decoder FILE");
  } else if (segmenter != "classical") {
    throw OptionError("--segmenter '" + segmenter + "' unknown; allowed: classical, files, sam2");
  }
  if (a.later_query.size() != a.later_h.size())
    throw OptionError("--later-query and --later-H come in pairs (" +
                      std::to_string(a.later_query.size()) + " vs " +
                      std::to_string(a.later_h.size()) + ")");
  if (!a.later_query.empty() && !a.track)
    throw OptionError("--later-query is for region tracking over visits: add --track");
  if (!a.map_pose.empty()) {
    if (a.map_pose.size() != 3) throw OptionError("--map-pose takes EASTING,NORTHING,HEADING_DEG");
    if (!(a.change.scale_m_per_px > 0))
      throw OptionError("--map-pose needs --scale-m-per-px (the outlines are drawn in metres)");
  }
  a.tracking.gsd_m_per_px = a.change.scale_m_per_px;
  if (a.track) a.tracking.Check();
  CoverPointOptions cover_opts;
  if (a.cover_points > 0) {
    cover_opts.points = a.cover_points;
    cover_opts.sampling = ParseCoverSampling(a.cover_sampling);
    cover_opts.Check();
  }
  const cv::Mat query = LoadBgr(a.query), db = LoadBgr(a.db);
  cv::Matx33d H;
  if (a.register_pair) {
    // The pipeline's classical default (RootSIFT, mutual NN + ratio, MAGSAC++, chi gate).
    const PreprocessOptions pre;
    auto ex = CreateFeatureExtractor(FeatureOptions{});
    const MatcherOptions mo;
    const RegistrationOptions ro;
    const auto reg =
        RegisterFeatures(ex->Extract(Preprocess(LoadImageBgr(a.query), pre)),
                         ex->Extract(Preprocess(LoadImageBgr(a.db), pre)), *CreateMatcher(mo), ro);
    if (!reg.accepted)
      throw Error("--register: the pair " + a.query + " -> " + a.db + " was not registered (" +
                  reg.reason + ")");
    H = reg.H;
  } else {
    if (a.h_file.empty()) throw Error("give --H FILE or --register");
    H = ReadHomographyFile(a.h_file);
  }

  MaskSourceOptions so;
  so.name = segmenter;
  so.mask_dir = a.masks_dir;
  so.kind = ParseMaskKind(a.mask_kind);
  so.class_table = a.classes;
  so.classical = a.classical;
#ifdef UNDERLOC_CHANGE_SAM2
  if (segmenter == "sam2") {
    const Sam2Models sam = LoadSam2(a.sam2_encoder, a.sam2_decoder);
    so.sam2_encoder = sam.encoder;
    so.sam2_decoder = sam.decoder;
  }
#endif
  std::unique_ptr<MaskSource> source = MaskSource::Create(so);
  if (auto* files = dynamic_cast<FilesMaskSource*>(source.get())) {
    if (!a.masks_query.empty()) files->SetExplicit(a.query, a.masks_query);
    if (!a.masks_db.empty()) files->SetExplicit(a.db, a.masks_db);
  }
  MaskPair masks{source->Masks(query, a.query), source->Masks(db, a.db)};
  masks.query.source = source->Name();
  masks.db.source = source->Name();

  const ChangeResult r = CompareRegisteredPair(query, db, H, masks, a.change);
  nlohmann::json j = WriteChangeArtefacts(a.out, db, r, a.change);
  j["query"] = a.query;
  j["db"] = a.db;
  j["H_file"] = a.register_pair ? "(estimated: --register)" : a.h_file;
  j["convention"] =
      "H maps a query pixel (x, y, 1) to the database image; pixel centres at integer coordinates; "
      "all maps are in database-image pixels";
  if (r.has_classes) {
    // Percent cover of every class in both visits over the overlap only, and its change.
    nlohmann::json cover = nlohmann::json::array();
    for (const auto& c :
         CoverChangeInOverlap(r.db_labels, r.query_labels_warped, r.overlap, r.classes))
      cover.push_back({{"id", c.id},
                       {"name", c.name},
                       {"db_fraction", c.db_fraction},
                       {"query_fraction", c.query_fraction},
                       {"change", c.change}});
    j["cover_in_overlap"] = cover;
    if (a.cover_points > 0) {
      // CoralNet / CPCe point count over the overlap: the same points in both visits.
      const auto pts = SampleCoverPoints(r.db_labels.size(), r.overlap, cover_opts);
      j["cover_points"] = {
          {"options", cover_opts.ToJson()},
          {"db", CoverFromPoints(r.db_labels, pts, r.classes).ToJson()},
          {"query", CoverFromPoints(r.query_labels_warped, pts, r.classes).ToJson()}};
    }
  } else if (a.cover_points > 0 || a.track) {
    throw Error("--cover-points and --track need class label maps on both sides (" +
                masks.query.source + " gave none)");
  }
  std::optional<TrackResult> tracked;
  if (a.track) {
    // Later visits of the same place, each registered to the database image with its own H.
    std::vector<ChangeResult> visits = {r};
    std::vector<std::string> names = {Stem(a.db), Stem(a.query)};
    for (std::size_t k = 0; k < a.later_query.size(); ++k) {
      const cv::Mat later = LoadBgr(a.later_query[k]);
      MaskPair lm{source->Masks(later, a.later_query[k]), masks.db};
      lm.query.source = source->Name();
      visits.push_back(
          CompareRegisteredPair(later, db, ReadHomographyFile(a.later_h[k]), lm, a.change));
      names.push_back(Stem(a.later_query[k]));
    }
    tracked = TrackRegisteredVisits(visits, a.tracking);
    const TrackResult& t = *tracked;
    const fs::path out(a.out);
    WriteFileAtomic(out / "regions.csv", RegionsCsv(t, r.classes, names));
    WriteFileAtomic(out / "transitions.csv", TransitionsCsv(t, r.classes, names));
    j["tracking"] = {{"options", a.tracking.ToJson()}, {"visits", names},
                     {"regions_file", "regions.csv"},  {"transitions_file", "transitions.csv"},
                     {"tracks", t.num_tracks},         {"labels", t.Counts()}};
    if (!a.map_pose.empty()) {
      const cv::Matx33d px_to_map = NadirPixelToMap(db.size(), a.map_pose[0], a.map_pose[1],
                                                    a.map_pose[2], a.change.scale_m_per_px);
      WriteJsonAtomic(out / "regions.geojson",
                      RegionsGeoJson(t, r.classes, px_to_map, a.crs, names));
      j["tracking"]["geojson_file"] = "regions.geojson";
    }
  }
  if (!a.transfer_points.empty()) {
    // CoralNet points carried from one image into the other and marked inside / outside the
    // overlap / on the default detector's change. From the database image they go through H^-1;
    // from the query image through H (TransferPoints with the roles swapped: H^-1 maps the
    // database image to the query, and the change mask is warped into the query's pixels).
    if (a.transfer_from != "db" && a.transfer_from != "query")
      throw OptionError("--transfer-from '" + a.transfer_from + "' unknown; allowed: db, query");
    const bool from_db = a.transfer_from == "db";
    const CoralNetAnnotations ann = ReadCoralNetCsv(a.transfer_points);
    PointTransferOptions po;
    po.write.integer_pixels = a.transfer_integer;
    const std::string qname = fs::path(a.query).filename().string();
    const std::string dname = fs::path(a.db).filename().string();
    const PointTransferResult t =
        from_db
            ? TransferPoints(ann, dname, qname, H, query.size(), db.size(), r.detected.changed, po)
            : TransferPoints(ann, qname, dname, H.inv(), db.size(), query.size(),
                             WarpNearest(r.detected.changed, H.inv(), query.size()), po);
    const fs::path csv = fs::path(a.out) / "annotations_transferred.csv";
    WriteCoralNetCsv(csv, t.transferred, po.write, TransferExtraColumns(), t.extra);
    for (const auto& p : t.problems) std::cerr << "warning: " << p << "\n";
    j["transfer"] = {{"annotations", a.transfer_points},
                     {"from", a.transfer_from},
                     {"file", csv.filename().string()},
                     {"points", t.points.size()},
                     {"inside", t.inside},
                     {"outside", t.outside},
                     {"changed", t.changed},
                     {"skipped", t.problems.size()},
                     {"problems", t.problems}};
  }
  {
    // One self-contained page of the pair (and its region labels when tracked).
    report::HtmlReport html("UnderLoc change: " + fs::path(a.query).filename().string() + " -> " +
                            fs::path(a.db).filename().string());
    report::HtmlPair hp = HtmlPairOf(
        fs::path(a.query).filename().string() + " -> " + fs::path(a.db).filename().string(), query,
        db, r, tracked ? &*tracked : nullptr);
    if (j.contains("transfer"))
      hp.facts.push_back({"CoralNet points (inside / outside / changed)",
                          j["transfer"]["inside"].dump() + " / " + j["transfer"]["outside"].dump() +
                              " / " + j["transfer"]["changed"].dump()});
    html.Pair(hp);
    if (tracked) {
      html.Heading("Region transitions");
      std::vector<std::vector<std::string>> rows;
      for (const auto& t : tracked->transitions)
        rows.push_back({j["tracking"]["visits"][t.from_visit].get<std::string>() + " → " +
                            j["tracking"]["visits"][t.to_visit].get<std::string>(),
                        RegionLabelName(t.label), std::to_string(t.track),
                        std::to_string(t.area_before_px), std::to_string(t.area_after_px)});
      html.Table({"visits", "label", "track", "area before (px)", "area after (px)"}, rows);
    }
    html.Write(fs::path(a.out) / "report.html");
  }
  WriteJsonAtomic(fs::path(a.out) / "change.json", j);
  WriteFileAtomic(fs::path(a.out) / "change.csv",
                  ChangeCsvHeader() + ChangeCsvRow(a.query, a.db, r));
  if (a.json) {
    std::cout << j.dump(2) << "\n";
  } else {
    std::cout << "IoU " << r.iou.iou << (r.iou.both_empty ? " (both masks empty)" : "")
              << ", overlap IoU " << r.overlap_iou.iou << ", SSIM " << r.ssim.mean << ", changed "
              << r.changed_px << " px";
    if (r.changed_area_m2) std::cout << " (" << *r.changed_area_m2 << " m2)";
    std::cout << ", detected change " << r.detected.changed_px << " px in " << r.detected.regions
              << " regions";
    if (j.contains("transfer"))
      std::cout << ", points " << j["transfer"]["inside"] << " inside / "
                << j["transfer"]["outside"] << " outside / " << j["transfer"]["changed"]
                << " changed (" << j["transfer"]["skipped"] << " skipped)";
    std::cout << ", overlap " << 100.0 * r.overlap_fraction << "% of the database image\n";
  }
  spdlog::debug("change: wrote {}", a.out);
  return 0;
}

CommandRegistrar reg(
    "change", "Compare a registered pair: warp the query's masks into the database image with H",
    [](CLI::App& app) {
      auto a = std::make_shared<ChangeArgs>();
      app.add_option("--query", a->query, "Query image")->required()->check(CLI::ExistingFile);
      app.add_option("--db", a->db, "Database image")->required()->check(CLI::ExistingFile);
      app.add_option("--H", a->h_file,
                     "Homography file mapping query pixels to the database image: JSON "
                     "{\"H\": [9 numbers row-major]} or plain text 3x3")
          ->check(CLI::ExistingFile);
      app.add_flag("--register", a->register_pair,
                   "Estimate H with the classical default (RootSIFT + MAGSAC++) instead of --H");
      app.add_option("--out", a->out, "Output folder")->required();
      app.add_option("--masks-query", a->masks_query, "Mask file of the query image")
          ->check(CLI::ExistingFile);
      app.add_option("--masks-db", a->masks_db, "Mask file of the database image")
          ->check(CLI::ExistingFile);
      app.add_option("--masks", a->masks_dir, "Folder of masks named by image file stem")
          ->check(CLI::ExistingDirectory);
      app.add_option(
          "--segmenter", a->segmenter,
          "Mask source: classical (SLIC, no model), files or sam2 (default: files when mask "
          "flags are given, else classical)");
      app.add_option("--sam2-encoder", a->sam2_encoder,
                     "SAM2 image encoder ONNX (samexporter split) for --segmenter sam2");
      app.add_option("--sam2-decoder", a->sam2_decoder,
                     "SAM2 prompt decoder ONNX for --segmenter sam2 (automatic mask generator)");
      app.add_option("--mask-kind", a->mask_kind, "What mask files hold: binary|instance|labels")
          ->capture_default_str();
      app.add_option("--classes", a->classes, "Class table (CSV id,name,r,g,b or YAML) for labels")
          ->check(CLI::ExistingFile);
      app.add_option("--scale-m-per-px", a->change.scale_m_per_px,
                     "Database-image ground sampling in m/px (areas in m2); 0 = unknown")
          ->capture_default_str();
      app.add_option("--colour-norm", a->colour_norm, "Colour normalisation: mean_std|none")
          ->capture_default_str();
      app.add_option("--ssim-change-thresh", a->change.ssim_change_thresh,
                     "Local SSIM below this marks a pixel changed")
          ->capture_default_str();
      app.add_option("--classical-region-px", a->classical.region_size_px,
                     "Classical segmenter: SLIC superpixel size")
          ->capture_default_str();
      app.add_option("--classical-thresh", a->classical.distance_thresh,
                     "Classical segmenter: robust distance to the background for structure")
          ->capture_default_str();
      app.add_option("--classical-flatten", a->classical.flatten_sigma_frac,
                     "Classical segmenter: illumination flattening sigma as a fraction of the long "
                     "image side (0 = off)")
          ->capture_default_str();
      app.add_option("--detect-threshold", a->detect_threshold,
                     "Default change detector's threshold: noise (robust z-score) | otsu")
          ->capture_default_str();
      app.add_option("--detect-norm-fit", a->detect_norm_fit,
                     "Default change detector's radiometric fit: auto (the lower-contrast image "
                     "regressed on the other) | database_on_query | query_on_database")
          ->capture_default_str();
      app.add_option("--detect-z-high", a->change.detect.z_high,
                     "Default change detector: seed threshold, robust sigmas of unchanged pixels")
          ->capture_default_str();
      app.add_option("--detect-z-low", a->change.detect.z_low,
                     "Default change detector: region-growing threshold, robust sigmas")
          ->capture_default_str();
      app.add_option("--detect-refit-passes", a->change.detect.refit_passes,
                     "Default change detector: passes refitted without the change found before "
                     "(0 = one pass)")
          ->capture_default_str();
      app.add_option("--detect-local-max-correction", a->change.detect.local_max_correction,
                     "Default change detector: largest local lighting correction, grey levels "
                     "(0 = unbounded)")
          ->capture_default_str();
      app.add_option("--min-region-px", a->change.detect.min_region_px,
                     "Default change detector: smallest changed region kept, pixels")
          ->capture_default_str();
      app.add_option("--min-region-m2", a->change.detect.min_region_m2,
                     "Default change detector: smallest changed region kept, m2 (used with "
                     "--scale-m-per-px)")
          ->capture_default_str();
      app.add_option("--transfer-points", a->transfer_points,
                     "CoralNet annotation CSV (Name, Row, Column, Label): carry the database "
                     "image's points into the query image (OUT/annotations_transferred.csv)")
          ->check(CLI::ExistingFile);
      app.add_option("--transfer-from", a->transfer_from,
                     "Whose points --transfer-points holds: db (carried into the query image) or "
                     "query (carried into the database image)")
          ->capture_default_str();
      app.add_flag("--transfer-integer", a->transfer_integer,
                   "Write transferred Row/Column rounded to integers (CoralNet upload) instead of "
                   "3 decimals");
      app.add_flag("--track", a->track,
                   "Region tracking (TagLab's model): OUT/regions.csv and OUT/transitions.csv "
                   "with born/dead/grow/shrink/same/split/fuse per region (needs class labels)");
      app.add_option("--later-query", a->later_query,
                     "A later visit's image of the same place (repeatable, in visit order; with "
                     "--later-H each), tracked with --track")
          ->check(CLI::ExistingFile);
      app.add_option("--later-H", a->later_h,
                     "Homography of the matching --later-query into the database image")
          ->check(CLI::ExistingFile);
      app.add_option("--track-min-overlap", a->tracking.min_overlap,
                     "Regions match when they share this fraction of the smaller one's area")
          ->capture_default_str();
      app.add_option("--track-same-ratio", a->tracking.same_ratio,
                     "Area ratios within [1/r, r] are 'same', outside grow/shrink")
          ->capture_default_str();
      app.add_option("--track-min-px", a->tracking.min_region_px, "Smallest region tracked, pixels")
          ->capture_default_str();
      app.add_option("--map-pose", a->map_pose,
                     "EASTING,NORTHING,HEADING_DEG of the database image's centre (nadir camera): "
                     "writes OUT/regions.geojson in those map coordinates (with --scale-m-per-px)")
          ->delimiter(',');
      app.add_option("--crs", a->crs, "Name of the --map-pose coordinates, e.g. EPSG:32652");
      app.add_option("--cover-points", a->cover_points,
                     "Percent cover by point count over the overlap with N points (CoralNet / "
                     "CPCe), with confidence intervals, in change.json (0 = off)")
          ->capture_default_str();
      app.add_option("--cover-sampling", a->cover_sampling,
                     "Point layout of --cover-points: stratified | random | grid")
          ->capture_default_str();
      app.add_flag("--json", a->json, "Print change.json to stdout");
      return [a]() { return Run(*a); };
    });

}  // namespace
}  // namespace underloc::cli
