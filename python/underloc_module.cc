// The Python module `underloc` (pybind11) over libunderloc.so: pairwise registration, building and
// opening an index, and relocalising query images, on numpy images (uint8, H x W x 3, BGR as
// cv2 reads them). Keyword options carry the CLI flags' names with '_' for '-' (max_keypoints for
// --max-keypoints); they fill the options structs through their JSON form (ToJson / FromJson), so
// values are checked by the library with its own messages. C++ underloc::Error becomes
// underloc.Error (a RuntimeError; underloc.OptionError for bad option values, also a ValueError);
// malformed arrays raise ValueError. The GIL is released while the library computes.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>
#include <pybind11/stl/filesystem.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <limits>
#include <memory>
#include <optional>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

#include "underloc/change/compare.h"
#include "underloc/change/detect.h"
#include "underloc/change/regions.h"
#include "underloc/core/fs.h"
#include "underloc/datasets/open_dataset.h"
#include "underloc/datasets/squidle.h"
#include "underloc/datasets/vslamlab.h"
#include "underloc/underloc.h"
#include "underloc/workflows/bench.h"
#include "underloc/workflows/plan.h"

namespace py = pybind11;
namespace fs = std::filesystem;

namespace {

// ---- images ------------------------------------------------------------------------------------

// A view of a uint8 H x W x 3 array as an 8-bit BGR cv::Mat; `keep` holds the (C-contiguous)
// array the view points into, a copy when the input was not contiguous.
cv::Mat ImageFromArray(const py::array& array, const char* name, py::object& keep) {
  if (array.dtype().kind() != 'u' || array.itemsize() != 1)
    throw py::value_error(std::string(name) + ": expected a uint8 array (BGR image), got dtype " +
                          py::str(array.dtype()).cast<std::string>());
  if (array.ndim() != 3 || array.shape(2) != 3)
    throw py::value_error(std::string(name) +
                          ": expected an H x W x 3 array (BGR image), got shape " +
                          py::str(py::getattr(array, "shape")).cast<std::string>());
  auto contiguous = py::array_t<uint8_t, py::array::c_style>::ensure(array);
  if (!contiguous) throw py::error_already_set();
  keep = contiguous;
  return cv::Mat(static_cast<int>(contiguous.shape(0)), static_cast<int>(contiguous.shape(1)),
                 CV_8UC3, const_cast<uint8_t*>(contiguous.data()));
}

py::array_t<double> MatxToArray(const cv::Matx33d& m) {
  py::array_t<double> a({3, 3});
  auto v = a.mutable_unchecked<2>();
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) v(r, c) = m(r, c);
  return a;
}

// ---- options -----------------------------------------------------------------------------------

// Where a keyword option goes in an options struct's JSON form.
struct OptionKey {
  const char* kwarg;
  const char* pointer;  // JSON pointer into the struct's ToJson()
  bool path = false;    // a file or folder: made absolute (the library stores paths as given)
};

const std::vector<OptionKey> kPreprocessKeys = {
    {"max_long_side", "/preprocess/max_long_side"},
    {"max_short_side", "/preprocess/max_short_side"},
    {"clahe", "/preprocess/clahe"},
    {"contrast", "/preprocess/contrast"},
    {"contrast_auto_below", "/preprocess/contrast_auto_below"},
    {"normalize", "/preprocess/normalize"},
    {"normalize_altitude", "/preprocess/normalize_altitude_m"},
    {"heading_offset", "/preprocess/normalize_heading_offset_deg"},
    {"upright", "/preprocess/normalize_upright"},
};
const std::vector<OptionKey> kFeatureKeys = {
    {"features", "/features/type"},
    {"max_keypoints", "/features/max_keypoints"},
    {"models", "/features/model_dir", true},
};
const std::vector<OptionKey> kMatcherKeys = {
    {"matcher", "/matcher/type"},
    {"ratio", "/matcher/ratio"},
    {"match_backend", "/matcher/backend"},
    {"matcher_models", "/matcher/model_dir", true},
};
const std::vector<OptionKey> kRegistrationKeys = {
    {"homography", "/registration/homography/method"},
    {"ransac_threshold", "/registration/homography/threshold_px"},
    {"magsac_restarts", "/registration/homography/restarts"},
    {"min_inliers", "/registration/homography/min_inliers"},
    {"chi", "/registration/max_reprojection_error_px"},
    {"min_inlier_ratio", "/registration/min_inlier_ratio"},
    {"reprojection_over", "/registration/reprojection_over"},
    {"full_res", "/registration/refine/full_resolution"},
    {"full_res_keypoints", "/registration/refine/full_resolution_keypoints"},
    {"refine", "/registration/refine/photometric"},
    {"ecc_levels", "/registration/refine/ecc_levels"},
    {"ecc_iterations", "/registration/refine/ecc_iterations"},
    {"ecc_max_long_side", "/registration/refine/ecc_max_long_side"},
    {"ecc_highpass", "/registration/refine/ecc_highpass_sigma"},
    {"ecc_local_contrast", "/registration/refine/ecc_contrast_sigma_px"},
    {"ecc_epsilon", "/registration/refine/ecc_epsilon"},
    {"ecc_robust", "/registration/refine/ecc_robust"},
    {"ecc_robust_ratio", "/registration/refine/ecc_robust_ncc_ratio"},
    {"refine_max_shift", "/registration/refine/max_corner_shift_px"},
    {"refine_max_error_increase", "/registration/refine/max_error_increase_px"},
    {"refine_max_error_ratio", "/registration/refine/max_error_increase_ratio"},
    {"fallback", "/registration/refine/fallback"},
    {"fallback_below_inliers", "/registration/refine/fallback_below_inliers"},
    {"fallback_keypoints", "/registration/refine/fallback_max_keypoints"},
};
const std::vector<OptionKey> kGlobalKeys = {
    {"global", "/global/type"},
    {"global_", "/global/type"},
    {"global_descriptor", "/global/type"},
    {"vlad_clusters", "/global/vlad/num_clusters"},
    {"vlad_seed", "/global/vlad/seed"},
    {"global_model", "/global/model/model_path", true},
    {"global_width", "/global/model/width"},
    {"global_height", "/global/model/height"},
    {"global_multiple", "/global/model/multiple"},
    {"global_mean", "/global/model/mean"},
    {"global_std", "/global/model/std"},
    {"global_channel_order", "/global/model/channel_order"},
    {"global_output", "/global/model/output_name"},
    {"global_threads", "/global/model/threads"},
    {"pca_dim", "/pca/dim"},
    {"pca_eps", "/pca/eps"},
};
// What an index stores besides the working features (IndexOptions).
const std::vector<OptionKey> kIndexStorageKeys = {
    {"keep_full_res_features", "/keep_full_resolution_features"},
    {"full_res_keypoints", "/full_resolution_keypoints"},
};
const std::vector<OptionKey> kThreadsKey = {{"threads", "/threads"}};
const std::vector<OptionKey> kQueryKeys = {
    {"top_k", "/top_k"},     {"retrieve_k", "/retrieve_k"},
    {"rerank", "/rerank"},   {"rerank_keypoints", "/rerank_keypoints"},
    {"threads", "/threads"}, {"parallel", "/parallel"},
    {"strict", "/strict"},   {"heading_search", "/heading_search"},
};

