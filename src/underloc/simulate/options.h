#pragma once
// Options of the synthetic underwater survey simulator (see docs/simulator.md).
//
// Conventions (project-wide):
//  - World frame: x east, y north, z up, metres; the seafloor is the plane z = 0 and the surveyed
//  site
//    is the square [0, site.size_m] x [0, site.size_m].
//  - Headings are compass angles in degrees: 0 = north (+y), 90 = east (+x), clockwise.
//  - Homographies map a pixel (x, y, 1) of the FIRST image/map to the SECOND; pixel centres sit at
//    integer coordinates (the centre of the top-left pixel is (0, 0)).
//
// Options are built from a preset (PresetOptions), optionally overridden by a YAML file whose keys
// mirror the field names (ApplyYaml, e.g. `optics: {turbidity: 2.0}`), then checked with Check(),
// which throws underloc::OptionError naming the key and the allowed range.
#include <array>
#include <cstdint>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>
#include <string_view>
#include <vector>

namespace underloc::simulate {

// Schema of the truth files this code writes (truth/manifest.json "schema").
inline constexpr const char* kTruthSchema = "underloc.simulate.truth/1";

enum class Pattern { kLawnmower, kTransect, kSpiral };
enum class Overlap { kFull, kPartial, kCrossing };

struct SiteOptions {
  double size_m = 12.0;       // side of the square site surveyed by every visit [m], 0.5..500
  int visits = 2;             // number of visits (surveys of the same site), 1..4
  int images_per_visit = 60;  // images taken in each visit, 1..100000
};

struct MapOptions {
  double resolution_mm = 4.0;    // map pixel size [mm], 0.5..100 (image GSD is ~4.4 mm at 2 m)
  double max_megapixels = 64.0;  // cap on map pixels; above it the pixel size grows, 0.01..1000
};

struct SeafloorOptions {
  double rock_density_per_m2 = 0.15;   // rocks per square metre, 0..10
  double rock_radius_min_m = 0.06;     // smallest rock radius [m]
  double rock_radius_max_m = 0.40;     // largest rock radius [m]
  double colony_density_per_m2 = 0.8;  // coral/sponge colonies per square metre, 0..10
  double colony_radius_min_m = 0.05;   // smallest colony radius [m]
  double colony_radius_max_m = 0.45;   // largest colony radius [m]
  double algae_density_per_m2 = 0.06;  // algae patches per square metre, 0..10
  double algae_radius_min_m = 0.25;    // smallest algae patch radius [m]
  double algae_radius_max_m = 1.0;     // largest algae patch radius [m]
  double ripple_wavelength_m = 0.09;   // sand ripple wavelength [m], 0.01..2
  double ripple_strength = 0.5;        // contrast of sand ripples, 0..1
  std::string texture_dir;             // folder of real photos used as colony textures ("" = none)
  double texture_fraction = 0.3;       // fraction of colonies textured from photos, 0..1
};

struct CameraOptions {
  int width_px = 640;      // image width [px], 16..8192
  int height_px = 480;     // image height [px], 16..8192
  double hfov_deg = 70.0;  // horizontal field of view [deg], 10..150
  int supersample = 2;     // render at N x N samples per pixel and box-average, 1..4
  // Lens distortion, OpenCV's radial-tangential model in original pixels with the same K
  // (distortion.h); all 0 = ideal pinhole. The distortion must stay monotonic (no fold) out to the
  // image corners. Truth stays in undistorted pixels.
  double k1 = 0.0;  // radial r^2 coefficient, -1..1
  double k2 = 0.0;  // radial r^4 coefficient, -1..1
  double p1 = 0.0;  // tangential coefficient, -0.1..0.1
  double p2 = 0.0;  // tangential coefficient, -0.1..0.1
  double k3 = 0.0;  // radial r^6 coefficient, -1..1
};

struct SurveyOptions {
  Pattern pattern = Pattern::kLawnmower;  // trajectory: lawnmower | transect | spiral
  double altitude_m = 2.0;                // mean altitude of visit 1 [m], 0.3..50
  double altitude_noise_m = 0.08;         // std of the smooth altitude noise [m], 0..5
  double attitude_jitter_deg = 2.0;       // std of pitch and roll [deg], 0..30
  double yaw_jitter_deg = 2.0;            // std of yaw around the track heading [deg], 0..45
  double heading_deg = 0.0;               // direction of visit 1's survey lines [deg], -360..360
  double revisit_heading_change_deg = 180.0;  // revisit heading = visit 1 + U(-x, x) [deg], 0..180
  double revisit_altitude_change_m = 0.3;     // revisit altitude = visit 1 + U(-x, x) [m], 0..20
  double revisit_offset_m = 0.4;              // revisit pattern shifted by U(-x, x) in x and y [m]
  Overlap overlap = Overlap::kFull;           // revisit coverage: full | partial | crossing
  double overlap_fraction = 0.5;  // partial: fraction of the site width both visits cover, 0..1
  double sidelap = 0.3;           // lawnmower/transect: footprint fraction shared by lines, 0..0.95
  int transect_lines = 1;         // transect: number of parallel lines, 1..100
  double speed_m_s = 0.3;         // vehicle speed (timestamps, motion blur direction) [m/s]
};

struct OpticsOptions {
  bool enabled = true;  // false: the image is the warped map only (no water, light, blur, noise)
  std::array<double, 3> attenuation_per_m_rgb{0.40, 0.07, 0.05};  // direct attenuation beta^D
  std::array<double, 3> backscatter_per_m_rgb{0.10, 0.12, 0.13};  // backscatter coefficient beta^B
  std::array<double, 3> veiling_light_rgb{0.03, 0.17, 0.20};      // B_inf, linear RGB 0..1
  double turbidity = 1.0;         // scales backscatter (haze), 0..20
  double turbidity_jitter = 0.3;  // per-visit relative change of turbidity, U(-x, x), 0..1
  double lamp_power = 4.0;      // artificial light irradiance at 1 m on axis (linear units), 0..100
  double lamp_offset_m = 0.25;  // lamp offset from the camera along the image x axis [m], 0..5
  double lamp_beam_exponent = 2.0;  // beam pattern cos^n of the angle off the lamp axis, 0..50
  double ambient_light = 0.15;      // downwelling daylight (blue-green), 0..10
  double light_jitter = 0.25;       // per-visit relative change of lamp and daylight, 0..1
  double white_balance = 0.7;       // 0 = raw water cast, 1 = cast fully compensated at centre
  double vignetting = 1.0;          // 0 = none, 1 = cos^4 off-axis falloff, 0..1
  double caustics_strength = 0.0;   // shallow-water caustics on the daylight term, 0..5
  double caustics_scale_m = 0.35;   // caustic cell size [m], 0.02..10
  double motion_blur_px = 1.0;      // length of the linear motion blur along the track [px], 0..50
  double read_noise = 0.008;        // std of read noise, fraction of full scale, 0..0.5
  double shot_noise = 0.012;        // shot noise: std = shot_noise * sqrt(signal), 0..0.5
};

struct ChangeOptions {
  double bleach_prob = 0.10;       // per colony and visit: bleaching (colour loss), 0..1
  double remove_prob = 0.05;       // per colony and visit: colony gone (mortality/breakage), 0..1
  double rubble_fraction = 0.5;    // of removed colonies, fraction leaving rubble (else sand), 0..1
  double grow_prob = 0.15;         // per colony and visit: growth, 0..1
  double shrink_prob = 0.08;       // per colony and visit: partial mortality (shrinks), 0..1
  double growth_max = 0.3;         // largest relative radius change per visit, 0..2
  double algae_spread_prob = 0.5;  // per algae patch and visit: spreads, 0..1
  double algae_spread_max = 0.4;   // largest relative radius growth of a spreading patch, 0..3
  double new_algae_density_per_m2 = 0.01;  // new algae patches per m^2 and visit, 0..10
};

struct NavOptions {
  double noise_m = 0.15;  // std of white noise on navigation x/y [m], 0..100
  double bias_m = 0.5;    // std of the per-visit constant navigation offset [m], 0..100
  double drift_m = 0.3;   // std of the slowly varying navigation error [m], 0..100
  // Compass: per-visit constant bias plus white noise on the heading [deg], 0..45 each.
  double heading_bias_deg = 1.5;
  double heading_noise_deg = 2.0;
  double altitude_noise_m = 0.02;  // std of white noise on the navigation altitude [m], 0..5
};

struct OutputOptions {
  std::string image_format = "jpg";  // jpg | png
  int jpeg_quality = 90;             // JPEG quality, 1..100
  bool write_full_maps = false;      // also write truth/visit_<v>/map.png (full-resolution map)
  int preview_max_px = 1600;         // longer side of truth/visit_<v>/map_preview.jpg, 64..20000
};

struct SimulatorOptions {
  std::uint64_t seed = 1;          // master seed; all randomness derives from it
  std::string preset = "default";  // preset the options started from (recorded in the manifest)
  SiteOptions site;
  MapOptions map;
  SeafloorOptions seafloor;
  CameraOptions camera;
  SurveyOptions survey;
  OpticsOptions optics;
  ChangeOptions change;
  NavOptions nav;
  OutputOptions output;

