#include "underloc/simulate/simulator.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <mutex>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <random>
#include <string>
#include <vector>

#include "underloc/core/atomic_file.h"
#include "underloc/core/error.h"
#include "underloc/core/fs.h"
#include "underloc/core/progress.h"
#include "underloc/core/version.h"
#include "underloc/simulate/distortion.h"
#include "underloc/simulate/render.h"
#include "underloc/simulate/seafloor.h"
#include "underloc/simulate/survey.h"

namespace underloc::simulate {
namespace fs = std::filesystem;
namespace {

std::uint64_t Derive(std::uint64_t seed, std::uint64_t tag, std::uint64_t a = 0,
                     std::uint64_t b = 0) {
  auto mix = [](std::uint64_t z) {
    z += 0x9e3779b97f4a7c15ULL;
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
    return z ^ (z >> 31);
  };
  return mix(mix(mix(mix(seed) ^ tag) ^ a) ^ b);
}

std::string Fmt(const char* format, double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, format, v);
  return buf;
}

nlohmann::json MatJson(const cv::Matx33d& M) {
  return {{M(0, 0), M(0, 1), M(0, 2)}, {M(1, 0), M(1, 1), M(1, 2)}, {M(2, 0), M(2, 1), M(2, 2)}};
}

std::vector<unsigned char> Encode(const cv::Mat& img, const std::string& ext, int jpeg_quality) {
  std::vector<unsigned char> buf;
  std::vector<int> params;
  if (ext == ".jpg")
    params = {cv::IMWRITE_JPEG_QUALITY, jpeg_quality};
  else
    params = {cv::IMWRITE_PNG_COMPRESSION, 3};
  if (!cv::imencode(ext, img, buf, params)) throw Error("cannot encode image as " + ext);
  return buf;
}

void WriteImage(const fs::path& path, const cv::Mat& img, int jpeg_quality) {
  const auto buf = Encode(img, path.extension().string(), jpeg_quality);
  WriteFileAtomic(path, std::string_view(reinterpret_cast<const char*>(buf.data()), buf.size()));
}

// Refuses to write over anything that is not an earlier simulator output, finished or killed: a
// marker file, written before anything else, claims the folder.
void PrepareOutput(const fs::path& out) {
  const fs::path marker = out / ".underloc-simulate";
  bool empty = !fs::exists(out);
  if (!empty && fs::is_directory(out)) {  // the marker's own temporary counts as nothing
    empty = true;
    for (const auto& e : fs::directory_iterator(out)) empty &= IsAtomicWriteTemporary(e.path());
  }
  if (empty) {
    WriteFileAtomic(marker, "written by underloc simulate\n");
    return;
  }
  if (!fs::is_directory(out)) throw Error("simulate: output is not a folder: " + out.string());
  const fs::path manifest = out / "truth" / "manifest.json";
  bool ours = fs::exists(marker);
  if (!ours && fs::exists(manifest)) {
    try {
      ours = ReadJsonFile(manifest).value("schema", "") == kTruthSchema;
    } catch (const Error&) {
      ours = false;
    }
  }
  if (!ours)
    throw Error("simulate: output folder " + out.string() +
                " is not empty and holds no simulator output; refusing to overwrite it");
  for (int v = 1; v <= 4; ++v) fs::remove_all(out / ("visit_" + std::to_string(v)));
  fs::remove_all(out / "truth");
}

std::vector<cv::Mat> LoadPhotos(const std::string& dir, std::vector<std::string>& names) {
  std::vector<cv::Mat> photos;
  if (dir.empty()) return photos;
  std::vector<fs::path> files;
  for (const auto& e : fs::directory_iterator(dir)) {
    if (!e.is_regular_file()) continue;
    std::string ext = e.path().extension().string();
    std::transform(ext.begin(), ext.end(), ext.begin(),
                   [](unsigned char c) { return std::tolower(c); });
    if (ext == ".jpg" || ext == ".jpeg" || ext == ".png") files.push_back(e.path());
  }
  std::sort(files.begin(), files.end());
  for (const auto& f : files) {
    cv::Mat img = cv::imread(f.string(), cv::IMREAD_COLOR);
    if (img.empty() || img.cols < 8 || img.rows < 8) continue;
    photos.push_back(img);
    names.push_back(f.filename().string());
  }
  if (photos.empty())
    throw OptionError("simulate option 'seafloor.texture_dir': no readable jpg/png image in " +
                      dir);
  return photos;
}

// Shortest "%.{15,16,17}g" text that reads back as exactly v.
std::string RoundTrip(double v) {
  for (const char* f : {"%.15g", "%.16g"}) {
    const std::string s = Fmt(f, v);
    if (std::strtod(s.c_str(), nullptr) == v) return s;
  }
  return Fmt("%.17g", v);
}

std::string CalibrationYaml(const CameraModel& cam, double fps) {
  std::string y = "%YAML 1.2\n---\n";
  y += cam.HasDistortion()
           ? "# Written by underloc simulate: pinhole with radial-tangential distortion (OpenCV k1 "
             "k2 p1 p2 k3).\n"
           : "# Written by underloc simulate: ideal pinhole, no distortion.\n";
  y += "cameras:\n";
  y += "  - cam_name: rgb_0\n";
  y += "    cam_type: rgb\n";
  y += "    cam_model: pinhole\n";
  y += "    focal_length: [" + Fmt("%.9g", cam.K(0, 0)) + ", " + Fmt("%.9g", cam.K(1, 1)) + "]\n";
  y +=
      "    principal_point: [" + Fmt("%.9g", cam.K(0, 2)) + ", " + Fmt("%.9g", cam.K(1, 2)) + "]\n";
  if (cam.HasDistortion()) {
    const auto& d = cam.distortion;
    y += "    distortion_type: radtan5\n";
    y += "    distortion_coefficients: [" + RoundTrip(d[0]) + ", " + RoundTrip(d[1]) + ", " +
         RoundTrip(d[2]) + ", " + RoundTrip(d[3]) + ", " + RoundTrip(d[4]) + "]\n";
  } else {
    y += "    distortion_type: radtan\n";
    y += "    distortion_coefficients: [0.0, 0.0, 0.0, 0.0]\n";
  }
  y += "    image_dimension: [" + std::to_string(cam.width_px) + ", " +
       std::to_string(cam.height_px) + "]\n";
  y += "    fps: " + Fmt("%.6g", fps) + "\n";
  return y;
}

}  // namespace

