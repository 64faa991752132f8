#include "underloc/onnx/global_model.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>

#include "underloc/core/error.h"
#include "underloc/core/fs.h"
#include "underloc/onnx/model_registry.h"
#include "underloc/onnx/register.h"
#include "underloc/pipeline/query.h"
#include "underloc/pipeline/synthetic_views.h"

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

// ---- The global-descriptor stage with learned models: adapter, index, relocalizer -------------

namespace {
fs::path Tmp(const std::string& n) {
  const fs::path d = fs::path(UNDERLOC_TEST_TMP) / "onnx_global" / n;
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

GlobalOptions TinyImage(const fs::path& model) {
  GlobalOptions g;
  g.type = "custom";
  g.model.model_path = model.string();
  g.model.width = g.model.height = 64;
  return g;
}
}  // namespace

TEST(GlobalStage, AdapterTagNamesTheModelFileAndItsSha256) {
  NEED_TESTDATA();
  RegisterOnnxModels();
  const auto types = GlobalDescriptorTypes();
  for (const char* t : {"vlad", "megaloc", "mixvpr", "cosplace", "netvlad", "cricavpr", "custom"})
    EXPECT_NE(std::find(types.begin(), types.end(), t), types.end()) << t;
  const auto g = CreateGlobalDescriptor(TinyImage(kData / "global" / "tiny_image.onnx"));
  EXPECT_EQ(g->Name(), "custom");
  EXPECT_TRUE(g->UsesImage());
  EXPECT_FALSE(g->Trainable());
  const std::string sha = Sha256File(kData / "global" / "tiny_image.onnx").substr(0, 16);
  EXPECT_NE(g->Tag().find("model=tiny_image.onnx@" + sha), std::string::npos) << g->Tag();
  EXPECT_NE(g->Tag().find("64x64"), std::string::npos) << g->Tag();
  const auto g2 = CreateGlobalDescriptor(TinyImage(kData / "global" / "tiny_image_x2.onnx"));
  EXPECT_NE(g->Tag(), g2->Tag());
  PreparedImage im;
  im.bgr = cv::Mat(48, 80, CV_8UC3, cv::Scalar(10, 100, 200));
  const Eigen::VectorXf v = g->Describe(im, LocalFeatures{});
  EXPECT_EQ(v.size(), 192);
  EXPECT_NEAR(v.norm(), 1.0, 1e-5);
  // custom needs a size; a missing model file is named.
  GlobalOptions nosize = TinyImage(kData / "global" / "tiny_image.onnx");
  nosize.model.width = nosize.model.height = 0;
  EXPECT_THROW(CreateGlobalDescriptor(nosize), OptionError);
  try {
    CreateGlobalDescriptor(TinyImage(kData / "global" / "missing.onnx"));
    ADD_FAILURE() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("missing.onnx"), std::string::npos) << e.what();
  }
}

TEST(GlobalStage, PresetFindsItsFileInTheModelFolder) {
  NEED_TESTDATA();
  RegisterOnnxModels();
  GlobalOptions g;
  g.type = "mixvpr";
  g.model.model_dir = (kData / "global_models").string();
  EXPECT_EQ(ResolveGlobalModelFile(g).filename(), "mixvpr_tiny.onnx");
  const auto d = CreateGlobalDescriptor(g);
  EXPECT_EQ(d->Dim(), 4096);
  PreparedImage im;
  im.bgr = cv::Mat(480, 640, CV_8UC3, cv::Scalar(1, 2, 3));
  EXPECT_EQ(d->Describe(im, {}).size(), 4096);
  // No file of the family, or two of them: an error that says what was looked for.
  g.type = "cosplace";
  try {
    ResolveGlobalModelFile(g);
    ADD_FAILURE() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("cosplace*.onnx"), std::string::npos) << e.what();
  }
  const fs::path two = Tmp("two_models");
  fs::copy_file(kData / "global_models" / "mixvpr_tiny.onnx", two / "mixvpr_a.onnx");
  fs::copy_file(kData / "global_models" / "mixvpr_tiny.onnx", two / "mixvpr_b.onnx");
  g.type = "mixvpr";
  g.model.model_dir = two.string();
  try {
    ResolveGlobalModelFile(g);
    ADD_FAILURE() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("mixvpr_a.onnx, mixvpr_b.onnx"), std::string::npos)
        << e.what();
  }
}

