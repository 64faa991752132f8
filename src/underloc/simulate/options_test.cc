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
}

TEST(SimulatorOptions, JsonRoundTripsThroughYaml) {
  SimulatorOptions o = PresetOptions("hard");
  o.seed = 12345678901234ULL;
  o.seafloor.texture_dir = "";
  o.optics.veiling_light_rgb = {0.1, 0.2, 0.3};
  SimulatorOptions back;
  ApplyYaml(back, ToJson(o).dump(), "json");
  back.preset = o.preset;
  EXPECT_EQ(ToJson(back), ToJson(o));
  const nlohmann::json j = ToJson(o);
  for (std::string key : OptionKeys()) {
    std::replace(key.begin(), key.end(), '.', '/');
    EXPECT_TRUE(j.contains(nlohmann::json::json_pointer("/" + key))) << key;
  }
}

}  // namespace
}  // namespace underloc::simulate
