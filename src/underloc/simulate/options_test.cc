#include "underloc/simulate/options.h"

#include <gtest/gtest.h>

#include <algorithm>

#include "underloc/core/error.h"

namespace underloc::simulate {
namespace {

std::string CheckMessage(const SimulatorOptions& o) {
  try {
    o.Check();
  } catch (const OptionError& e) {
    return e.what();
  }
  return "";
}

TEST(SimulatorOptions, DefaultsAndPresetsAreValid) {
  EXPECT_NO_THROW(SimulatorOptions().Check());
  for (const auto& name : PresetNames()) {
    SCOPED_TRACE(name);
    const SimulatorOptions o = PresetOptions(name);
    EXPECT_EQ(o.preset, name);
    EXPECT_NO_THROW(o.Check());
  }
}

TEST(SimulatorOptions, PresetsDiffer) {
  const auto easy = PresetOptions("easy"), hard = PresetOptions("hard");
  const auto def = PresetOptions("default"), typhoon = PresetOptions("typhoon");
  EXPECT_LT(easy.survey.revisit_heading_change_deg, def.survey.revisit_heading_change_deg);
  EXPECT_LT(def.optics.turbidity, hard.optics.turbidity);
  EXPECT_LT(def.optics.motion_blur_px, hard.optics.motion_blur_px);
  EXPECT_EQ(hard.survey.overlap, Overlap::kPartial);
  EXPECT_GT(typhoon.change.remove_prob, def.change.remove_prob);
}

TEST(SimulatorOptions, UnknownPresetNamesTheAllowedOnes) {
  try {
    PresetOptions("stormy");
    FAIL() << "no throw";
  } catch (const OptionError& e) {
    EXPECT_NE(std::string(e.what()).find("stormy"), std::string::npos);
    EXPECT_NE(std::string(e.what()).find("typhoon"), std::string::npos);
  }
}

TEST(SimulatorOptions, InvalidValueNamesKeyAndRange) {
  SimulatorOptions o;
  ApplyYaml(o, "optics:\n  turbidity: -1\n", "test.yaml");
  const std::string msg = CheckMessage(o);
  EXPECT_NE(msg.find("optics.turbidity"), std::string::npos) << msg;
  EXPECT_NE(msg.find("[0, 20]"), std::string::npos) << msg;

  SimulatorOptions v;
  v.site.visits = 5;
  const std::string vm = CheckMessage(v);
  EXPECT_NE(vm.find("site.visits"), std::string::npos) << vm;
  EXPECT_NE(vm.find("[1, 4]"), std::string::npos) << vm;

  SimulatorOptions f;
  f.output.image_format = "tiff";
  EXPECT_NE(CheckMessage(f).find("output.image_format"), std::string::npos);

  SimulatorOptions r;
  r.seafloor.colony_radius_max_m = 0.01;  // below the minimum radius
  EXPECT_NE(CheckMessage(r).find("seafloor.colony_radius_max_m"), std::string::npos);
}

TEST(SimulatorOptions, UnknownKeysAreNamed) {
  SimulatorOptions o;
  try {
    ApplyYaml(o, "optics: {turbidty: 2}\nsite: {size_m: 3, colour: red}\n", "my.yaml");
    FAIL() << "no throw";
  } catch (const OptionError& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("optics.turbidty"), std::string::npos) << msg;
    EXPECT_NE(msg.find("site.colour"), std::string::npos) << msg;
    EXPECT_NE(msg.find("my.yaml"), std::string::npos) << msg;
  }
}

TEST(SimulatorOptions, BadTypeNamesKey) {
  SimulatorOptions o;
  try {
    ApplyYaml(o, "site: {visits: many}\n", "t.yaml");
    FAIL() << "no throw";
  } catch (const OptionError& e) {
    EXPECT_NE(std::string(e.what()).find("site.visits"), std::string::npos) << e.what();
  }
  EXPECT_THROW(ApplyYaml(o, "survey: {pattern: zigzag}\n", "t.yaml"), OptionError);
  EXPECT_THROW(ApplyYaml(o, "optics: {attenuation_per_m_rgb: [1, 2]}\n", "t.yaml"), OptionError);
  EXPECT_THROW(ApplyYaml(o, "[1, 2]\n", "t.yaml"), OptionError);
  EXPECT_THROW(ApplyYaml(o, "site: {size_m: [\n", "t.yaml"), OptionError);
}

TEST(SimulatorOptions, YamlNestedAndDottedKeys) {
  SimulatorOptions o;
  ApplyYaml(o,
            "seed: 7\nsite: {size_m: 20, visits: 3}\nsurvey.pattern: spiral\n"
            "survey: {overlap: crossing}\noptics: {attenuation_per_m_rgb: [0.5, 0.1, 0.05]}\n",
            "t.yaml");
  EXPECT_EQ(o.seed, 7u);
  EXPECT_EQ(o.site.size_m, 20);
  EXPECT_EQ(o.site.visits, 3);
  EXPECT_EQ(o.survey.pattern, Pattern::kSpiral);
  EXPECT_EQ(o.survey.overlap, Overlap::kCrossing);
  EXPECT_EQ(o.optics.attenuation_per_m_rgb[0], 0.5);
  ApplyYaml(o, "camera: {k1: -0.2, p1: 0.001}\ncamera.k3: 0.05\ncamera.k2: 1e-2\n", "t.yaml");
  EXPECT_EQ(o.camera.k1, -0.2);
  EXPECT_EQ(o.camera.k2, 0.01);
  EXPECT_EQ(o.camera.p1, 0.001);
  EXPECT_EQ(o.camera.p2, 0.0);
  EXPECT_EQ(o.camera.k3, 0.05);
  EXPECT_THROW(ApplyYaml(o, "camera: {k1: strong}\n", "t.yaml"), OptionError);
}

TEST(SimulatorOptions, DistortionDefaultsToNoneAndIsChecked) {
  const SimulatorOptions d;
  EXPECT_EQ(d.camera.k1, 0.0);
  EXPECT_EQ(d.camera.k2, 0.0);
  EXPECT_EQ(d.camera.p1, 0.0);
  EXPECT_EQ(d.camera.p2, 0.0);
  EXPECT_EQ(d.camera.k3, 0.0);
  SimulatorOptions o;
  o.camera.p2 = 0.5;
  const std::string msg = CheckMessage(o);
  EXPECT_NE(msg.find("camera.p2"), std::string::npos) << msg;
  EXPECT_NE(msg.find("[-0.1, 0.1]"), std::string::npos) << msg;
  o.camera.p2 = 0;
  o.camera.k1 = -0.6;  // folds back inside a 70 deg image
  EXPECT_NE(CheckMessage(o).find("camera.k1"), std::string::npos) << CheckMessage(o);
  o.camera.k1 = -0.1;
  EXPECT_EQ(CheckMessage(o), "");
}

TEST(SimulatorOptions, JsonRoundTripsThroughYaml) {
  SimulatorOptions o = PresetOptions("hard");
  o.seed = 12345678901234ULL;
  o.seafloor.texture_dir = "";
  o.optics.veiling_light_rgb = {0.1, 0.2, 0.3};
  o.camera.k1 = -0.123456789012345;
  o.camera.k2 = 0.02;
  o.camera.p1 = 1e-3;
  o.camera.p2 = -2.5e-4;
  o.camera.k3 = 1.0 / 3;
  SimulatorOptions back;
  ApplyYaml(back, ToJson(o).dump(), "json");
  back.preset = o.preset;
  EXPECT_EQ(ToJson(back), ToJson(o));
  EXPECT_EQ(back.camera.k1, o.camera.k1);
  EXPECT_EQ(back.camera.k3, o.camera.k3);
  const nlohmann::json j = ToJson(o);
  for (std::string key : OptionKeys()) {
    std::replace(key.begin(), key.end(), '.', '/');
    EXPECT_TRUE(j.contains(nlohmann::json::json_pointer("/" + key))) << key;
  }
}

}  // namespace
}  // namespace underloc::simulate
