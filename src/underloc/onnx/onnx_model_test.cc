#include "underloc/onnx/onnx_model.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <thread>

#include "underloc/core/error.h"
#include "underloc/onnx/xfeat.h"

namespace fs = std::filesystem;
using namespace underloc;
using namespace underloc::onnx;

namespace {
const fs::path kData = UNDERLOC_ONNX_TESTDATA;

#define NEED_TESTDATA()                    \
  if (!fs::exists(kData / "add_one.onnx")) \
  GTEST_SKIP() << "test models missing (" << kData << "): install python3-onnx and rebuild"

ModelContract AddOneContract() {
  return {"add-one test model",
          {{"x", ElementType::kFloat32, {2, -1}}},
          {{"y", ElementType::kFloat32, {2, -1}}, {"z", ElementType::kFloat32, {2, -1}}}};
}

std::string ErrorOf(const std::function<void()>& f) {
  try {
    f();
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}
}  // namespace

TEST(OnnxModel, RunsAndReturnsOutputsInContractOrder) {
  NEED_TESTDATA();
  ModelContract c = AddOneContract();
  std::swap(c.outputs[0], c.outputs[1]);  // ask for z first
  OnnxModel m(kData / "add_one.onnx", c);
  const auto out = m.Run({Tensor::Float({2, 3}, {0, 1, 2, 3, 4, 5})});
  ASSERT_EQ(out.size(), 2u);
  EXPECT_EQ(out[0].shape, (std::vector<int64_t>{2, 3}));
  EXPECT_EQ(out[0].f, (std::vector<float>{0, 2, 4, 6, 8, 10}));
  EXPECT_EQ(out[1].f, (std::vector<float>{1, 2, 3, 4, 5, 6}));
  EXPECT_EQ(m.graph_inputs().size(), 1u);
  EXPECT_EQ(m.graph_inputs()[0].dims, (std::vector<int64_t>{2, -1}));
}

TEST(OnnxModel, ContractMayUseSubsetOfOutputs) {
  NEED_TESTDATA();
  ModelContract c = AddOneContract();
  c.outputs.pop_back();
  OnnxModel m(kData / "add_one.onnx", c);
  EXPECT_EQ(m.Run({Tensor::Float({2, 1}, {5, 6})})[0].f, (std::vector<float>{6, 7}));
}

TEST(OnnxModel, ThreadsAndConcurrentRuns) {
  NEED_TESTDATA();
  SessionOptions so;
  so.threads = 1;
  const OnnxModel m(kData / "add_one.onnx", AddOneContract(), so);
  std::vector<std::thread> ts;
  std::vector<float> got(4);
  for (int t = 0; t < 4; ++t)
    ts.emplace_back([&, t] { got[t] = m.Run({Tensor::Float({2, 1}, {float(t), 0})})[0].f[0]; });
  for (auto& t : ts) t.join();
  for (int t = 0; t < 4; ++t) EXPECT_EQ(got[t], t + 1.f);
}

TEST(OnnxModel, ContractErrorsNameFileWhatItHasAndWhatWasExpected) {
  NEED_TESTDATA();
  ModelContract c = AddOneContract();
  c.inputs[0].name = "input";
  std::string e = ErrorOf([&] { OnnxModel m(kData / "add_one.onnx", c); });
  EXPECT_NE(e.find("add_one.onnx"), std::string::npos) << e;
  EXPECT_NE(e.find("no input named 'input'"), std::string::npos) << e;
  EXPECT_NE(e.find("unexpected input 'x'"), std::string::npos) << e;
  EXPECT_NE(e.find("x float32 [2, -1]"), std::string::npos) << e;  // what the file has

  c = AddOneContract();
  c.inputs[0].dims = {2, -1, 1};
  e = ErrorOf([&] { OnnxModel m(kData / "add_one.onnx", c); });
  EXPECT_NE(e.find("has rank 2 [2, -1], expected rank 3 [2, -1, 1]"), std::string::npos) << e;

  c = AddOneContract();
  c.inputs[0].dims = {3, -1};
  e = ErrorOf([&] { OnnxModel m(kData / "add_one.onnx", c); });
  EXPECT_NE(e.find("has dimensions [2, -1], expected [3, -1]"), std::string::npos) << e;

  c = AddOneContract();
  c.outputs[0].type = ElementType::kInt64;
  e = ErrorOf([&] { OnnxModel m(kData / "add_one.onnx", c); });
  EXPECT_NE(e.find("output 'y' is float32, expected int64"), std::string::npos) << e;

  c = AddOneContract();
  c.outputs.push_back({"w", ElementType::kFloat32, {-1}});
  e = ErrorOf([&] { OnnxModel m(kData / "add_one.onnx", c); });
  EXPECT_NE(e.find("no output named 'w'"), std::string::npos) << e;
}

TEST(OnnxModel, RunChecksFedTensors) {
  NEED_TESTDATA();
  const OnnxModel m(kData / "add_one.onnx", AddOneContract());
  EXPECT_THROW(m.Run({}), Error);
  EXPECT_THROW(m.Run({Tensor::Float({3, 1}, {1, 2, 3})}), Error);  // fixed dim 2
  EXPECT_THROW(m.Run({Tensor::Float({2, 2}, {1, 2, 3})}), Error);  // data != shape
  EXPECT_THROW(m.Run({Tensor::Int64({2, 1}, {1, 2})}), Error);     // dtype
}

TEST(OnnxModel, MissingOrCorruptFile) {
  std::string e = ErrorOf([] { OnnxModel m("/nonexistent/model.onnx", AddOneContract()); });
  EXPECT_NE(e.find("/nonexistent/model.onnx"), std::string::npos) << e;
  const fs::path dir = fs::path(UNDERLOC_TEST_TMP) / "onnx";
  fs::create_directories(dir);
  { std::ofstream(dir / "garbage.onnx") << "not a model"; }
  e = ErrorOf([&] { OnnxModel m(dir / "garbage.onnx", AddOneContract()); });
  EXPECT_NE(e.find("cannot load ONNX model"), std::string::npos) << e;
  EXPECT_NE(e.find("garbage.onnx"), std::string::npos) << e;
}

TEST(SessionOptions, Check) {
  SessionOptions o;
  o.Check();
  o.threads = 0;
  EXPECT_THROW(o.Check(), OptionError);
  o.threads = 2;
  o.provider = "tpu";
  EXPECT_THROW(o.Check(), OptionError);
  o.provider = "cuda";
  if (!CudaCompiledIn()) {
    EXPECT_THROW(o.Check(), OptionError);
  }
  EXPECT_FALSE(RuntimeVersion().empty());
}

TEST(XFeatContract, WrongChannelCountGivesClearError) {
  NEED_TESTDATA();
  XFeatOptions o;
  o.model_path = (kData / "bad" / "xfeat_wrong_channels.onnx").string();
  const std::string e = ErrorOf([&] { XFeatExtractor x(o); });
  EXPECT_NE(e.find("xfeat_wrong_channels.onnx"), std::string::npos) << e;
  EXPECT_NE(e.find("XFeat extractor"), std::string::npos) << e;
  EXPECT_NE(e.find("has dimensions [1, 1, 64, 40], expected [1, 3, -1, -1]"), std::string::npos)
      << e;
}

TEST(LighterGlueContract, WrongNameRankDtypeGiveClearErrors) {
  NEED_TESTDATA();
  LighterGlueOptions o;
  o.model_path = (kData / "bad" / "lighterglue_wrong_name.onnx").string();
  std::string e = ErrorOf([&] { LighterGlueMatcher m(o); });
  EXPECT_NE(e.find("no input named 'kpts0'"), std::string::npos) << e;
  EXPECT_NE(e.find("unexpected input 'keypoints0'"), std::string::npos) << e;
  o.model_path = (kData / "bad" / "lighterglue_wrong_rank.onnx").string();
  e = ErrorOf([&] { LighterGlueMatcher m(o); });
  EXPECT_NE(e.find("input 'kpts0' has rank 2"), std::string::npos) << e;
  o.model_path = (kData / "bad" / "lighterglue_wrong_dtype.onnx").string();
  e = ErrorOf([&] { LighterGlueMatcher m(o); });
  EXPECT_NE(e.find("input 'kpts0' is int64, expected float32"), std::string::npos) << e;
}
