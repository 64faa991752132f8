// Writes the seed corpus of every fuzz target: make_seeds OUT_DIR → OUT_DIR/<target>/seed_*.
//
// Binary artefacts (.ulf, index.json, global.bin, vocabulary.bin, pca.bin) come from a real index
// that this program builds of a small synthetic survey (pipeline/synthetic_views.h), so the seeds
// always have the current formats; the index itself is kept in OUT_DIR/index-fixture for the
// index_json target. Text formats are the readers' test fixtures in a few variants, images are
// encoded here. ONNX seeds are written by scripts/run-fuzzers.sh with the onnx tests' generator.
#include <filesystem>
#include <iostream>
#include <opencv2/imgcodecs.hpp>
#include <string>
#include <vector>

#include "fuzz/fuzz_support.h"
#include "underloc/core/fs.h"
#include "underloc/pipeline/index.h"
#include "underloc/pipeline/synthetic_views.h"
#include "underloc/simulate/options.h"

namespace fs = std::filesystem;

namespace {

void Seed(const fs::path& out, const std::string& target, const std::vector<std::string>& seeds) {
  fs::create_directories(out / target);
  for (std::size_t i = 0; i < seeds.size(); ++i)
    underloc::fuzz::WriteBytes(out / target / ("seed_" + std::to_string(i)), seeds[i]);
}

std::string Files(const std::vector<std::string>& parts) {
  std::string s;
  for (std::size_t i = 0; i < parts.size(); ++i) {
    if (i > 0) s += underloc::fuzz::kFileSeparator;
    s += parts[i];
  }
  return s;
}

std::string Png(const cv::Mat& m, const char* ext = ".png") {
  std::vector<uchar> buf;
  cv::imencode(ext, m, buf);
  return {buf.begin(), buf.end()};
}

const char* kRgbCsv = "ts_rgb_0 (ns),path_rgb_0\n1000000000,rgb_0/a.png\n2000000000,rgb_0/b.png\n";
const char* kGroundtruthCsv =
    "ts (ns),tx (m),ty (m),tz (m),qx,qy,qz,qw\n1000000000,1.5,2.5,-30,0,0,0,1\n"
    "2004000000,3,4,-31,0,0,0,1\n";
const char* kCalibrationYaml =
    "%YAML 1.2\n---\ncameras:\n"
    "  - cam_name: rgb_0\n    cam_type: rgb\n    cam_model: pinhole\n"
    "    focal_length: [500.0, 501.0]\n    principal_point: [320.0, 240.0]\n"
    "    distortion_type: radtan4\n"
    "    distortion_coefficients: [-0.1, 0.01, 0.001, 0.002]\n"
    "    image_dimension: [640, 480]\n    fps: 1.0\n";
const char* kCalibrationOpenCv =
    "%YAML:1.0\n\nCamera.fx: 400.5\nCamera.fy: 401.5\nCamera.cx: 319.5\n"
    "Camera.cy: 239.5\nCamera.k1: -0.2\nCamera.k2: 0.05\nCamera.p1: 0.0\n"
    "Camera.p2: 0.0\nCamera.k3: 0.0\nCamera.w: 640\nCamera.h: 480\nCamera.fps: 2\n";
const char* kRgbTxt = "# timestamp filename\n1.000000 rgb/0001.png\n2.5 rgb/0002.png\n";
const char* kGroundtruthTxt =
    "# ts tx ty tz qx qy qz qw\n1.0 10 20 30 0 0 0 1\n2.500001 11 21 31 0 0 0 1\n";
const char* kSquidle =
    "\xEF\xBB\xBFid,path_best,timestamp_start,pose.lat,pose.lon,pose.alt,pose.dep,"
    "deployment.key\r\n"
    "1,imgs/img1.jpg,2018-07-18 03:12:45.5,26.6361,127.8653,2.1,37.2,\"ssk18-01, \"\"A\"\"\"\r\n"
    "2,imgs/img3.jpg,2018-07-18 03:12:46,,127.8653,2.0,37.0,ssk18-01\r\n"
    "4,imgs/img5.jpg,2018-07-18 03:12:48,26.6362,127.8654,2.0,-3.5,ssk18-01\r\n"
    "7,\"https://squidle.org/api/media/img2.jpg?sig=a,b\",2018-07-18T03:12:40Z,26.6360,"
    "127.8652,,36.9,\"x, y\"\r\n"
    "8,imgs/img6.jpg,18/07/2018,26.6360,127.8652,2.0,36.9,ssk18-01\r\n";

}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) {
    std::cerr << "usage: make_seeds OUT_DIR\n";
    return 2;
  }
  const fs::path out = argv[1];
  fs::create_directories(out);

  Seed(out, "csv",
       {"a,b,c\n1,2,3\n", "\xEF\xBB\xBFx,\"y, z\"\r\n\"1\"\"\",\"2\n3\"\r\n", kSquidle, kRgbTxt,
        "name,east,north\nimg.jpg,1e3,-2.5\nimg2.jpg,nan,inf\n"});
  Seed(out, "squidle", {kSquidle, "path_best,pose.lat,pose.lon\na.jpg,-33.8,151.2\n"});
  Seed(out, "vslamlab",
       {Files({kRgbCsv, kGroundtruthCsv, kCalibrationYaml, "0"}),
        Files({kRgbTxt, kGroundtruthTxt, kCalibrationOpenCv, "1"}),
        Files({kRgbTxt, "ts,tx,ty,tz,qx,qy,qz,qw\r\n1.0,7,8,9,0,0,0,1\r\n", "", "2"})});
  Seed(out, "calibration", {kCalibrationYaml, kCalibrationOpenCv});
  Seed(out, "colmap",
       {Files({"# Camera list\n1 RADIAL 1920 1080 1424.9 960 540 -0.0912 0.1131\n",
               "# Image list\n1 1 0 0 0 1 2 3 1 2015/images/q.jpg\n10 20 1 30 2\n"
               "2 0.7071067811865476 0 0 0.7071067811865476 1 0 0 1 2016/images/d.jpg\n\n"}),
        Files({"1 PINHOLE 640 480 500 500 320 240\n2 OPENCV 640 480 500 500 320 240 0.1 0 0 0\n",
               "1 1 0 0 0 0 0 0 2 a.jpg\n\n"})});
  Seed(out, "homography",
       {"1 0 0\n0 1 0\n0 0 1\n", "0.87 -0.06 12.5; 0.1 0.9 -3; 1e-5 2e-5 1\n",
        "{\"H\": [1, 0, 5, 0, 1, 7, 0, 0, 1]}", "{\"H\": [[1, 0, 5], [0, 1, 7], [0, 0, 1]]}",
        "{\"pairs\": [{\"query\": \"q.jpg\", \"H\": [1, 0, 0, 0, 1, 0, 0, 0, 1]}]}"});

  std::vector<std::string> sim;
  for (const std::string& preset : underloc::simulate::PresetNames())
    sim.push_back("preset: " + preset + "\n" +
                  underloc::simulate::ToJson(underloc::simulate::PresetOptions(preset)).dump(1));
  sim.push_back("preset: easy\nsite: {size_m: 20}\ncamera.k1: -0.2\noptics:\n  turbidity: 0.5\n");
  Seed(out, "simulator_options", sim);

  // Mask kinds: first byte % 3 (binary, instance, labels), (first byte >> 2) % 4 the extension.
  cv::Mat binary(24, 32, CV_8U, cv::Scalar(0)), ids(24, 32, CV_16U, cv::Scalar(0));
  binary(cv::Rect(4, 4, 10, 8)).setTo(255);
  ids(cv::Rect(2, 2, 8, 8)).setTo(1);
  ids(cv::Rect(12, 10, 8, 8)).setTo(2);
  cv::Mat colours(24, 32, CV_8UC3, cv::Scalar(0, 0, 0));
  colours(cv::Rect(0, 0, 16, 24)).setTo(cv::Scalar(0, 0, 255));
  Seed(out, "mask",
       {std::string(1, '\x00') + Png(binary), std::string(1, '\x01') + Png(ids),
        std::string(1, '\x02') + Png(colours), std::string(1, '\x05') + Png(ids, ".tiff"),
        std::string(1, '\x08') + Png(binary, ".pgm"),
        std::string(1, '\x0e') + Png(colours, ".jpg")});

  // A real index: its artefacts are the binary seeds, the folder the index_json target's fixture.
  const fs::path work = out / "index-work";
  const auto survey = underloc::testing::WriteSyntheticSurvey(work / "survey", 6, {});
  underloc::IndexOptions options;
  options.features.max_keypoints = 300;
  options.global.vlad.num_clusters = 4;
  options.pca.dim = 3;
  options.threads = 1;
  options.quiet = true;
  const fs::path index = out / "index-fixture";
  fs::remove_all(index);
  (void)underloc::Index::Build(underloc::ImageItemsFromFolder(survey.db), index, options);
  Seed(out, "index_json", {underloc::ReadFileToString(index / "index.json")});
  std::vector<std::string> ulf;
  for (const auto& e : fs::directory_iterator(index / "features"))
    if (ulf.size() < 2) ulf.push_back(underloc::ReadFileToString(e.path()));
  Seed(out, "ulf", ulf);
  Seed(out, "matrix",
       {underloc::ReadFileToString(index / "global.bin"),
        underloc::ReadFileToString(index / "vocabulary.bin"),
        underloc::ReadFileToString(index / "pca.bin")});
  fs::remove_all(work);
  std::cout << "seeds written to " << out.string() << "\n";
  return 0;
}
