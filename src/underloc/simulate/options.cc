#include "underloc/simulate/options.h"

#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <cmath>
#include <functional>
#include <map>
#include <sstream>

#include "underloc/core/error.h"
#include "underloc/core/fs.h"
#include "underloc/core/input_limits.h"
#include "underloc/simulate/distortion.h"
#include "underloc/simulate/survey.h"

namespace underloc::simulate {
namespace {

// One option: its dotted key, a setter from YAML and a getter to JSON.
struct Field {
  std::string key;
  std::function<void(const YAML::Node&)> set;
  std::function<nlohmann::json()> get;
};

std::string Describe(const YAML::Node& n) {
  YAML::Emitter e;
  e << YAML::Flow << n;
  return e.c_str();
}

template <class T>
T As(const YAML::Node& n, const char* what) {
  if (!n.IsScalar()) throw OptionError(std::string("expected ") + what + ", got " + Describe(n));
  try {
    return n.as<T>();
  } catch (const YAML::Exception&) {
    throw OptionError(std::string("expected ") + what + ", got '" + n.Scalar() + "'");
  }
}

Field F(std::string key, double& v) {
  return {key, [&v](const YAML::Node& n) { v = As<double>(n, "a number"); },
          [&v] { return nlohmann::json(v); }};
}
Field F(std::string key, int& v) {
  return {key, [&v](const YAML::Node& n) { v = As<int>(n, "an integer"); },
          [&v] { return nlohmann::json(v); }};
}
Field F(std::string key, std::uint64_t& v) {
  return {key, [&v](const YAML::Node& n) { v = As<std::uint64_t>(n, "a non-negative integer"); },
          [&v] { return nlohmann::json(v); }};
}
Field F(std::string key, bool& v) {
  return {key, [&v](const YAML::Node& n) { v = As<bool>(n, "true or false"); },
          [&v] { return nlohmann::json(v); }};
}
Field F(std::string key, std::string& v) {
  return {key, [&v](const YAML::Node& n) { v = n.IsNull() ? "" : As<std::string>(n, "a string"); },
          [&v] { return nlohmann::json(v); }};
}
Field F(std::string key, std::array<double, 3>& v) {
  return {key,
          [&v](const YAML::Node& n) {
            if (!n.IsSequence() || n.size() != 3)
              throw OptionError("expected a list of 3 numbers [r, g, b], got " + Describe(n));
            for (int i = 0; i < 3; ++i) v[i] = As<double>(n[i], "a number");
          },
          [&v] { return nlohmann::json(v); }};
}
Field F(std::string key, Pattern& v) {
  return {key,
          [&v](const YAML::Node& n) {
            const auto s = As<std::string>(n, "a pattern name");
            if (s == "lawnmower")
              v = Pattern::kLawnmower;
            else if (s == "transect")
              v = Pattern::kTransect;
            else if (s == "spiral")
              v = Pattern::kSpiral;
            else
              throw OptionError("expected lawnmower | transect | spiral, got '" + s + "'");
          },
          [&v] { return nlohmann::json(ToString(v)); }};
}
Field F(std::string key, Overlap& v) {
  return {key,
          [&v](const YAML::Node& n) {
            const auto s = As<std::string>(n, "an overlap mode");
            if (s == "full")
              v = Overlap::kFull;
            else if (s == "partial")
              v = Overlap::kPartial;
            else if (s == "crossing")
              v = Overlap::kCrossing;
            else
              throw OptionError("expected full | partial | crossing, got '" + s + "'");
          },
          [&v] { return nlohmann::json(ToString(v)); }};
}

std::vector<Field> Fields(SimulatorOptions& o) {
  auto& s = o.seafloor;
  auto& u = o.survey;
  auto& p = o.optics;
  auto& c = o.change;
  return {
      F("seed", o.seed),
      F("site.size_m", o.site.size_m),
      F("site.visits", o.site.visits),
      F("site.images_per_visit", o.site.images_per_visit),
      F("map.resolution_mm", o.map.resolution_mm),
      F("map.max_megapixels", o.map.max_megapixels),
      F("seafloor.rock_density_per_m2", s.rock_density_per_m2),
      F("seafloor.rock_radius_min_m", s.rock_radius_min_m),
      F("seafloor.rock_radius_max_m", s.rock_radius_max_m),
      F("seafloor.colony_density_per_m2", s.colony_density_per_m2),
      F("seafloor.colony_radius_min_m", s.colony_radius_min_m),
      F("seafloor.colony_radius_max_m", s.colony_radius_max_m),
      F("seafloor.algae_density_per_m2", s.algae_density_per_m2),
      F("seafloor.algae_radius_min_m", s.algae_radius_min_m),
      F("seafloor.algae_radius_max_m", s.algae_radius_max_m),
      F("seafloor.ripple_wavelength_m", s.ripple_wavelength_m),
      F("seafloor.ripple_strength", s.ripple_strength),
      F("seafloor.texture_dir", s.texture_dir),
      F("seafloor.texture_fraction", s.texture_fraction),
      F("camera.width_px", o.camera.width_px),
      F("camera.height_px", o.camera.height_px),
      F("camera.hfov_deg", o.camera.hfov_deg),
      F("camera.supersample", o.camera.supersample),
      F("camera.k1", o.camera.k1),
      F("camera.k2", o.camera.k2),
      F("camera.p1", o.camera.p1),
      F("camera.p2", o.camera.p2),
      F("camera.k3", o.camera.k3),
      F("survey.pattern", u.pattern),
      F("survey.altitude_m", u.altitude_m),
      F("survey.altitude_noise_m", u.altitude_noise_m),
      F("survey.attitude_jitter_deg", u.attitude_jitter_deg),
      F("survey.yaw_jitter_deg", u.yaw_jitter_deg),
      F("survey.heading_deg", u.heading_deg),
      F("survey.revisit_heading_change_deg", u.revisit_heading_change_deg),
      F("survey.revisit_altitude_change_m", u.revisit_altitude_change_m),
      F("survey.revisit_offset_m", u.revisit_offset_m),
      F("survey.overlap", u.overlap),
      F("survey.overlap_fraction", u.overlap_fraction),
      F("survey.sidelap", u.sidelap),
      F("survey.transect_lines", u.transect_lines),
      F("survey.speed_m_s", u.speed_m_s),
      F("optics.enabled", p.enabled),
      F("optics.attenuation_per_m_rgb", p.attenuation_per_m_rgb),
      F("optics.backscatter_per_m_rgb", p.backscatter_per_m_rgb),
      F("optics.veiling_light_rgb", p.veiling_light_rgb),
      F("optics.turbidity", p.turbidity),
      F("optics.turbidity_jitter", p.turbidity_jitter),
      F("optics.lamp_power", p.lamp_power),
      F("optics.lamp_offset_m", p.lamp_offset_m),
      F("optics.lamp_beam_exponent", p.lamp_beam_exponent),
      F("optics.ambient_light", p.ambient_light),
      F("optics.light_jitter", p.light_jitter),
      F("optics.white_balance", p.white_balance),
      F("optics.vignetting", p.vignetting),
      F("optics.caustics_strength", p.caustics_strength),
      F("optics.caustics_scale_m", p.caustics_scale_m),
      F("optics.motion_blur_px", p.motion_blur_px),
      F("optics.read_noise", p.read_noise),
      F("optics.shot_noise", p.shot_noise),
      F("change.bleach_prob", c.bleach_prob),
      F("change.remove_prob", c.remove_prob),
      F("change.rubble_fraction", c.rubble_fraction),
      F("change.grow_prob", c.grow_prob),
      F("change.shrink_prob", c.shrink_prob),
      F("change.growth_max", c.growth_max),
      F("change.algae_spread_prob", c.algae_spread_prob),
      F("change.algae_spread_max", c.algae_spread_max),
      F("change.new_algae_density_per_m2", c.new_algae_density_per_m2),
      F("nav.noise_m", o.nav.noise_m),
      F("nav.bias_m", o.nav.bias_m),
      F("nav.drift_m", o.nav.drift_m),
      F("nav.heading_bias_deg", o.nav.heading_bias_deg),
      F("nav.heading_noise_deg", o.nav.heading_noise_deg),
      F("nav.altitude_noise_m", o.nav.altitude_noise_m),
      F("output.image_format", o.output.image_format),
      F("output.jpeg_quality", o.output.jpeg_quality),
      F("output.write_full_maps", o.output.write_full_maps),
      F("output.preview_max_px", o.output.preview_max_px),
  };
}

void Flatten(const YAML::Node& node, const std::string& prefix,
             std::vector<std::pair<std::string, YAML::Node>>& out) {
  for (const auto& kv : node) {
    const std::string key = prefix + kv.first.as<std::string>();
    if (kv.second.IsMap()) {
      Flatten(kv.second, key + ".", out);
    } else {
      out.emplace_back(key, kv.second);
    }
  }
}

void Range(const std::string& key, double v, double lo, double hi) {
  if (!(v >= lo && v <= hi)) {
    std::ostringstream ss;
    ss << "simulate option '" << key << "' = " << v << " is out of range [" << lo << ", " << hi
       << "]";
    throw OptionError(ss.str());
  }
}

}  // namespace

std::string ToString(Pattern p) {
  switch (p) {
    case Pattern::kLawnmower:
      return "lawnmower";
    case Pattern::kTransect:
      return "transect";
    case Pattern::kSpiral:
      return "spiral";
  }
  return "?";
}

std::string ToString(Overlap o) {
  switch (o) {
    case Overlap::kFull:
      return "full";
    case Overlap::kPartial:
      return "partial";
    case Overlap::kCrossing:
      return "crossing";
  }
  return "?";
}

void SimulatorOptions::Check() const {
  const auto& s = seafloor;
  const auto& u = survey;
  const auto& p = optics;
  const auto& c = change;
  Range("site.size_m", site.size_m, 0.5, 500);
  Range("site.visits", site.visits, 1, 4);
  Range("site.images_per_visit", site.images_per_visit, 1, 100000);
  Range("map.resolution_mm", map.resolution_mm, 0.5, 100);
  Range("map.max_megapixels", map.max_megapixels, 0.01, 1000);
  Range("seafloor.rock_density_per_m2", s.rock_density_per_m2, 0, 10);
  Range("seafloor.rock_radius_min_m", s.rock_radius_min_m, 0.005, 10);
  Range("seafloor.rock_radius_max_m", s.rock_radius_max_m, s.rock_radius_min_m, 10);
  Range("seafloor.colony_density_per_m2", s.colony_density_per_m2, 0, 10);
  Range("seafloor.colony_radius_min_m", s.colony_radius_min_m, 0.005, 10);
  Range("seafloor.colony_radius_max_m", s.colony_radius_max_m, s.colony_radius_min_m, 10);
  Range("seafloor.algae_density_per_m2", s.algae_density_per_m2, 0, 10);
  Range("seafloor.algae_radius_min_m", s.algae_radius_min_m, 0.005, 20);
  Range("seafloor.algae_radius_max_m", s.algae_radius_max_m, s.algae_radius_min_m, 20);
  Range("seafloor.ripple_wavelength_m", s.ripple_wavelength_m, 0.01, 2);
  Range("seafloor.ripple_strength", s.ripple_strength, 0, 1);
  Range("seafloor.texture_fraction", s.texture_fraction, 0, 1);
  if (!s.texture_dir.empty() && !std::filesystem::is_directory(s.texture_dir))
    throw OptionError("simulate option 'seafloor.texture_dir': not a folder: " + s.texture_dir);
  Range("camera.width_px", camera.width_px, 16, 8192);
  Range("camera.height_px", camera.height_px, 16, 8192);
  Range("camera.hfov_deg", camera.hfov_deg, 10, 150);
  Range("camera.supersample", camera.supersample, 1, 4);
  Range("camera.k1", camera.k1, -1, 1);
  Range("camera.k2", camera.k2, -1, 1);
  Range("camera.p1", camera.p1, -0.1, 0.1);
  Range("camera.p2", camera.p2, -0.1, 0.1);
  Range("camera.k3", camera.k3, -1, 1);
  if (const DistortionCoverage cover = CheckDistortionCoverage(MakeCamera(camera)); !cover.ok) {
    std::ostringstream ss;
    ss << "simulate options 'camera.k1' = " << camera.k1 << ", 'camera.k2' = " << camera.k2
       << ", 'camera.p1' = " << camera.p1 << ", 'camera.p2' = " << camera.p2
       << ", 'camera.k3' = " << camera.k3 << ": the lens distortion cannot be inverted over the "
       << camera.width_px << "x" << camera.height_px << " image: " << cover.problem;
    throw OptionError(ss.str());
  }
  Range("survey.altitude_m", u.altitude_m, 0.3, 50);
  Range("survey.altitude_noise_m", u.altitude_noise_m, 0, 5);
  Range("survey.attitude_jitter_deg", u.attitude_jitter_deg, 0, 30);
  Range("survey.yaw_jitter_deg", u.yaw_jitter_deg, 0, 45);
  Range("survey.heading_deg", u.heading_deg, -360, 360);
  Range("survey.revisit_heading_change_deg", u.revisit_heading_change_deg, 0, 180);
  Range("survey.revisit_altitude_change_m", u.revisit_altitude_change_m, 0, 20);
  Range("survey.revisit_offset_m", u.revisit_offset_m, 0, 100);
  Range("survey.overlap_fraction", u.overlap_fraction, 0, 1);
  Range("survey.sidelap", u.sidelap, 0, 0.95);
  Range("survey.transect_lines", u.transect_lines, 1, 100);
  Range("survey.speed_m_s", u.speed_m_s, 0.01, 20);
  // The lowest altitude any visit can reach must stay well above the seafloor.
  Range("survey.altitude_m - survey.revisit_altitude_change_m - 4 * survey.altitude_noise_m",
        u.altitude_m - u.revisit_altitude_change_m - 4 * u.altitude_noise_m, 0.2, 100);
  for (int i = 0; i < 3; ++i) {
    Range("optics.attenuation_per_m_rgb", p.attenuation_per_m_rgb[i], 0, 10);
    Range("optics.backscatter_per_m_rgb", p.backscatter_per_m_rgb[i], 0, 10);
    Range("optics.veiling_light_rgb", p.veiling_light_rgb[i], 0, 1);
  }
  Range("optics.turbidity", p.turbidity, 0, 20);
  Range("optics.turbidity_jitter", p.turbidity_jitter, 0, 1);
  Range("optics.lamp_power", p.lamp_power, 0, 100);
  Range("optics.lamp_offset_m", p.lamp_offset_m, 0, 5);
  Range("optics.lamp_beam_exponent", p.lamp_beam_exponent, 0, 50);
  Range("optics.ambient_light", p.ambient_light, 0, 10);
  Range("optics.lamp_power + optics.ambient_light", p.lamp_power + p.ambient_light, 1e-6, 110);
  Range("optics.light_jitter", p.light_jitter, 0, 1);
  Range("optics.white_balance", p.white_balance, 0, 1);
  Range("optics.vignetting", p.vignetting, 0, 1);
  Range("optics.caustics_strength", p.caustics_strength, 0, 5);
  Range("optics.caustics_scale_m", p.caustics_scale_m, 0.02, 10);
  Range("optics.motion_blur_px", p.motion_blur_px, 0, 50);
  Range("optics.read_noise", p.read_noise, 0, 0.5);
  Range("optics.shot_noise", p.shot_noise, 0, 0.5);
  Range("change.bleach_prob", c.bleach_prob, 0, 1);
  Range("change.remove_prob", c.remove_prob, 0, 1);
  Range("change.rubble_fraction", c.rubble_fraction, 0, 1);
  Range("change.grow_prob", c.grow_prob, 0, 1);
  Range("change.shrink_prob", c.shrink_prob, 0, 1);
  Range("change.bleach_prob + remove_prob + grow_prob + shrink_prob",
        c.bleach_prob + c.remove_prob + c.grow_prob + c.shrink_prob, 0, 1);
  Range("change.growth_max", c.growth_max, 0, 2);
  Range("change.algae_spread_prob", c.algae_spread_prob, 0, 1);
  Range("change.algae_spread_max", c.algae_spread_max, 0, 3);
  Range("change.new_algae_density_per_m2", c.new_algae_density_per_m2, 0, 10);
  Range("nav.noise_m", nav.noise_m, 0, 100);
  Range("nav.bias_m", nav.bias_m, 0, 100);
  Range("nav.drift_m", nav.drift_m, 0, 100);
  Range("nav.heading_bias_deg", nav.heading_bias_deg, 0, 45);
  Range("nav.heading_noise_deg", nav.heading_noise_deg, 0, 45);
  Range("nav.altitude_noise_m", nav.altitude_noise_m, 0, 5);
  if (output.image_format != "jpg" && output.image_format != "png")
    throw OptionError("simulate option 'output.image_format' = '" + output.image_format +
                      "' must be jpg or png");
  Range("output.jpeg_quality", output.jpeg_quality, 1, 100);
  Range("output.preview_max_px", output.preview_max_px, 64, 20000);
}

std::vector<std::string> PresetNames() { return {"easy", "default", "hard", "typhoon"}; }

SimulatorOptions PresetOptions(std::string_view name) {
  SimulatorOptions o;
  o.preset = std::string(name);
  if (name == "default") return o;
  if (name == "easy") {
    o.survey.revisit_heading_change_deg = 15;
    o.survey.revisit_altitude_change_m = 0.1;
    o.survey.attitude_jitter_deg = 1.0;
    o.optics.turbidity = 0.5;
    o.optics.turbidity_jitter = 0.1;
    o.optics.light_jitter = 0.1;
    o.optics.motion_blur_px = 0.5;
    o.survey.sidelap = 0.4;
    return o;
  }
  if (name == "hard") {
    o.survey.revisit_altitude_change_m = 0.8;
    o.survey.altitude_m = 2.5;
    o.survey.altitude_noise_m = 0.15;
    o.survey.attitude_jitter_deg = 4.0;
    o.survey.revisit_offset_m = 1.0;
    o.survey.overlap = Overlap::kPartial;
    o.survey.overlap_fraction = 0.5;
    o.survey.sidelap = 0.2;
    o.optics.turbidity = 2.5;
    o.optics.turbidity_jitter = 0.5;
    o.optics.light_jitter = 0.4;
    o.optics.caustics_strength = 0.6;
    o.optics.motion_blur_px = 3.0;
    o.optics.read_noise = 0.015;
    o.optics.shot_noise = 0.02;
    o.output.jpeg_quality = 80;
    return o;
  }
  if (name == "typhoon") {
    o.change.bleach_prob = 0.2;
    o.change.remove_prob = 0.4;
    o.change.rubble_fraction = 0.9;
    o.change.grow_prob = 0.0;
    o.change.shrink_prob = 0.3;
    o.change.algae_spread_prob = 0.8;
    o.change.algae_spread_max = 0.8;
    o.change.new_algae_density_per_m2 = 0.03;
    o.optics.turbidity = 1.5;
    return o;
  }
  std::string names;
  for (const auto& n : PresetNames()) names += (names.empty() ? "" : " | ") + n;
  throw OptionError("unknown simulate preset '" + std::string(name) + "' (allowed: " + names + ")");
}

void ApplyYaml(SimulatorOptions& options, const std::string& yaml_text, const std::string& source) {
  YAML::Node root;
  try {
    root = YAML::Load(yaml_text);
  } catch (const YAML::Exception& e) {
    throw OptionError("invalid YAML in " + source + ": " + e.what());
  }
  if (root.IsNull()) return;
  if (!root.IsMap()) throw OptionError("simulator config " + source + ": expected a mapping");
  std::vector<std::pair<std::string, YAML::Node>> flat;
  Flatten(root, "", flat);
  std::map<std::string, Field> fields;
  for (auto& f : Fields(options)) fields.emplace(f.key, std::move(f));
  std::string unknown;
  for (const auto& [key, node] : flat) {
    if (key == "preset") continue;
    auto it = fields.find(key);
    if (it == fields.end()) {
      unknown += (unknown.empty() ? "" : ", ") + key;
      continue;
    }
    try {
      it->second.set(node);
    } catch (const OptionError& e) {
      throw OptionError("simulator config " + source + ": key '" + key + "': " + e.what());
    }
  }
  if (!unknown.empty())
    throw OptionError("simulator config " + source + ": unknown key(s): " + unknown +
                      " (see docs/simulator.md for the keys)");
}

SimulatorOptions LoadSimulatorOptions(std::string_view preset,
                                      const std::filesystem::path& config_file) {
  std::string text;
  std::string preset_name(preset);
  if (!config_file.empty()) {
    text = ReadFileToString(config_file);
    CheckInputLimits(text, config_file, {.max_bytes = std::size_t{1} << 20, .max_depth = 64});
    if (preset_name.empty()) {
      try {
        YAML::Node root = YAML::Load(text);
        if (root.IsMap() && root["preset"]) preset_name = root["preset"].as<std::string>();
      } catch (const YAML::Exception& e) {
        throw OptionError("invalid YAML in " + config_file.string() + ": " + e.what());
      }
    }
  }
  if (preset_name.empty()) preset_name = "default";
  SimulatorOptions o = PresetOptions(preset_name);
  if (!config_file.empty()) ApplyYaml(o, text, config_file.string());
  return o;
}

nlohmann::json ToJson(const SimulatorOptions& options) {
  SimulatorOptions copy = options;
  nlohmann::json j;
  j["preset"] = copy.preset;
  for (const auto& f : Fields(copy)) {
    std::string pointer = f.key;
    std::replace(pointer.begin(), pointer.end(), '.', '/');
    pointer.insert(pointer.begin(), '/');
    j[nlohmann::json::json_pointer(pointer)] = f.get();
  }
  return j;
}

std::vector<std::string> OptionKeys() {
  SimulatorOptions o;
  std::vector<std::string> keys;
  for (const auto& f : Fields(o)) keys.push_back(f.key);
  return keys;
}

}  // namespace underloc::simulate