TEST(GlobalStage, LearnedGlobalIndexRelocalisesAndRefusesAnotherModelFile) {
  NEED_TESTDATA();
  RegisterOnnxModels();
  const fs::path root = Tmp("index_custom");
  const auto survey = underloc::testing::WriteSyntheticSurvey(root / "survey", 6, {1, 4});
  const fs::path model = root / "models" / "tiny.onnx";
  fs::create_directories(model.parent_path());
  fs::copy_file(kData / "global" / "tiny_image.onnx", model);
  IndexOptions io;
  io.quiet = true;
  io.global = TinyImage(model);
  io.pca.dim = 4;  // PCA-whitening composes with a learned descriptor
  const auto items = ImageItemsFromFolder(survey.db);
  const auto first = Index::Build(items, root / "idx", io);
  EXPECT_EQ(first.extracted, 6);
  {
    const Index index = Index::Open(root / "idx");
    EXPECT_EQ(index.global().cols(), 4);
    EXPECT_EQ(index.tags().global, CreateGlobalDescriptor(io.global)->Tag());
    const auto m = index.manifest();
    EXPECT_EQ(m["producer"]["options"]["global"]["type"], "custom");
    EXPECT_EQ(IndexOptions::FromJson(m["producer"]["options"]).ToJson(), io.ToJson());
    // Every database image, queried as a matrix, finds itself first (global and reranked).
    QueryOptions qo;
    qo.top_k = 6;
    qo.quiet = true;
    const Relocalizer reloc(index, qo);
    for (int i = 0; i < index.size(); ++i) {
      const auto r = reloc.Query(LoadImageBgr(index.path(i)), index.key(i));
      ASSERT_TRUE(r.ok);
      EXPECT_EQ(r.candidates[0].db, i) << index.key(i);
      ASSERT_GE(r.best, 0);
      EXPECT_EQ(r.candidates[r.best].db, i);
      EXPECT_TRUE(r.accepted());
    }
    // Rotated views of places 1 and 4, reranked over the whole database.
    const auto run = reloc.Run(ImageItemsFromFolder(survey.queries));
    ASSERT_EQ(run.results.size(), 2u);
    EXPECT_EQ(index.key(run.results[0].candidates[run.results[0].best].db), "db_01.jpg");
    EXPECT_EQ(index.key(run.results[1].candidates[run.results[1].best].db), "db_04.jpg");
  }
  // A rerun finds every artefact made by the same producer from the same images: nothing redone.
  const std::string global_bin = ReadFileToString(root / "idx" / "global.bin");
  const auto again = Index::Build(items, root / "idx", io);
  EXPECT_EQ(again.reused, 6);
  EXPECT_EQ(again.skipped_stages, std::vector<std::string>{"encode"});
  EXPECT_EQ(ReadFileToString(root / "idx" / "global.bin"), global_bin);
  // Another model file under the same name: the index refuses it, naming both tags.
  fs::copy_file(kData / "global" / "tiny_image_x2.onnx", model,
                fs::copy_options::overwrite_existing);
  try {
    Index::Open(root / "idx");
    ADD_FAILURE() << "no error";
  } catch (const Error& e) {
    const std::string w = e.what();
    EXPECT_NE(w.find("was built with global descriptor"), std::string::npos) << w;
    EXPECT_NE(w.find("tiny.onnx@"), std::string::npos) << w;
  }
  EXPECT_THROW(Index::Build(items, root / "idx", io), Error);
}

TEST(GlobalStage, VladIndexRerunSkipsTrainingAndEncoding) {
  const fs::path root = Tmp("index_vlad");
  const auto survey = underloc::testing::WriteSyntheticSurvey(root / "survey", 6, {1});
  IndexOptions io;
  io.quiet = true;
  io.global.vlad.num_clusters = 16;
  const auto items = ImageItemsFromFolder(survey.db);
  Index::Build(items, root / "idx", io);
  const std::string voc = ReadFileToString(root / "idx" / "vocabulary.bin");
  const auto again = Index::Build(items, root / "idx", io);
  EXPECT_EQ(again.skipped_stages, (std::vector<std::string>{"train", "encode"}));
  EXPECT_EQ(ReadFileToString(root / "idx" / "vocabulary.bin"), voc);
  // One image fewer: another training set, so the vocabulary is trained again.
  auto fewer = items;
  fewer.pop_back();
  fs::remove(root / "idx" / "index.json");  // a resumed build of a smaller database
  const auto third = Index::Build(fewer, root / "idx", io);
  EXPECT_TRUE(third.skipped_stages.empty());
  EXPECT_EQ(Index::Open(root / "idx").size(), 5);
}