SimulateStats Simulate(const SimulatorOptions& o, const fs::path& out_dir, bool quiet) {
  o.Check();
  Stopwatch total;
  SimulateStats stats;
  PrepareOutput(out_dir);
  const fs::path truth_dir = out_dir / "truth";
  fs::create_directories(truth_dir);

  const CameraModel cam = MakeCamera(o.camera);
  const MapGeometry geom = MakeMapGeometry(o);
  // Where each distorted pixel samples the ideal render; the same for every image.
  DistortionRemap remap;
  if (cam.HasDistortion()) remap = MakeDistortionRemap(cam, DistortionPadPx(o.optics));
  stats.visits = o.site.visits;
  stats.map_size = {geom.width_px, geom.height_px};
  stats.metres_per_px = geom.metres_per_px;
  stats.resolution_capped = geom.metres_per_px > o.map.resolution_mm / 1000.0 * (1 + 1e-12);

  std::vector<std::string> photo_names;
  const std::vector<cv::Mat> photos = LoadPhotos(o.seafloor.texture_dir, photo_names);

  Stopwatch map_watch;
  const Seafloor sf = PlanSeafloor(o, geom, Derive(o.seed, 1), static_cast<int>(photos.size()));
  const cv::Mat sand = RenderSand(sf, o);
  stats.sand_ms = map_watch.ElapsedMs();
  stats.map_ms += stats.sand_ms;

  const std::string ext = "." + o.output.image_format;
  nlohmann::json images = nlohmann::json::object();
  nlohmann::json visits_json = nlohmann::json::array();
  cv::Mat labels1, ids1;
  double visit1_heading = o.survey.heading_deg;

  for (int v = 1; v <= o.site.visits; ++v) {
    const std::string vname = "visit_" + std::to_string(v);
    const fs::path vdir = out_dir / vname;
    const fs::path tvdir = truth_dir / vname;
    fs::create_directories(vdir / "rgb_0");
    fs::create_directories(tvdir);

    // Map, labels and change mask of this visit.
    map_watch.Reset();
    cv::Mat map, labels, ids;
    RenderVisitMap(sf, v, sand, photos, map, labels, ids);
    const double objects_ms = map_watch.ElapsedMs();
    stats.objects_ms += objects_ms;
    cv::Mat change = cv::Mat::zeros(labels.size(), CV_8U);
    if (v == 1) {
      labels1 = labels.clone();
      ids1 = ids.clone();
    } else {
      cv::Mat a, b;
      cv::compare(labels, labels1, a, cv::CMP_NE);
      cv::compare(ids, ids1, b, cv::CMP_NE);
      cv::bitwise_or(a, b, change);
    }
    const double changed_fraction = cv::countNonZero(change) / static_cast<double>(change.total());
    WriteImage(tvdir / "labels.png", labels, 0);
    WriteImage(tvdir / "objects.png", ids, 0);
    WriteImage(tvdir / "change_mask.png", change, 0);
    {
      const double s = std::min(
          1.0, static_cast<double>(o.output.preview_max_px) / std::max(map.cols, map.rows));
      cv::Mat preview;
      cv::resize(map, preview, cv::Size(), s, s, cv::INTER_AREA);
      WriteImage(tvdir / "map_preview.jpg", preview, 85);
    }
    if (o.output.write_full_maps) WriteImage(tvdir / "map.png", map, 0);
    stats.map_ms += map_watch.ElapsedMs();
    stats.truth_write_ms += map_watch.ElapsedMs() - objects_ms;

    // Survey plan and poses.
    std::mt19937_64 plan_rng(Derive(o.seed, 2, v));
    const VisitPlan plan = PlanVisit(o, cam, v, visit1_heading, plan_rng);
    if (v == 1) visit1_heading = plan.heading_deg;
    std::mt19937_64 traj_rng(Derive(o.seed, 3, v));
    const std::vector<CameraPose> poses = SampleTrajectory(o, plan, traj_rng);
    std::mt19937_64 optics_rng(Derive(o.seed, 4, v));
    const VisitOptics vo = SampleVisitOptics(o.optics, optics_rng);

    // Noisy navigation: constant offset + slow drift + white noise.
    std::mt19937_64 nav_rng(Derive(o.seed, 5, v));
    std::normal_distribution<double> g(0, 1);
    const cv::Point2d bias(o.nav.bias_m * g(nav_rng), o.nav.bias_m * g(nav_rng));
    cv::Point2d drift(o.nav.drift_m * g(nav_rng), o.nav.drift_m * g(nav_rng));
    const double rho = 0.98, k = std::sqrt(1 - rho * rho);
    std::vector<cv::Vec3d> nav(poses.size());
    for (size_t i = 0; i < poses.size(); ++i) {
      const cv::Point2d white(o.nav.noise_m * g(nav_rng), o.nav.noise_m * g(nav_rng));
      const double dz = o.nav.altitude_noise_m * g(nav_rng);
      nav[i] = {poses[i].centre_m[0] + bias.x + drift.x + white.x,
                poses[i].centre_m[1] + bias.y + drift.y + white.y, poses[i].centre_m[2] + dz};
      drift = drift * rho + cv::Point2d(g(nav_rng), g(nav_rng)) * (k * o.nav.drift_m);
    }
    // Compass and attitude sensors (their own stream: positions stay as they were).
    std::mt19937_64 compass_rng(Derive(o.seed, 7, v));
    const double heading_bias = o.nav.heading_bias_deg * g(compass_rng);
    std::vector<double> nav_heading_deg(poses.size());
    for (size_t i = 0; i < poses.size(); ++i)
      nav_heading_deg[i] =
          poses[i].heading_deg + heading_bias + o.nav.heading_noise_deg * g(compass_rng);

    // Render and write images (in parallel; each image has its own noise seed).
    Stopwatch render_watch;
    const int n = static_cast<int>(poses.size());
    std::vector<std::string> files(n);
    std::vector<cv::Matx33d> Hs(n);
    for (int i = 0; i < n; ++i) {
      char buf[32];
      std::snprintf(buf, sizeof buf, "%06d", i);
      files[i] = std::string(buf) + ext;
      Hs[i] = MapToImageHomography(geom, cam, poses[i]);
    }
    Progress progress("simulate " + vname, n, quiet);
    std::mutex mu;
    std::string error;
#pragma omp parallel for schedule(dynamic)
    for (int i = 0; i < n; ++i) {
      try {
        const double t_s = (poses[i].ts_ns - plan.start_ns) * 1e-9;
        const cv::Mat img =
            RenderImage(map, geom, cam, poses[i], vo, o.optics, o.camera.supersample,
                        Derive(o.seed, 6, v, i), t_s, cam.HasDistortion() ? &remap : nullptr);
        WriteImage(vdir / "rgb_0" / files[i], img, o.output.jpeg_quality);
        std::lock_guard<std::mutex> lock(mu);
        progress.Tick();
      } catch (const std::exception& e) {
        std::lock_guard<std::mutex> lock(mu);
        if (error.empty()) error = e.what();
      }
    }
    if (!error.empty()) throw Error("simulate: rendering " + vname + " failed: " + error);
    progress.Finish();
    stats.render_ms += render_watch.ElapsedMs();
    stats.images += n;

    // CSVs, calibration, truth per image.
    std::string rgb = "ts_rgb_0 (ns),path_rgb_0\n";
    std::string gt = "ts (ns),tx (m),ty (m),tz (m),qx,qy,qz,qw\n";
    std::string navcsv =
        "ts (ns),tx (m),ty (m),tz (m),heading (rad),pitch (rad),roll (rad),altitude (m)\n";
    for (int i = 0; i < n; ++i) {
      const CameraPose& p = poses[i];
      const std::string ts = std::to_string(p.ts_ns);
      rgb += ts + ",rgb_0/" + files[i] + "\n";
      const cv::Vec4d q = RotationToQuaternion(p.R_world_camera);
      gt += ts + "," + Fmt("%.6f", p.centre_m[0]) + "," + Fmt("%.6f", p.centre_m[1]) + "," +
            Fmt("%.6f", p.centre_m[2]) + "," + Fmt("%.9f", q[0]) + "," + Fmt("%.9f", q[1]) + "," +
            Fmt("%.9f", q[2]) + "," + Fmt("%.9f", q[3]) + "\n";
      const double heading_rad = std::remainder(nav_heading_deg[i], 360.0) * (CV_PI / 180);
      navcsv.append(ts).append(",").append(Fmt("%.6f", nav[i][0])).append(",");
      navcsv.append(Fmt("%.6f", nav[i][1])).append(",").append(Fmt("%.6f", nav[i][2])).append(",");
      navcsv.append(Fmt("%.6f", heading_rad)).append(",");
      navcsv.append(Fmt("%.6f", p.pitch_deg * (CV_PI / 180))).append(",");
      navcsv.append(Fmt("%.6f", p.roll_deg * (CV_PI / 180))).append(",");
      navcsv.append(Fmt("%.6f", nav[i][2])).append("\n");
      images[vname + "/rgb_0/" + files[i]] = {
          {"visit", v},
          {"index", i},
          {"ts_ns", p.ts_ns},
          {"position_m", {p.centre_m[0], p.centre_m[1]}},
          {"altitude_m", p.centre_m[2]},
          {"heading_deg", p.heading_deg},
          {"pitch_deg", p.pitch_deg},
          {"roll_deg", p.roll_deg},
          {"quaternion_xyzw", {q[0], q[1], q[2], q[3]}},
          {"nav_position_m", {nav[i][0], nav[i][1]}},
          {"nav_altitude_m", nav[i][2]},
          {"nav_heading_deg", nav_heading_deg[i]},
          {"H_map_to_image", MatJson(Hs[i])},
      };
    }
    WriteFileAtomic(vdir / "rgb.csv", rgb);
    WriteFileAtomic(vdir / "groundtruth.csv", gt);
    WriteFileAtomic(vdir / "nav.csv", navcsv);
    const double frame_dt_s =
        n > 1 ? (poses.back().ts_ns - poses.front().ts_ns) * 1e-9 / (n - 1) : 1.0;
    WriteFileAtomic(vdir / "calibration.yaml",
                    CalibrationYaml(cam, frame_dt_s > 0 ? 1 / frame_dt_s : 1));

    const ChangeCounts& cc = sf.changes[v - 1];
    visits_json.push_back({
        {"visit", v},
        {"folder", vname},
        {"images", n},
        {"pattern", ToString(plan.pattern)},
        {"heading_deg", plan.heading_deg},
        {"altitude_m", plan.altitude_m},
        {"region_m", {plan.region_m.x, plan.region_m.y, plan.region_m.width, plan.region_m.height}},
        {"offset_m", {plan.offset_m.x, plan.offset_m.y}},
        {"line_spacing_m", plan.line_spacing_m},
        {"start_ns", plan.start_ns},
        {"nav_bias_m", {bias.x, bias.y}},
        {"nav_heading_bias_deg", heading_bias},
        {"optics",
         {{"turbidity", vo.turbidity},
          {"attenuation_per_m_rgb", vo.beta_d},
          {"backscatter_per_m_rgb", vo.beta_b},
          {"veiling_light_rgb", vo.veiling},
          {"lamp_rgb", vo.lamp_rgb},
          {"ambient_rgb", vo.ambient_rgb},
          {"caustics_phase", vo.caustics_phase}}},
        {"changes_since_previous_visit",
         {{"bleached", cc.bleached},
          {"removed", cc.removed},
          {"removed_to_rubble", cc.rubble},
          {"grown", cc.grown},
          {"shrunk", cc.shrunk},
          {"algae_spread", cc.algae_spread},
          {"algae_new", cc.algae_new}}},
        {"changed_fraction_since_visit_1", changed_fraction},
        {"labels", "truth/" + vname + "/labels.png"},
        {"objects", "truth/" + vname + "/objects.png"},
        {"change_mask", "truth/" + vname + "/change_mask.png"},
        {"map_preview", "truth/" + vname + "/map_preview.jpg"},
        {"map", o.output.write_full_maps ? nlohmann::json("truth/" + vname + "/map.png")
                                         : nlohmann::json(nullptr)},
    });
  }

  nlohmann::json hom = {
      {"schema", kTruthSchema},
      {"convention",
       "H_map_to_image maps a map pixel (u, v, 1) to an image pixel (x, y, w): divide by w (w = "
       "depth along the optical axis in metres). Pixel centres at integer coordinates."},
      {"images", images},
  };
  WriteJsonAtomic(truth_dir / "homographies.json", hom);

  nlohmann::json labels_json = nlohmann::json::array();
  for (size_t i = 0; i < LabelNames().size(); ++i)
    labels_json.push_back({{"value", i}, {"name", LabelNames()[i]}});
  nlohmann::json manifest = {
      {"schema", kTruthSchema},
      {"generator",
       {{"name", "underloc simulate"}, {"version", Version()}, {"git_revision", GitRevision()}}},
      {"seed", o.seed},
      {"preset", o.preset},
      {"options", ToJson(o)},
      {"frames",
       "world x east, y north, z up (metres); seafloor z = 0; site [0, size_m]^2. Camera x right, "
       "y down, z optical axis; groundtruth.csv quaternion = camera->world rotation."},
      {"map",
       {{"width_px", geom.width_px},
        {"height_px", geom.height_px},
        {"metres_per_px", geom.metres_per_px},
        {"x0_m", geom.x0_m},
        {"y0_m", geom.y0_m},
        {"resolution_capped", stats.resolution_capped},
        {"metres_to_map", MatJson(geom.MetresToMap())}}},
      {"camera",
       {{"width_px", cam.width_px},
        {"height_px", cam.height_px},
        {"hfov_deg", o.camera.hfov_deg},
        {"K", MatJson(cam.K)},
        {"distortion_k1_k2_p1_p2_k3",
         {cam.distortion[0], cam.distortion[1], cam.distortion[2], cam.distortion[3],
          cam.distortion[4]}},
        {"truth_pixels",
         "undistorted: homographies, masks and labels are in ideal pinhole pixels of K, i.e. an "
         "image after cv::undistort(image, K, distortion, K)"}}},
      {"labels", labels_json},
      {"texture_photos", photo_names},
      {"objects", sf.blobs.size()},
      {"visits", visits_json},
      {"homographies", "truth/homographies.json"},
  };
  WriteJsonAtomic(truth_dir / "manifest.json", manifest);
  stats.total_ms = total.ElapsedMs();
  return stats;
}

}  // namespace underloc::simulate
