#include "underloc/simulate/truth.h"

#include <algorithm>
#include <mutex>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "underloc/core/error.h"
#include "underloc/core/fs.h"
#include "underloc/simulate/options.h"

namespace underloc::simulate {
namespace fs = std::filesystem;

struct SurveyTruth::Cache {
  std::mutex mu;
  std::map<fs::path, cv::Mat> masks;
};

namespace {

cv::Matx33d ReadMat(const nlohmann::json& j, const std::string& what) {
  if (!j.is_array() || j.size() != 3) throw Error(what + ": expected a 3x3 matrix");
  cv::Matx33d M;
  for (int r = 0; r < 3; ++r) {
    if (!j[r].is_array() || j[r].size() != 3) throw Error(what + ": expected a 3x3 matrix");
    for (int c = 0; c < 3; ++c) M(r, c) = j[r][c].get<double>();
  }
  return M;
}

const cv::Mat& LoadMask(const SurveyTruth& t, const fs::path& path, int type = CV_8U) {
  if (!t.cache) throw Error("SurveyTruth was not made by LoadSurveyTruth");
  std::lock_guard<std::mutex> lock(t.cache->mu);
  auto it = t.cache->masks.find(path);
  if (it != t.cache->masks.end()) return it->second;
  cv::Mat m = cv::imread(path.string(), cv::IMREAD_UNCHANGED);
  if (m.empty()) throw Error("cannot read truth mask " + path.string());
  if (m.type() != type || m.size() != t.map_size)
    throw Error("truth mask " + path.string() + " is not a map-sized " +
                (type == CV_8U ? "8-bit" : "16-bit") + " image");
  return t.cache->masks.emplace(path, std::move(m)).first->second;
}

cv::Mat WarpToImage(const SurveyTruth& t, const fs::path& mask_path, const std::string& image,
                    int type = CV_8U) {
  const TruthImage& im = t.Image(image);
  const cv::Mat& mask = LoadMask(t, mask_path, type);
  cv::Mat out;
  cv::warpPerspective(mask, out, cv::Mat(im.H_map_to_image), t.image_size, cv::INTER_NEAREST,
                      cv::BORDER_CONSTANT, cv::Scalar(0));
  return out;
}

const TruthVisit& Visit(const SurveyTruth& t, int visit) {
  if (visit < 1 || visit > static_cast<int>(t.visits.size()))
    throw Error("survey " + t.root.string() + " has no visit " + std::to_string(visit) +
                " (visits 1.." + std::to_string(t.visits.size()) + ")");
  return t.visits[visit - 1];
}

}  // namespace

const TruthImage& SurveyTruth::Image(const std::string& name_or_path) const {
  auto it = by_name.find(name_or_path);
  if (it == by_name.end()) {
    std::error_code ec;
    const fs::path p = fs::weakly_canonical(fs::absolute(name_or_path), ec);
    const fs::path r = fs::weakly_canonical(fs::absolute(root), ec);
    if (!ec) it = by_name.find(p.lexically_relative(r).generic_string());
  }
  if (it == by_name.end())
    throw Error("image '" + name_or_path + "' is not in the simulated survey " + root.string());
  return images[it->second];
}

std::vector<const TruthImage*> SurveyTruth::VisitImages(int visit) const {
  std::vector<const TruthImage*> out;
  for (const auto& im : images)
    if (im.visit == visit) out.push_back(&im);
  return out;
}

SurveyTruth LoadSurveyTruth(const fs::path& dir) {
  SurveyTruth t;
  t.root = dir;
  t.cache = std::make_shared<SurveyTruth::Cache>();
  const fs::path mpath = dir / "truth" / "manifest.json";
  const fs::path hpath = dir / "truth" / "homographies.json";
  t.manifest = ReadJsonFile(mpath);
  const nlohmann::json hom = ReadJsonFile(hpath);
  for (const auto& [path, j] : {std::pair{mpath, t.manifest}, std::pair{hpath, hom}}) {
    if (j.value("schema", "") != kTruthSchema)
      throw Error(path.string() + ": schema '" + j.value("schema", "") + "' is not " +
                  kTruthSchema);
  }
  try {
    const auto& m = t.manifest.at("map");
    t.metres_to_map = ReadMat(m.at("metres_to_map"), mpath.string() + " map.metres_to_map");
    t.metres_per_px = m.at("metres_per_px").get<double>();
    t.map_size = {m.at("width_px").get<int>(), m.at("height_px").get<int>()};
    const auto& c = t.manifest.at("camera");
    t.image_size = {c.at("width_px").get<int>(), c.at("height_px").get<int>()};
    t.K = ReadMat(c.at("K"), mpath.string() + " camera.K");
    if (c.contains("distortion_k1_k2_p1_p2_k3")) {
      const auto& d = c.at("distortion_k1_k2_p1_p2_k3");
      if (!d.is_array() || d.size() != 5)
        throw Error(mpath.string() + " camera.distortion_k1_k2_p1_p2_k3: expected 5 numbers");
      for (int i = 0; i < 5; ++i) t.distortion[i] = d[i].get<double>();
    }
    for (const auto& v : t.manifest.at("visits")) {
      TruthVisit tv;
      tv.visit = v.at("visit").get<int>();
      tv.folder = dir / v.at("folder").get<std::string>();
      tv.change_mask = dir / v.at("change_mask").get<std::string>();
      tv.labels = dir / v.at("labels").get<std::string>();
      if (v.contains("objects")) tv.objects = dir / v.at("objects").get<std::string>();
      t.visits.push_back(tv);
    }
  } catch (const nlohmann::json::exception& e) {
    throw Error(mpath.string() + ": malformed manifest: " + e.what());
  }
  std::sort(t.visits.begin(), t.visits.end(),
            [](const auto& a, const auto& b) { return a.visit < b.visit; });
  for (const auto& [name, j] : hom.at("images").items()) {
    try {
      TruthImage im;
      im.name = name;
      im.path = dir / name;
      im.visit = j.at("visit").get<int>();
      im.index = j.at("index").get<int>();
      im.ts_ns = j.at("ts_ns").get<std::int64_t>();
      im.position_m = {j.at("position_m").at(0).get<double>(),
                       j.at("position_m").at(1).get<double>()};
      im.altitude_m = j.at("altitude_m").get<double>();
      im.heading_deg = j.at("heading_deg").get<double>();
      im.nav_position_m = {j.at("nav_position_m").at(0).get<double>(),
                           j.at("nav_position_m").at(1).get<double>()};
      im.H_map_to_image = ReadMat(j.at("H_map_to_image"), hpath.string() + " " + name);
      t.images.push_back(im);
    } catch (const nlohmann::json::exception& e) {
      throw Error(hpath.string() + ": malformed entry '" + name + "': " + e.what());
    }
  }
  std::sort(t.images.begin(), t.images.end(), [](const auto& a, const auto& b) {
    return a.visit != b.visit ? a.visit < b.visit : a.index < b.index;
  });
  for (size_t i = 0; i < t.images.size(); ++i) t.by_name[t.images[i].name] = i;
  return t;
}

cv::Point2d ApplyHomography(const cv::Matx33d& H, cv::Point2d p) {
  const cv::Vec3d q = H * cv::Vec3d(p.x, p.y, 1);
  return {q[0] / q[2], q[1] / q[2]};
}

cv::Matx33d TrueHomography(const SurveyTruth& truth, const std::string& image_a,
                           const std::string& image_b) {
  const TruthImage& a = truth.Image(image_a);
  const TruthImage& b = truth.Image(image_b);
  cv::Matx33d H = b.H_map_to_image * a.H_map_to_image.inv();
  if (std::abs(H(2, 2)) > 1e-12) H *= 1.0 / H(2, 2);
  return H;
}

cv::Mat TrueChangeMaskInImage(const SurveyTruth& truth, const std::string& image, int visit) {
  return WarpToImage(truth, Visit(truth, visit).change_mask, image);
}

cv::Mat TrueLabelsInImage(const SurveyTruth& truth, const std::string& image, int visit) {
  return WarpToImage(truth, Visit(truth, visit).labels, image);
}

cv::Mat TrueObjectsInImage(const SurveyTruth& truth, const std::string& image, int visit) {
  const TruthVisit& v = Visit(truth, visit);
  if (v.objects.empty())
    throw Error("survey " + truth.root.string() + " has no object ids for visit " +
                std::to_string(visit) + " (simulated by an older UnderLoc; simulate it again)");
  return WarpToImage(truth, v.objects, image, CV_16U);
}

}  // namespace underloc::simulate