  // Throws underloc::OptionError naming the key (e.g. "optics.turbidity") and the allowed range.
  void Check() const;
};

// Preset names: "easy", "default", "hard", "typhoon" (see docs/simulator.md for the table).
std::vector<std::string> PresetNames();
// Options of a preset; throws OptionError for an unknown name.
SimulatorOptions PresetOptions(std::string_view name);

// Applies a YAML document on top of `options`. Keys mirror the fields (`site: {size_m: 20}`);
// dotted keys (`site.size_m: 20`) work too. Unknown keys or badly typed values throw OptionError
// naming them and `source` (a file name for messages). A top-level `preset` key is ignored here
// (see LoadSimulatorOptions).
void ApplyYaml(SimulatorOptions& options, const std::string& yaml_text, const std::string& source);

// preset (if non-empty) or else the config's `preset:` key or else "default", then the config file
// (if non-empty path) on top. Does not call Check().
SimulatorOptions LoadSimulatorOptions(std::string_view preset,
                                      const std::filesystem::path& config_file);

// Every option as nested JSON (keys as in YAML). JSON is YAML, so ApplyYaml(o2, ToJson(o).dump())
// reproduces o.
nlohmann::json ToJson(const SimulatorOptions& options);
// Flat list of every option key ("site.size_m", ...), for documentation and tests.
std::vector<std::string> OptionKeys();

std::string ToString(Pattern p);
std::string ToString(Overlap o);

}  // namespace underloc::simulate