std::vector<OptionKey> Concat(std::initializer_list<const std::vector<OptionKey>*> parts) {
  std::vector<OptionKey> all;
  for (const auto* p : parts) all.insert(all.end(), p->begin(), p->end());
  return all;
}

// A Python option value as JSON: bool, int, float, str, os.PathLike, or a list/tuple of those.
nlohmann::json ValueToJson(const py::handle& v, const std::string& name) {
  if (py::isinstance<py::bool_>(v)) return v.cast<bool>();
  if (py::isinstance<py::str>(v)) return v.cast<std::string>();
  if (py::hasattr(v, "__fspath__"))
    return py::module_::import("os").attr("fspath")(v).cast<std::string>();
  if (PyIndex_Check(v.ptr())) return v.cast<long long>();  // int, numpy integers
  if (PyFloat_Check(v.ptr()) || py::hasattr(v, "__float__")) return v.cast<double>();
  if (py::isinstance<py::list>(v) || py::isinstance<py::tuple>(v)) {
    nlohmann::json a = nlohmann::json::array();
    for (const auto& item : v) a.push_back(ValueToJson(item, name));
    return a;
  }
  throw py::type_error("option '" + name + "': unsupported value of type " +
                       py::str(py::type::of(v).attr("__name__")).cast<std::string>());
}

std::string KnownNames(const std::vector<OptionKey>& keys, const std::vector<std::string>& extra) {
  std::string s;
  for (const auto& k : keys) s += (s.empty() ? "" : ", ") + std::string(k.kwarg);
  for (const auto& e : extra) s += ", " + e;
  return s;
}

// Writes the keyword options named in `keys` into `j`; returns the ones left over (those the
// caller handles itself, e.g. threads of an index), or throws TypeError for unknown names.
py::dict ApplyOptions(const char* function, const py::kwargs& kwargs,
                      const std::vector<OptionKey>& keys, const std::vector<std::string>& extra,
                      nlohmann::json& j) {
  py::dict rest;
  std::string unknown;
  for (const auto& [k, v] : kwargs) {
    const std::string name = k.cast<std::string>();
    const OptionKey* key = nullptr;
    for (const auto& candidate : keys)
      if (name == candidate.kwarg) key = &candidate;
    if (key) {
      nlohmann::json value = ValueToJson(v, name);
      if (key->path && value.is_string() && !value.get<std::string>().empty())
        value = fs::absolute(value.get<std::string>()).string();
      j[nlohmann::json::json_pointer(key->pointer)] = std::move(value);
    } else if (std::find(extra.begin(), extra.end(), name) != extra.end()) {
      rest[k] = v;
    } else {
      unknown += (unknown.empty() ? "" : ", ") + name;
    }
  }
  if (!unknown.empty())
    throw py::type_error(std::string(function) + "() got unexpected keyword argument(s): " +
                         unknown + " (known: " + KnownNames(keys, extra) + ")");
  return rest;
}

// A keyword option the JSON form does not carry (threads / strict / quiet of some structs).
template <typename T>
T Cast(const py::dict& options, const char* name) {
  try {
    return options[name].cast<T>();
  } catch (const py::cast_error&) {
    throw py::type_error(std::string("option '") + name + "': expected " +
                         (std::is_same_v<T, bool> ? "a bool" : "an int") + ", got " +
                         py::str(py::type::of(options[name]).attr("__name__")).cast<std::string>());
  }
}

underloc::RegisterOptions RegisterOptionsFrom(const py::kwargs& kwargs) {
  static const auto keys =
      Concat({&kPreprocessKeys, &kFeatureKeys, &kMatcherKeys, &kRegistrationKeys, &kThreadsKey});
  const underloc::RegisterOptions defaults;
  nlohmann::json j = defaults.ToJson();
  ApplyOptions("register", kwargs, keys, {}, j);
  return underloc::RegisterOptions::FromJson(j);
}

