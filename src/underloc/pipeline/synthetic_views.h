#pragma once
// Test support: a random textured plane and exact homography views of it, for tests that need
// images with known geometry but no data files.
#include <filesystem>
#include <opencv2/core.hpp>
#include <string>

namespace underloc::testing {

// A w x h BGR image of random blobs (seeded, deterministic).
cv::Mat RandomSeafloor(int seed, int w = 1400, int h = 1000);
// Renders the view whose pixel p shows plane pixel V^-1 p (V maps plane -> view).
cv::Mat RenderView(const cv::Mat& plane, const cv::Matx33d& V, cv::Size size = {640, 480});
// Rotation by `deg` and scale s, then translation (tx, ty).
cv::Matx33d Similarity(double tx, double ty, double deg, double s);

struct SyntheticSurvey {
  std::filesystem::path db, queries;
  int num_db = 0;
};
// Writes `num_db` database views along a strip (db_XX.jpg) and queries q_XX.jpg for `query_ids`,
// each query a 30-degree rotated view of database place XX. Removes `root` first.
SyntheticSurvey WriteSyntheticSurvey(const std::filesystem::path& root, int num_db = 8,
                                     std::vector<int> query_ids = {1, 4, 6});

}  // namespace underloc::testing
