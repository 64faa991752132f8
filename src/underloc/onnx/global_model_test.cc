#include "underloc/onnx/global_model.h"

#include <gtest/gtest.h>

#include <filesystem>

#include "underloc/core/error.h"

namespace fs = std::filesystem;
using namespace underloc;
using namespace underloc::onnx;

namespace {
const fs::path kData = UNDERLOC_ONNX_TESTDATA;
#define NEED_TESTDATA()                                   \
  if (!fs::exists(kData / "global" / "global_mean.onnx")) \
  GTEST_SKIP() << "test models missing (" << kData << "): install python3-onnx and rebuild"
}  // namespace

TEST(GlobalPreset, KnownPresets) {
  const auto m = GlobalPreset("megaloc");
  EXPECT_EQ(m.width, 322);
  EXPECT_EQ(m.height, 322);
  EXPECT_EQ(m.dim, 8448);
  EXPECT_TRUE(m.normalize);
  const auto c = GlobalPreset("megaloc-colmap");
  EXPECT_EQ(c.width, 518);
  EXPECT_FALSE(c.normalize);
  EXPECT_EQ(GlobalPreset("megaloc-native").size_policy, "multiple");
  EXPECT_EQ(GlobalPreset("megaloc-native").multiple, 14);
  EXPECT_EQ(GlobalPreset("mixvpr").dim, 4096);
  EXPECT_EQ(GlobalPreset("mixvpr").width, 320);
  EXPECT_EQ(GlobalPreset("cricavpr").dim, 10752);
  EXPECT_EQ(GlobalPreset("cricavpr").width, 224);
  EXPECT_EQ(GlobalPreset("netvlad").dim, 4096);
  EXPECT_EQ(GlobalPreset("cosplace").dim, 0);
  EXPECT_THROW(GlobalPreset("dinov3"), OptionError);
  GlobalModelOptions o = GlobalPreset("custom");
  EXPECT_THROW(o.Check(), OptionError);  // no model, no size
  o.model_path = "m.onnx";
  EXPECT_THROW(o.Check(), OptionError);  // fixed size missing
  o.width = o.height = 64;
  o.Check();
  o.std[1] = 0;
  EXPECT_THROW(o.Check(), OptionError);
}

TEST(GlobalModel, PreprocessingIsExactAndOutputNormalised) {
  NEED_TESTDATA();
  GlobalModelOptions o = GlobalPreset("custom");
  o.model_path = (kData / "global" / "global_flatten.onnx").string();
  o.width = 8;
  o.height = 6;
  o.output_name = "features";
  o.l2_normalize = false;
  GlobalDescriptorModel m(o);
  cv::Mat img(6, 8, CV_8UC3);
  for (int y = 0; y < 6; ++y)
    for (int x = 0; x < 8; ++x) img.at<cv::Vec3b>(y, x) = cv::Vec3b(x * 10, y * 20, 200);  // BGR
  const Eigen::VectorXf v = m.Describe(img);
  ASSERT_EQ(v.size(), 144);
  // Channel 0 is R (= 200) with ImageNet mean/std; channel 2 is B (= 10 x).
  EXPECT_NEAR(v[0], (200 / 255.f - 0.485f) / 0.229f, 1e-5);
  EXPECT_NEAR(v[2 * 48 + 3], (30 / 255.f - 0.406f) / 0.225f, 1e-5);
  EXPECT_NEAR(v[48 + 8 * 2], (40 / 255.f - 0.456f) / 0.224f, 1e-5);  // G at (0, 2)
  // Same values as the tensor Preprocess() builds.
  const Tensor t = m.Preprocess(img);
  EXPECT_EQ(t.shape, (std::vector<int64_t>{1, 3, 6, 8}));
  for (int k = 0; k < 144; ++k) EXPECT_FLOAT_EQ(v[k], t.f[k]);
  // Wrong fixed size for this file is a contract error at load.
  o.width = 16;
  EXPECT_THROW(GlobalDescriptorModel bad(o), Error);
}

TEST(GlobalModel, MeanModelBgrOrderNoNormalisationAndL2) {
  NEED_TESTDATA();
  GlobalModelOptions o = GlobalPreset("custom");
  o.model_path = (kData / "global" / "global_mean.onnx").string();
  o.width = 32;
  o.height = 32;
  o.normalize = false;
  o.channel_order = "bgr";
  o.dim = 3;
  GlobalDescriptorModel m(o);
  const cv::Mat img(50, 70, CV_8UC3, cv::Scalar(0, 51, 204));  // B G R
  const Eigen::VectorXf v = m.Describe(img);
  ASSERT_EQ(v.size(), 3);
  const double n = std::sqrt(0.2 * 0.2 + 0.8 * 0.8);
  EXPECT_NEAR(v[0], 0.0, 1e-6);
  EXPECT_NEAR(v[1], 0.2 / n, 1e-5);
  EXPECT_NEAR(v[2], 0.8 / n, 1e-5);
  EXPECT_NEAR(v.norm(), 1.0, 1e-6);
  // Multiple-of-m policy resizes to the rounded native size.
  o.size_policy = "multiple";
  o.multiple = 14;
  GlobalDescriptorModel mm(o);
  EXPECT_EQ(mm.Preprocess(img).shape, (std::vector<int64_t>{1, 3, 56, 70}));
  // A declared dimension that the model does not give is a contract error.
  o.dim = 8448;
  EXPECT_THROW(GlobalDescriptorModel bad(o), Error);
}