// The images of a folder (key = file name) or of a VSLAM-LAB sequence (key = its rgb.csv path,
// with the navigation of nav.csv / groundtruth.csv).
std::vector<underloc::ImageItem> ItemsOf(const fs::path& dir) {
  if (underloc::datasets::IsVslamLabSequence(dir))
    return underloc::workflows::SequenceItems(underloc::datasets::OpenDataset(dir));
  return underloc::ImageItemsFromFolder(dir);
}

underloc::IndexOptions IndexOptionsFrom(const py::kwargs& kwargs) {
  static const auto keys =
      Concat({&kPreprocessKeys, &kFeatureKeys, &kGlobalKeys, &kIndexStorageKeys});
  const underloc::IndexOptions defaults;
  nlohmann::json j = defaults.ToJson();
  const py::dict rest =
      ApplyOptions("Index.build", kwargs, keys, {"threads", "strict", "quiet"}, j);
  underloc::IndexOptions o = underloc::IndexOptions::FromJson(j);
  // As `underloc index`: a learned global model is looked for in the features' model folder.
  if (o.global.model.model_dir.empty()) o.global.model.model_dir = o.features.model_dir;
  if (rest.contains("threads")) o.threads = Cast<int>(rest, "threads");
  if (rest.contains("strict")) o.strict = Cast<bool>(rest, "strict");
  if (rest.contains("quiet")) o.quiet = Cast<bool>(rest, "quiet");
  o.Check();
  return o;
}

underloc::QueryOptions QueryOptionsFrom(const py::kwargs& kwargs) {
  static const auto keys = Concat({&kQueryKeys, &kMatcherKeys, &kRegistrationKeys});
  const underloc::QueryOptions defaults;
  nlohmann::json j = defaults.ToJson();
  const py::dict rest = ApplyOptions("Relocalizer", kwargs, keys, {"quiet"}, j);
  underloc::QueryOptions o = underloc::QueryOptions::FromJson(j);
  if (rest.contains("quiet")) o.quiet = Cast<bool>(rest, "quiet");
  o.Check();
  return o;
}

py::object JsonToPython(const nlohmann::json& j) {
  return py::module_::import("json").attr("loads")(j.dump());
}

// ---- results -----------------------------------------------------------------------------------

double ErrorOrNan(const underloc::RegistrationResult& r) {
  return r.has_homography && r.error.count > 0 ? r.error.bidirectional_px
                                               : std::numeric_limits<double>::quiet_NaN();
}

// One database candidate of a query, with the database image's key.
struct Candidate {
  std::string db;
  int db_index = -1;
  int rank = 0;
  float global_score = 0;
  underloc::RegistrationResult registration;
  bool final_pass = false;
  bool verified = true;
};

struct QueryResult {
  std::string query;
  bool ok = false;
  std::string error;
  std::vector<Candidate> candidates;
  int best_index = -1;
  std::vector<std::string> warnings;
  underloc::StageTimes times;
};

struct Index {
  underloc::Index index;
  std::optional<nlohmann::json> build_summary;  // set by Index.build
};

struct Relocalizer {
  const Index* index = nullptr;  // kept alive by py::keep_alive
  std::unique_ptr<underloc::Relocalizer> relocalizer;
};

QueryResult Convert(const underloc::QueryResult& r, const underloc::Index& index) {
  QueryResult out;
  out.query = r.query.key;
  out.ok = r.ok;
  out.error = r.error;
  out.best_index = r.best;
  out.warnings = r.warnings;
  out.times = r.times;
  for (const auto& c : r.candidates) {
    Candidate k;
    k.db = c.db >= 0 && c.db < index.size() ? index.key(c.db) : std::string();
    k.db_index = c.db;
    k.rank = c.rank;
    k.global_score = c.global_score;
    k.registration = c.registration;
    k.final_pass = c.final_pass;
    k.verified = c.verified;
    out.candidates.push_back(std::move(k));
  }
  return out;
}

// A JSON file as Python objects (dicts, lists, numbers) through the json module.
py::object JsonFileToPython(const fs::path& path) {
  const std::string text = underloc::ReadFileToString(path);
  return py::module_::import("json").attr("loads")(text);
}

}  // namespace

