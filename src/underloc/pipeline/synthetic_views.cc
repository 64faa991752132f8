#include "underloc/pipeline/synthetic_views.h"

#include <cmath>
#include <cstdio>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

namespace underloc::testing {
namespace fs = std::filesystem;

cv::Mat RandomSeafloor(int seed, int w, int h) {
  cv::RNG rng(seed);  // local generator, explicit seed
  cv::Mat img(h, w, CV_8UC3, cv::Scalar(120, 140, 110));
  const int n = w * h / 560;
  for (int i = 0; i < n; ++i) {
    const cv::Point c(rng.uniform(0, w), rng.uniform(0, h));
    const cv::Scalar col(rng.uniform(0, 255), rng.uniform(0, 255), rng.uniform(0, 255));
    if (i % 3)
      cv::circle(img, c, rng.uniform(2, 14), col, cv::FILLED, cv::LINE_AA);
    else
      cv::ellipse(img, c, cv::Size(rng.uniform(3, 20), rng.uniform(2, 8)), rng.uniform(0, 180), 0,
                  360, col, cv::FILLED, cv::LINE_AA);
  }
  cv::GaussianBlur(img, img, cv::Size(0, 0), 0.8);
  return img;
}

cv::Mat RenderView(const cv::Mat& plane, const cv::Matx33d& V, cv::Size size) {
  cv::Mat out;
  cv::warpPerspective(plane, out, cv::Mat(V), size, cv::INTER_LINEAR, cv::BORDER_REFLECT);
  return out;
}

cv::Matx33d Similarity(double tx, double ty, double deg, double s) {
  const double a = deg * CV_PI / 180;
  return {s * std::cos(a), -s * std::sin(a), tx, s * std::sin(a), s * std::cos(a), ty, 0, 0, 1};
}

SyntheticSurvey WriteSyntheticSurvey(const fs::path& root, int num_db, std::vector<int> query_ids) {
  SyntheticSurvey s;
  fs::remove_all(root);
  s.db = root / "db";
  s.queries = root / "q";
  s.num_db = num_db;
  fs::create_directories(s.db);
  fs::create_directories(s.queries);
  const cv::Mat floor = RandomSeafloor(4, 300 * num_db + 600, 900);
  char nm[32];
  for (int i = 0; i < num_db; ++i) {
    std::snprintf(nm, sizeof(nm), "db_%02d.jpg", i);
    cv::imwrite((s.db / nm).string(), RenderView(floor, Similarity(-i * 300.0, -200, 0, 1)));
  }
  // Same place, rotated 30 degrees about the view centre and shifted 20 px.
  const cv::Matx33d R = Similarity(320, 240, 30, 1) * Similarity(-320 + 20, -240, 0, 1);
  for (int i : query_ids) {
    std::snprintf(nm, sizeof(nm), "q_%02d.jpg", i);
    cv::imwrite((s.queries / nm).string(),
                RenderView(floor, R * Similarity(-i * 300.0, -200, 0, 1)));
  }
  return s;
}

}  // namespace underloc::testing
