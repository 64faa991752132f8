// Uses the installed UnderLoc library like an outside program: registers a synthetic image with a
// known warp of itself, builds a small index of synthetic images and relocalises a warped copy of
// one of them. Exits non-zero with a message when a result is wrong.
// Usage: underloc_consumer WORK_DIR   (created; images and the index are written there)
#include <underloc/underloc.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <iostream>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <string>
#include <vector>

namespace fs = std::filesystem;

namespace {

int failures = 0;

void Check(bool ok, const std::string& what) {
  std::cout << (ok ? "ok:   " : "FAIL: ") << what << "\n";
  if (!ok) ++failures;
}

// A textured image, different for every seed: random ellipses and rectangles of random colours
// on a random background, lightly blurred (many distinct blobs and corners for SIFT).
cv::Mat SyntheticImage(int seed, cv::Size size = {640, 480}) {
  cv::RNG rng(static_cast<uint64_t>(seed) * 7919 + 17);
  cv::Mat img(size, CV_8UC3,
              cv::Scalar(rng.uniform(40, 200), rng.uniform(40, 200), rng.uniform(40, 200)));
  auto colour = [&] {
    return cv::Scalar(rng.uniform(0, 256), rng.uniform(0, 256), rng.uniform(0, 256));
  };
  for (int i = 0; i < 400; ++i) {
    const cv::Point c(rng.uniform(0, size.width), rng.uniform(0, size.height));
    if (i % 2 == 0) {
      cv::ellipse(img, c, cv::Size(rng.uniform(3, 30), rng.uniform(3, 30)), rng.uniform(0, 180), 0,
                  360, colour(), cv::FILLED, cv::LINE_AA);
    } else {
      const cv::Point d(c.x + rng.uniform(-40, 40), c.y + rng.uniform(-40, 40));
      cv::rectangle(img, c, d, colour(), cv::FILLED, cv::LINE_AA);
    }
  }
  cv::GaussianBlur(img, img, cv::Size(0, 0), 1.0);
  return img;
}

// A moderate perspective warp (scale, rotation, shift, tilt) of a 640x480 image.
cv::Matx33d KnownWarp() { return {0.92, 0.10, 25.0, -0.08, 0.95, 30.0, 6e-5, -4e-5, 1.0}; }

cv::Point2d Apply(const cv::Matx33d& H, cv::Point2d p) {
  const cv::Vec3d q = H * cv::Vec3d(p.x, p.y, 1.0);
  return {q[0] / q[2], q[1] / q[2]};
}

// Mean distance between where two homographies send the image corners, pixels.
double CornerError(const cv::Matx33d& H, const cv::Matx33d& truth, cv::Size size) {
  const std::vector<cv::Point2d> corners = {
      {0, 0}, {size.width - 1.0, 0}, {size.width - 1.0, size.height - 1.0}, {0, size.height - 1.0}};
  double sum = 0;
  for (const auto& c : corners) sum += cv::norm(Apply(H, c) - Apply(truth, c));
  return sum / corners.size();
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) {
    std::cerr << "usage: underloc_consumer WORK_DIR\n";
    return 2;
  }
  const fs::path work = argv[1];
  fs::create_directories(work / "db");
  std::cout << "UnderLoc " << underloc::Version() << ", learned models "
            << (underloc::HasLearnedModels() ? "yes" : "no") << "\n";

  try {
    // The learned models are registered by the library itself (no Initialize() call here).
    const auto types = underloc::FeatureExtractorTypes();
    const bool have_xfeat = std::find(types.begin(), types.end(), "xfeat") != types.end();
    Check(underloc::HasLearnedModels() == bool(UNDERLOC_EXPECT_LEARNED_MODELS),
          "HasLearnedModels() matches the package's UnderLoc_HAS_LEARNED_MODELS");
    Check(have_xfeat == underloc::HasLearnedModels(),
          "learned features selectable exactly when the library has them");

    // 1. Pairwise registration against a known homography (H maps a pixel of a to b).
    const cv::Mat a = SyntheticImage(1);
    cv::Mat b;
    cv::warpPerspective(a, b, KnownWarp(), a.size());
    // A named options object: with the default argument's temporary, GCC 12 at -O3 reports a
    // false -Wmaybe-uninitialized in its std::string members' destructors.
    const underloc::RegisterOptions register_options;
    const underloc::Registration reg = underloc::RegisterImages(a, b, register_options);
    const double reg_error = CornerError(reg.H, KnownWarp(), a.size());
    std::cout << "register: " << reg.num_inliers << " inliers of " << reg.num_matches
              << " matches, reprojection error " << reg.reprojection_error_px
              << " px, corner error " << reg_error << " px\n";
    Check(reg.accepted, "synthetic pair accepted" + (reg.accepted ? "" : " (" + reg.reason + ")"));
    Check(reg_error < 1.0, "H within 1 px of the known homography at the corners");

    // 2. A small index of distinct synthetic images, and a query: a warped copy of one of them.
    for (int i = 0; i < 5; ++i)
      cv::imwrite((work / "db" / ("img_" + std::to_string(i) + ".png")).string(),
                  SyntheticImage(10 + i));
    underloc::IndexOptions index_options;
    index_options.features.max_keypoints = 1024;
    index_options.global.vlad.num_clusters = 16;
    index_options.quiet = true;
    const auto summary = underloc::Index::Build(underloc::ImageItemsFromFolder(work / "db"),
                                                work / "index", index_options);
    Check(summary.total == 5 && summary.failed == 0, "index built from 5 images");
    const underloc::Index index = underloc::Index::Open(work / "index");
    Check(index.size() == 5, "index opened with 5 images");

    underloc::QueryOptions query_options;
    query_options.top_k = 3;
    query_options.quiet = true;
    const underloc::Relocalizer relocalizer(index, query_options);
    cv::Mat query;
    cv::warpPerspective(SyntheticImage(12), query, KnownWarp(), a.size());
    const underloc::QueryResult result = relocalizer.Query(query, "query");
    Check(result.best >= 0 && index.key(result.candidates[result.best].db) == "img_2.png",
          "the query's best match is img_2.png");
    Check(result.accepted(), "the best match is accepted");
    if (result.best >= 0) {
      // The query is the database image warped by KnownWarp: H (query -> database) is its inverse.
      const double q_error =
          CornerError(result.candidates[result.best].registration.H, KnownWarp().inv(), a.size());
      std::cout << "query: corner error " << q_error << " px\n";
      Check(q_error < 1.5, "query H within 1.5 px of the inverse warp at the corners");
    }

    // 3. Errors are underloc::Error with a message naming the item.
    try {
      (void)underloc::Index::Open(work / "db");
      Check(false, "opening a folder that is no index throws");
    } catch (const underloc::Error& e) {
      Check(std::string(e.what()).find("db") != std::string::npos,
            std::string("opening a folder that is no index throws: ") + e.what());
    }
  } catch (const std::exception& e) {
    std::cout << "FAIL: unexpected exception: " << e.what() << "\n";
    return 1;
  }
  std::cout << (failures ? "FAILED" : "PASSED") << "\n";
  return failures ? 1 : 0;
}