PYBIND11_MODULE(underloc, m) {
  m.doc() =
      "UnderLoc: underwater image relocalisation and registration.\n\n"
      "Images are numpy uint8 arrays of shape (H, W, 3) in BGR order (as cv2.imread gives them).\n"
      "H maps a pixel (x, y, 1) of the first image (the query) to the second (the database\n"
      "image), original pixels, pixel centres at integer coordinates.";
  m.attr("__version__") = underloc::Version();
  m.def("has_learned_models", &underloc::HasLearnedModels,
        "Whether this build has the learned models (ONNX Runtime): features xfeat/superpoint, "
        "matchers lighterglue/lightglue, learned global descriptors.");

  // Translators are tried newest first: OptionError before its base class Error.
  const auto& error = py::register_exception<underloc::Error>(m, "Error", PyExc_RuntimeError);
  py::register_exception<underloc::OptionError>(
      m, "OptionError", py::make_tuple(error, py::handle(PyExc_ValueError)));

  py::class_<underloc::Registration>(m, "Registration",
                                     "The registration of two images (underloc.register).")
      .def_property_readonly(
          "H", [](const underloc::Registration& r) { return MatxToArray(r.H); },
          "3x3 float64 homography, first -> second image, original pixels (identity when none)")
      .def_property_readonly(
          "H_working",
          [](const underloc::Registration& r) { return MatxToArray(r.detail.H_working); },
          "The same homography in working-resolution pixels")
      .def_readonly("accepted", &underloc::Registration::accepted)
      .def_readonly("num_inliers", &underloc::Registration::num_inliers)
      .def_readonly("num_matches", &underloc::Registration::num_matches)
      .def_readonly("reprojection_error_px", &underloc::Registration::reprojection_error_px,
                    "Bidirectional reprojection error, working pixels (NaN when no homography)")
      .def_readonly("reason", &underloc::Registration::reason,
                    "Why not accepted ('' when accepted)")
      .def_property_readonly(
          "predicted_corner_error_px",
          [](const underloc::Registration& r) { return r.detail.predicted_corner_error_px; },
          "Mean corner error the feature estimate's inliers predict, working pixels (NaN when "
          "none)")
      .def_property_readonly(
          "has_homography", [](const underloc::Registration& r) { return r.detail.has_homography; })
      .def_property_readonly("num_keypoints",
                             [](const underloc::Registration& r) {
                               return py::make_tuple(r.num_keypoints_first, r.num_keypoints_second);
                             })
      .def_readonly("features", &underloc::Registration::features)
      .def_readonly("matcher", &underloc::Registration::matcher)
      .def_readonly("extract_ms", &underloc::Registration::extract_ms)
      .def_readonly("match_ms", &underloc::Registration::match_ms)
      .def_readonly("refine_ms", &underloc::Registration::refine_ms)
      .def_property_readonly(
          "refined", [](const underloc::Registration& r) { return r.detail.refinement.refined; },
          "True when the photometric refinement was kept")
      .def_property_readonly(
          "refinement",
          [](const underloc::Registration& r) {
            return py::module_::import("json").attr("loads")(r.detail.refinement.ToJson().dump());
          },
          "What the final registration did (fallback, full resolution, ECC), as a dict")
      .def("__repr__", [](const underloc::Registration& r) {
        return std::string("<underloc.Registration ") + (r.accepted ? "accepted" : "rejected") +
               ", " + std::to_string(r.num_inliers) + "/" + std::to_string(r.num_matches) +
               " inliers" + (r.accepted ? "" : ": " + r.reason) + ">";
      });

  m.def(
      "register",
      [](const py::array& first, const py::array& second, const py::kwargs& kwargs) {
        const underloc::RegisterOptions options = RegisterOptionsFrom(kwargs);
        py::object keep_first, keep_second;
        const cv::Mat a = ImageFromArray(first, "first", keep_first);
        const cv::Mat b = ImageFromArray(second, "second", keep_second);
        py::gil_scoped_release release;
        return underloc::RegisterImages(a, b, options);
      },
      py::arg("first"), py::arg("second"),
      "register(first, second, **options) -> Registration\n\n"
      "Registers two BGR images; H maps a pixel of `first` to `second`. Options (CLI flag names):\n"
      "max_long_side, max_short_side, clahe, contrast, contrast_auto_below, features,\n"
      "max_keypoints, models, matcher, ratio,\n"
      "match_backend, matcher_models, homography, ransac_threshold, magsac_restarts, min_inliers,\n"
      "chi, min_inlier_ratio, reprojection_over, full_res, full_res_keypoints, refine, "
      "ecc_levels,\n"
      "ecc_iterations, ecc_max_long_side, ecc_highpass, ecc_local_contrast, ecc_epsilon, "
      "ecc_robust, "
      "ecc_robust_ratio,\n"
      "refine_max_shift, "
      "refine_max_error_increase, refine_max_error_ratio, fallback,\n"
      "fallback_below_inliers, fallback_keypoints, threads.");

  py::class_<Candidate>(m, "Candidate", "One database candidate of a query.")
      .def_readonly("db", &Candidate::db, "Key of the database image (its file name)")
      .def_readonly("db_index", &Candidate::db_index, "Row of the database image in the index")
      .def_readonly("rank", &Candidate::rank, "1-based global retrieval rank")
      .def_readonly("global_score", &Candidate::global_score, "Cosine similarity")
      .def_property_readonly(
          "H", [](const Candidate& c) { return MatxToArray(c.registration.H); },
          "3x3 float64 homography, query -> database image, original pixels")
      .def_property_readonly(
          "H_working", [](const Candidate& c) { return MatxToArray(c.registration.H_working); })
      .def_property_readonly("accepted", [](const Candidate& c) { return c.registration.accepted; })
      .def_property_readonly("num_inliers",
                             [](const Candidate& c) { return c.registration.num_inliers; })
      .def_property_readonly("num_matches",
                             [](const Candidate& c) { return c.registration.num_matches; })
      .def_property_readonly(
          "reprojection_error_px", [](const Candidate& c) { return ErrorOrNan(c.registration); },
          "Bidirectional reprojection error, working pixels (NaN when no homography)")
      .def_property_readonly(
          "predicted_corner_error_px",
          [](const Candidate& c) { return c.registration.predicted_corner_error_px; },
          "Mean corner error the feature estimate's inliers predict, working pixels (NaN when "
          "none)")
      .def_property_readonly("reason", [](const Candidate& c) { return c.registration.reason; })
      .def_property_readonly("has_homography",
                             [](const Candidate& c) { return c.registration.has_homography; })
      .def_readonly("final_pass", &Candidate::final_pass,
                    "The registration is the full-keypoint pass (the best candidate)")
      .def_readonly("verified", &Candidate::verified, "False: listed by retrieval only")
      .def("__repr__", [](const Candidate& c) {
        return "<underloc.Candidate " + c.db + " rank " + std::to_string(c.rank) + ", " +
               std::to_string(c.registration.num_inliers) + " inliers" +
               (c.registration.accepted ? ", accepted" : "") + ">";
      });

  py::class_<QueryResult>(m, "QueryResult", "The result of one query.")
      .def_readonly("query", &QueryResult::query, "The query's key")
      .def_readonly("ok", &QueryResult::ok, "False: the query image itself failed (see error)")
      .def_readonly("error", &QueryResult::error)
      .def_readonly("candidates", &QueryResult::candidates, "In global rank order")
      .def_property_readonly(
          "best",
          [](const QueryResult& r) -> py::object {
            if (r.best_index < 0) return py::none();
            return py::cast(r.candidates[r.best_index]);
          },
          "The rerank winner (most inliers), or None")
      .def_property_readonly(
          "accepted",
          [](const QueryResult& r) {
            return r.best_index >= 0 && r.candidates[r.best_index].registration.accepted;
          },
          "Whether the best candidate is accepted")
      .def_readonly("warnings", &QueryResult::warnings)
      .def_property_readonly("timing_ms",
                             [](const QueryResult& r) {
                               py::dict d;
                               d["load"] = r.times.load_ms;
                               d["extract"] = r.times.extract_ms;
                               d["global"] = r.times.global_ms;
                               d["retrieve"] = r.times.retrieve_ms;
                               d["match"] = r.times.match_ms;
                               d["verify"] = r.times.verify_ms;
                               d["total"] = r.times.total_ms();
                               return d;
                             })
      .def("__repr__", [](const QueryResult& r) {
        std::string s = "<underloc.QueryResult " + r.query + ": ";
        if (r.best_index < 0) return s + "no match>";
        const auto& b = r.candidates[r.best_index];
        return s + "best " + b.db + (b.registration.accepted ? " (accepted)>" : " (rejected)>");
      });

  py::class_<Index>(m, "Index", "An index of database images on disk (underloc index).")
      .def_static(
          "build",
          [](const fs::path& images_dir, const fs::path& index_dir, const py::kwargs& kwargs) {
            const underloc::IndexOptions options = IndexOptionsFrom(kwargs);
            auto out = std::make_unique<Index>();
            {
              py::gil_scoped_release release;
              const auto items = ItemsOf(images_dir);
              const auto summary = underloc::Index::Build(items, index_dir, options);
              out->index = underloc::Index::Open(index_dir);
              out->build_summary = summary.ToJson();
            }
            return out;
          },
          py::arg("images_dir"), py::arg("index_dir"),
          "build(images_dir, index_dir, **options) -> Index\n\n"
          "Builds (or resumes) the index of every image in images_dir (a folder, or a VSLAM-LAB\n"
          "sequence with its navigation) and opens it. Options (CLI\n"
          "flag names): max_long_side, max_short_side, clahe, contrast, contrast_auto_below,\n"
          "normalize, normalize_altitude, heading_offset, upright,\n"
          "features, max_keypoints, models,\n"
          "global_ (or global_descriptor), vlad_clusters, vlad_seed, global_model, global_width,\n"
          "global_height, global_multiple, global_mean, global_std, global_channel_order,\n"
          "global_output, global_threads, pca_dim, pca_eps, keep_full_res_features,\n"
          "full_res_keypoints, threads, strict, quiet.")
      .def_static(
          "open",
          [](const fs::path& index_dir, std::optional<fs::path> models,
             std::optional<fs::path> global_model, int model_threads, int64_t feature_cache_mb) {
            underloc::IndexOpenOptions open;
            if (models) open.models_dir = fs::absolute(*models).string();
            if (global_model) open.global_model = fs::absolute(*global_model).string();
            open.model_threads = model_threads;
            if (feature_cache_mb < 0 || feature_cache_mb > (int64_t{1} << 30))
              throw underloc::OptionError("feature_cache_mb must be in [0, 2^30] MiB");
            open.feature_cache_bytes = feature_cache_mb << 20;
            auto out = std::make_unique<Index>();
            py::gil_scoped_release release;
            out->index = underloc::Index::Open(index_dir, open);
            return out;
          },
          py::arg("index_dir"), py::arg("models") = py::none(),
          py::arg("global_model") = py::none(), py::arg("model_threads") = 0,
          py::arg("feature_cache_mb") = underloc::IndexOpenOptions{}.feature_cache_bytes >> 20,
          "open(index_dir, models=None, global_model=None, model_threads=0, feature_cache_mb=256)"
          " -> Index\n\n"
          "Opens a built index; models / global_model replace the stored model locations;\n"
          "feature_cache_mb bounds the database features kept between queries (0: none).")
      .def_property_readonly("size", [](const Index& i) { return i.index.size(); })
      .def("__len__", [](const Index& i) { return i.index.size(); })
      .def(
          "keys",
          [](const Index& i) {
            std::vector<std::string> keys;
            for (int k = 0; k < i.index.size(); ++k) keys.push_back(i.index.key(k));
            return keys;
          },
          "Keys (file names) of the database images, in index order")
      .def(
          "path",
          [](const Index& i, int k) {
            if (k < 0 || k >= i.index.size()) throw py::index_error("index row out of range");
            return i.index.path(k);
          },
          py::arg("db_index"), "File the database image was read from")
      .def_property_readonly("dir", [](const Index& i) { return i.index.dir(); })
      .def_property_readonly(
          "options", [](const Index& i) { return JsonToPython(i.index.options().ToJson()); },
          "The options that made the index (as stored in index.json)")
      .def_property_readonly(
          "build_summary",
          [](const Index& i) -> py::object {
            if (!i.build_summary) return py::none();
            return JsonToPython(*i.build_summary);
          },
          "What Index.build did (counts, errors, timings); None for an opened index")
      .def("__repr__", [](const Index& i) {
        return "<underloc.Index " + i.index.dir().string() + ", " + std::to_string(i.index.size()) +
               " images>";
      });

  py::class_<Relocalizer>(m, "Relocalizer",
                          "Relocalises query images against an Index (which it keeps alive).")
      .def(py::init([](const Index& index, const py::kwargs& kwargs) {
             underloc::QueryOptions options = QueryOptionsFrom(kwargs);
             // As `underloc query`: learned matchers are looked for in the index's model folder.
             if (options.matcher.model_dir.empty())
               options.matcher.model_dir = index.index.options().features.model_dir;
             auto out = std::make_unique<Relocalizer>();
             out->index = &index;
             py::gil_scoped_release release;
             out->relocalizer = std::make_unique<underloc::Relocalizer>(index.index, options);
             return out;
           }),
           py::arg("index"), py::keep_alive<1, 2>(),
           "Relocalizer(index, **options)\n\n"
           "Options (CLI flag names): top_k, retrieve_k, rerank, rerank_keypoints, threads,\n"
           "parallel, strict, quiet, heading_search, matcher, ratio, match_backend, "
           "matcher_models, homography,\n"
           "ransac_threshold, magsac_restarts, min_inliers, chi, min_inlier_ratio,\n"
           "reprojection_over, full_res, full_res_keypoints, refine, ecc_levels, ecc_iterations,\n"
           "ecc_max_long_side, ecc_highpass, ecc_local_contrast, ecc_epsilon, ecc_robust,\n"
           "ecc_robust_ratio, "
           "refine_max_shift, "
           "refine_max_error_increase, "
           "refine_max_error_ratio, fallback,\n"
           "fallback_below_inliers, fallback_keypoints.")
      .def(
          "query",
          [](const Relocalizer& r, const py::array& image, const std::string& key,
             std::optional<double> heading, std::optional<double> altitude) {
            py::object keep;
            const cv::Mat bgr = ImageFromArray(image, "image", keep);
            std::optional<underloc::ImageNav> nav;
            if (heading || altitude) nav = underloc::ImageNav{heading, altitude};
            underloc::QueryResult result;
            {
              py::gil_scoped_release release;
              result = r.relocalizer->Query(bgr, key, nav);
            }
            return Convert(result, r.index->index);
          },
          py::arg("image"), py::arg("key") = "query", py::arg("heading") = py::none(),
          py::arg("altitude") = py::none(),
          "query(image, key='query', heading=None, altitude=None) -> QueryResult: one BGR image,\n"
          "original pixels; heading (radians clockwise from north) and altitude (m) for an index\n"
          "with navigation-normalised views")
      .def(
          "run",
          [](const Relocalizer& r, const fs::path& images_dir) {
            underloc::QueryRun run;
            {
              py::gil_scoped_release release;
              run = r.relocalizer->Run(ItemsOf(images_dir));
            }
            std::vector<QueryResult> out;
            for (const auto& q : run.results) out.push_back(Convert(q, r.index->index));
            return out;
          },
          py::arg("images_dir"),
          "run(images_dir) -> list of QueryResult: every image of a folder (key = file name) or "
          "VSLAM-LAB sequence; a "
          "bad image gives a result with ok False unless strict");

  // ---- change --------------------------------------------------------------------------------
  m.def(
      "track_regions",
      [](const std::vector<py::array>& labels, std::optional<py::array> valid,
         const std::map<int, std::string>& classes, int background, double min_overlap,
         double same_ratio, int64_t min_region_px, double gsd_m_per_px,
         const std::vector<std::string>& visit_names) {
        auto to_mat = [](const py::array& a, const std::string& what) {
          if (a.ndim() != 2 || a.dtype().kind() != 'u' || (a.itemsize() != 1 && a.itemsize() != 2))
            throw py::value_error(what + ": expected a 2-D uint8 or uint16 array of class ids");
          const int type = a.itemsize() == 1 ? CV_8U : CV_16U;
          const py::array c = py::array::ensure(a, py::array::c_style);
          return cv::Mat(static_cast<int>(c.shape(0)), static_cast<int>(c.shape(1)), type,
                         const_cast<void*>(c.data()))
              .clone();
        };
        std::vector<cv::Mat> maps;
        for (std::size_t i = 0; i < labels.size(); ++i)
          maps.push_back(to_mat(labels[i], "labels[" + std::to_string(i) + "]"));
        cv::Mat v;
        if (valid) {
          v = to_mat(*valid, "valid");
          if (v.type() != CV_8U) throw py::value_error("valid: expected a uint8 array");
        }
        underloc::change::ClassTable table;
        for (const auto& [id, name] : classes) table.classes.push_back({id, name, {0, 0, 0}});
        table.background_id = background;
        table.Validate("track_regions classes");
        underloc::change::TrackOptions o;
        o.min_overlap = min_overlap;
        o.same_ratio = same_ratio;
        o.min_region_px = min_region_px;
        o.gsd_m_per_px = gsd_m_per_px;
        const auto t = underloc::change::TrackRegions(maps, v, table, o);
        py::dict out;
        out["regions_csv"] = underloc::change::RegionsCsv(t, table, visit_names);
        out["transitions_csv"] = underloc::change::TransitionsCsv(t, table, visit_names);
        out["tracks"] = t.num_tracks;
        out["counts"] = JsonToPython(t.Counts());
        return out;
      },
      py::arg("labels"), py::kw_only(), py::arg("valid") = py::none(), py::arg("classes"),
      py::arg("background") = 0, py::arg("min_overlap") = 0.6, py::arg("same_ratio") = 1.05,
      py::arg("min_region_px") = 50, py::arg("gsd_m_per_px") = 0.0,
      py::arg("visit_names") = std::vector<std::string>{},
      "track_regions(labels, *, valid=None, classes, background=0, min_overlap=0.6, "
      "same_ratio=1.05, min_region_px=50, gsd_m_per_px=0, visit_names=[]) -> dict with "
      "regions_csv, transitions_csv, tracks, counts: TagLab-style region tracking over the "
      "visits' class maps (2-D uint8/uint16, one pixel frame; classes = {id: name})");

  m.def(
      "detect_change",
      [](const py::array& db, const py::array& query, std::optional<py::array> H,
         std::optional<py::array> overlap, double scale_m_per_px, const py::kwargs& kwargs) {
        // Options by their DetectOptions JSON names, e.g. z_low=4.0, threshold="noise".
        nlohmann::json j = underloc::change::DetectOptions{}.ToJson();
        std::string unknown, known;
        for (const auto& [k, _] : j.items()) known += (known.empty() ? "" : ", ") + k;
        for (const auto& [k, v] : kwargs) {
          const std::string name = k.cast<std::string>();
          if (j.contains(name))
            j[name] = ValueToJson(v, name);
          else
            unknown += (unknown.empty() ? "" : ", ") + name;
        }
        if (!unknown.empty())
          throw py::type_error("detect_change() got unexpected keyword argument(s): " + unknown +
                               " (known: " + known + ")");
        const auto options = underloc::change::DetectOptions::FromJson(j);
        py::object keep_db, keep_query;
        const cv::Mat d = ImageFromArray(db, "db", keep_db);
        const cv::Mat q = ImageFromArray(query, "query", keep_query);
        cv::Mat warped = q, valid;
        if (H) {
          const auto h = py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(*H);
          if (!h || h.ndim() != 2 || h.shape(0) != 3 || h.shape(1) != 3)
            throw py::value_error("H: expected a 3 x 3 array (query -> database image)");
          cv::Matx33d m;
          for (int i = 0; i < 9; ++i) m.val[i] = h.data()[i];
          warped = underloc::change::WarpLinear(q, m, d.size());
          valid = underloc::change::WarpedFrameMask(q.size(), m, d.size());
        } else if (q.size() != d.size()) {
          throw py::value_error(
              "query: without H it must be already warped into the database image (same size)");
        } else {
          valid = cv::Mat(d.size(), CV_8U, cv::Scalar(255));
        }
        if (overlap) {
          if (overlap->ndim() != 2 || overlap->dtype().kind() != 'u' || overlap->itemsize() != 1 ||
              overlap->shape(0) != d.rows || overlap->shape(1) != d.cols)
            throw py::value_error("overlap: expected a uint8 array of the database image's size");
          const auto o = py::array_t<uint8_t, py::array::c_style>::ensure(*overlap);
          const cv::Mat given(d.rows, d.cols, CV_8U, const_cast<uint8_t*>(o.data()));
          valid = valid & (given != 0);
        }
        underloc::change::DetectResult r;
        {
          py::gil_scoped_release release;
          r = underloc::change::DetectChange(d, warped, valid, options, scale_m_per_px);
        }
        // CV_8U / CV_8UC3 / CV_32F to a (rows, cols[, channels]) array.
        auto to_array = [](const cv::Mat& m) {
          const int c = m.channels();
          const std::vector<py::ssize_t> shape = c == 1
                                                     ? std::vector<py::ssize_t>{m.rows, m.cols}
                                                     : std::vector<py::ssize_t>{m.rows, m.cols, c};
          auto copy = [&](auto a) {
            using T = typename decltype(a)::value_type;
            for (int y = 0; y < m.rows; ++y)
              std::copy_n(m.ptr<T>(y), static_cast<std::size_t>(m.cols) * c,
                          a.mutable_data() + static_cast<std::size_t>(y) * m.cols * c);
            return py::array(a);
          };
          if (m.depth() == CV_8U) return copy(py::array_t<uint8_t>(shape));
          return copy(py::array_t<float>(shape));
        };
        py::dict out;
        out["changed"] = to_array(r.changed);
        out["score"] = to_array(r.score);
        out["query_normalised"] = to_array(r.query_normalised);
        out["overlap"] = to_array(valid);
        out["changed_px"] = r.changed_px;
        out["regions"] = r.regions;
        out["threshold_high"] = r.threshold_high;
        out["threshold_low"] = r.threshold_low;
        out["noise_median"] = r.noise_colour_median;
        out["noise_sigma"] = r.noise_colour_sigma;
        out["min_region_px"] = r.min_region_px;
        out["norm_inlier_fraction"] = r.norm_inlier_fraction;
        out["norm_fit"] = underloc::change::NormFitName(r.norm_fit);
        out["contrast_ratio"] = r.contrast_ratio;
        out["options"] = JsonToPython(options.ToJson());
        return out;
      },
      py::arg("db"), py::arg("query"), py::kw_only(), py::arg("H") = py::none(),
      py::arg("overlap") = py::none(), py::arg("scale_m_per_px") = 0.0,
      "detect_change(db, query, *, H=None, overlap=None, scale_m_per_px=0, **options) -> dict\n\n"
      "The default change detector (docs/change.md) on a registered pair of BGR uint8 images.\n"
      "With H (3x3, query -> database image) the query is warped into the database image\n"
      "first; without it the query must already be warped (same size). overlap: uint8 mask of\n"
      "the database image's size (nonzero = both images see the pixel). Options: the fields of\n"
      "DetectOptions by name (z_low, z_high, threshold, refit_passes, local_max_correction, ...).\n"
      "Returns changed (uint8 0/255), score (float32 robust sigmas), query_normalised (the warped\n"
      "query radiometrically normalised to the database image, BGR uint8), overlap, changed_px,\n"
      "regions, thresholds, the noise model, min_region_px, norm_inlier_fraction, norm_fit (the\n"
      "normalisation's fit direction used), contrast_ratio (query / database fine contrast;\n"
      "0 = not measured),\n"
      "options.");

  // ---- benchmark -------------------------------------------------------------------------------
  m.def(
      "import_squidle",
      [](const fs::path& export_csv, const fs::path& out, bool positions_only,
         const std::string& split_by, const fs::path& images, const std::string& utm_zone,
         bool overwrite) {
        underloc::datasets::SquidleOptions o;
        o.positions_only = positions_only;
        o.images_dir = images.empty() ? fs::path() : fs::absolute(images);
        o.utm_zone = utm_zone;
        underloc::datasets::WriteSequenceOptions w;
        w.overwrite = overwrite;
        const auto split = underloc::datasets::ParseSplitBy(split_by);
        py::gil_scoped_release release;
        const auto r = underloc::datasets::ImportSquidle(export_csv, out, o, split, w);
        std::vector<std::string> dirs;
        for (const auto& d : r.sequences) dirs.push_back(d.string());
        return dirs;
      },
      py::arg("export_csv"), py::arg("out"), py::kw_only(), py::arg("positions_only") = false,
      py::arg("split_by") = "none", py::arg("images") = fs::path(), py::arg("utm_zone") = "",
      py::arg("overwrite") = false,
      "import_squidle(export_csv, out, *, positions_only=False, split_by='none', images='', "
      "utm_zone='', overwrite=False) -> list of the sequence folders written (underloc import "
      "squidle; split_by none|deployment|year)");
  m.def(
      "plan",
      [](const fs::path& db, const fs::path& queries, const fs::path& out, double radius_m,
         const std::string& gt, const std::string& distance, double min_overlap,
         double footprint_hfov, const std::vector<int>& k) {
        underloc::workflows::PlanOptions o;
        o.bench.radius_m = radius_m;
        o.bench.ground_truth = gt;
        o.bench.distance = distance;
        o.bench.min_overlap = min_overlap;
        o.bench.footprint_hfov_deg = footprint_hfov;
        o.bench.ks = k;
        {
          py::gil_scoped_release release;
          underloc::workflows::RunPlan(underloc::datasets::OpenDataset(db),
                                       underloc::datasets::OpenDataset(queries), out, o);
        }
        return JsonFileToPython(out / "plan.json");
      },
      py::arg("db"), py::arg("queries"), py::arg("out"), py::kw_only(), py::arg("radius_m"),
      py::arg("gt") = "radius", py::arg("distance") = "planar", py::arg("min_overlap") = 0.5,
      py::arg("footprint_hfov") = 0.0, py::arg("k") = std::vector<int>{1, 5, 10, 20},
      "plan(db, queries, out, *, radius_m, gt='radius', distance='planar', min_overlap=0.5, "
      "footprint_hfov=0, k=[1, 5, 10, 20]) -> dict of plan.json (underloc plan)");
  m.def(
      "bench",
      [](const fs::path& db, const fs::path& queries, const fs::path& out,
         const std::string& protocol, std::optional<double> radius_m,
         std::optional<std::vector<std::string>> methods, std::optional<std::vector<int>> k,
         std::optional<std::string> gt, std::optional<double> min_overlap,
         std::optional<double> footprint_hfov, std::optional<int> trials,
         std::optional<std::uint64_t> seed) {
        auto o = underloc::workflows::BenchProtocol(protocol);
        const double preset_radius = underloc::workflows::BenchProtocolRadius(protocol);
        if (!radius_m && preset_radius <= 0)
          throw underloc::OptionError("bench: radius_m is required (protocol " + protocol +
                                      " has no default radius)");
        o.radius_m = radius_m ? *radius_m : preset_radius;
        if (methods) o.methods = *methods;
        if (k) o.ks = *k;
        if (gt) o.ground_truth = *gt;
        if (min_overlap) o.min_overlap = *min_overlap;
        if (footprint_hfov) o.footprint_hfov_deg = *footprint_hfov;
        if (trials) o.trials = *trials;
        if (seed) o.seed = *seed;
        o.quiet = true;
        {
          py::gil_scoped_release release;
          underloc::workflows::RunBench(underloc::datasets::OpenDataset(db),
                                        underloc::datasets::OpenDataset(queries), out, o);
        }
        return JsonFileToPython(out / "results.json");
      },
      py::arg("db"), py::arg("queries"), py::arg("out"), py::kw_only(),
      py::arg("protocol") = "underloc", py::arg("radius_m") = py::none(),
      py::arg("methods") = py::none(), py::arg("k") = py::none(), py::arg("gt") = py::none(),
      py::arg("min_overlap") = py::none(), py::arg("footprint_hfov") = py::none(),
      py::arg("trials") = py::none(), py::arg("seed") = py::none(),
      "bench(db, queries, out, *, protocol='underloc', radius_m=None, methods=None, k=None, "
      "gt=None, min_overlap=None, footprint_hfov=None, trials=None, seed=None) -> dict of "
      "results.json (underloc bench; unset options keep the protocol's settings)");
}
