#include "underloc/simulate/render.h"

#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>
#include <vector>

#include "underloc/simulate/distortion.h"

namespace underloc::simulate {
namespace {

constexpr double kPi = 3.14159265358979323846;

double Uniform(std::mt19937_64& rng, double lo, double hi) {
  return std::uniform_real_distribution<double>(lo, hi)(rng);
}

const float* SrgbToLinearLut() {
  static const auto lut = [] {
    std::array<float, 256> t{};
    for (int i = 0; i < 256; ++i) {
      const double c = i / 255.0;
      t[i] = static_cast<float>(c <= 0.04045 ? c / 12.92 : std::pow((c + 0.055) / 1.055, 2.4));
    }
    return t;
  }();
  return lut.data();
}

constexpr int kEncodeLutSize = 4096;
const std::uint8_t* LinearToSrgbLut() {
  static const auto lut = [] {
    std::array<std::uint8_t, kEncodeLutSize + 1> t{};
    for (int i = 0; i <= kEncodeLutSize; ++i) {
      const double c = static_cast<double>(i) / kEncodeLutSize;
      const double s = c <= 0.0031308 ? 12.92 * c : 1.055 * std::pow(c, 1 / 2.4) - 0.055;
      t[i] = cv::saturate_cast<std::uint8_t>(s * 255.0);
    }
    return t;
  }();
  return lut.data();
}

// Geometry and light of one image. The radiance of albedo J at a pixel is
//   I_c = J_c (lamp_c + amb_c * caustics(P)) + back_c,
// where lamp, amb and back vary smoothly over the image (evaluated on a grid and interpolated) and
// the caustic factor is evaluated per pixel at the seafloor point P.
struct PixelModel {
  cv::Matx33d Kinv, R;
  cv::Vec3d C, lamp, axis;
  const VisitOptics* vo = nullptr;
  double beam_n = 2, vignetting = 1, caustics = 0, caustic_k = 1, time_s = 0;

  cv::Vec3d SeafloorPoint(double x, double y, double* range = nullptr) const {
    const cv::Vec3d dw = R * (Kinv * cv::Vec3d(x, y, 1));
    const double t = dw[2] < -1e-9 ? -C[2] / dw[2] : 1e3;
    if (range) *range = t * cv::norm(dw);
    return C + dw * t;
  }

  // Smooth terms at pixel (x, y): out[0..2] lamp, out[3..5] ambient, out[6..8] backscatter (RGB).
  void Terms(double x, double y, float out[9]) const {
    const cv::Vec3d dc = Kinv * cv::Vec3d(x, y, 1);
    double d;
    const cv::Vec3d P = SeafloorPoint(x, y, &d);
    const double cos_axis = dc[2] / cv::norm(dc);
    const double c2 = cos_axis * cos_axis;
    const double vig = 1 - vignetting * (1 - c2 * c2);
    const cv::Vec3d lv = P - lamp;
    const double dl = std::max(cv::norm(lv), 1e-3);
    const double cos_beam = std::max(0.0, lv.dot(axis) / dl);
    const double cos_inc = std::max(0.0, -lv[2] / dl);
    const double lamp_geom = std::pow(cos_beam, beam_n) * cos_inc / (dl * dl);
    for (int c = 0; c < 3; ++c) {
      const double direct = vig * std::exp(-vo->beta_d[c] * d);
      out[c] =
          static_cast<float>(direct * vo->lamp_rgb[c] * lamp_geom * std::exp(-vo->beta_d[c] * dl));
      out[3 + c] = static_cast<float>(direct * vo->ambient_rgb[c]);
      out[6 + c] = static_cast<float>(vig * vo->veiling[c] * (1 - std::exp(-vo->beta_b[c] * d)));
    }
  }

  // Multiplier of the daylight term at pixel (x, y) (1 without caustics).
  double Caustic(double x, double y) const {
    if (caustics <= 0) return 1;
    const cv::Vec3d P = SeafloorPoint(x, y);
    const double px = P[0] * caustic_k, py = P[1] * caustic_k, ph = vo->caustics_phase;
    const double s1 = std::sin(px + 1.7 * std::sin(0.63 * py + 0.8 * time_s + ph));
    const double s2 = std::sin(0.5 * px + 0.866 * py + 1.7 * std::sin(0.63 * px - 0.9 * time_s));
    const double s3 = std::sin(-0.5 * px + 0.866 * py + 1.7 * std::sin(0.5 * px + 0.7 * time_s));
    const double n = std::abs(s1 + s2 + s3) / 3;
    return std::max(0.0, 1 + caustics * (2.5 * std::pow(1 - n, 8) - 0.25));
  }

  void Eval(double x, double y, const double J[3], double out[3]) const {
    float t[9];
    Terms(x, y, t);
    const double k = Caustic(x, y);
    for (int c = 0; c < 3; ++c) out[c] = J[c] * (t[c] + t[3 + c] * k) + t[6 + c];
  }
};

}  // namespace

VisitOptics SampleVisitOptics(const OpticsOptions& o, std::mt19937_64& rng) {
  VisitOptics v;
  v.turbidity =
      std::max(0.0, o.turbidity * (1 + Uniform(rng, -o.turbidity_jitter, o.turbidity_jitter)));
  const double lamp = o.lamp_power * (1 + Uniform(rng, -o.light_jitter, o.light_jitter));
  const double warm = Uniform(rng, -0.15, 0.15) * o.light_jitter;
  const double amb = o.ambient_light * (1 + Uniform(rng, -o.light_jitter, o.light_jitter));
  const double daylight[3] = {0.25, 0.8, 1.0};
  for (int c = 0; c < 3; ++c) {
    v.beta_d[c] = o.attenuation_per_m_rgb[c] * (1 + Uniform(rng, -0.15, 0.15)) + 0.03 * v.turbidity;
    v.beta_b[c] = o.backscatter_per_m_rgb[c] * v.turbidity;
    v.veiling[c] = o.veiling_light_rgb[c] * (1 + Uniform(rng, -0.1, 0.1));
    v.lamp_rgb[c] = lamp * (c == 0 ? 1 + warm : c == 2 ? 1 - warm : 1.0);
    v.ambient_rgb[c] = amb * daylight[c];
  }
  v.caustics_phase = Uniform(rng, 0, 2 * kPi);
  return v;
}

cv::Matx33d MapToImageHomography(const MapGeometry& g, const CameraModel& camera,
                                 const CameraPose& pose) {
  const cv::Matx33d map_to_metres(g.metres_per_px, 0, g.x0_m, 0, -g.metres_per_px, g.y0_m, 0, 0, 1);
  return WorldToImageHomography(camera, pose) * map_to_metres;
}

cv::Mat WarpMap(const cv::Mat& map_bgr, const cv::Matx33d& H, cv::Size size, int n) {
  cv::Mat out;
  if (n <= 1) {
    cv::warpPerspective(map_bgr, out, cv::Mat(H), size, cv::INTER_LINEAR, cv::BORDER_REFLECT101);
    return out;
  }
  const double o = (n - 1) / 2.0;
  const cv::Matx33d S(n, 0, o, 0, n, o, 0, 0, 1);
  cv::Mat big;
  cv::warpPerspective(map_bgr, big, cv::Mat(S * H), cv::Size(size.width * n, size.height * n),
                      cv::INTER_LINEAR, cv::BORDER_REFLECT101);
  cv::resize(big, out, size, 0, 0, cv::INTER_AREA);
  return out;
}

namespace {

// The ideal pinhole image of `view` (no distortion): the warped map (CV_8UC3) with optics off, else
// linear RGB after water, light and motion blur (CV_32FC3, BGR order). Exposure and white balance
// come from the principal point.
cv::Mat RenderIdeal(const cv::Mat& map_bgr, const MapGeometry& geom, const CameraModel& view,
                    const CameraPose& pose, const VisitOptics& vo, const OpticsOptions& o,
                    int supersample, double time_s) {
  const cv::Matx33d H = MapToImageHomography(geom, view, pose);
  const cv::Size size(view.width_px, view.height_px);
  cv::Mat warped = WarpMap(map_bgr, H, size, supersample);
  if (!o.enabled) return warped;

  PixelModel m;
  m.Kinv = view.K.inv();
  m.R = pose.R_world_camera;
  m.C = pose.centre_m;
  m.axis = m.R * cv::Vec3d(0, 0, 1);
  m.lamp = m.C + m.R * cv::Vec3d(o.lamp_offset_m, 0, 0);
  m.vo = &vo;
  m.beam_n = o.lamp_beam_exponent;
  m.vignetting = o.vignetting;
  m.caustics = o.caustics_strength;
  m.caustic_k = 2 * kPi / o.caustics_scale_m;
  m.time_s = time_s;

  // Exposure and white balance from a grey seafloor at the principal point (the image centre).
  const double grey[3] = {0.45, 0.45, 0.45};
  double centre[3];
  m.Eval(view.K(0, 2), view.K(1, 2), grey, centre);
  const double g = centre[1] > 1e-9 ? 0.5 / centre[1] : 1.0;
  double gain[3];
  for (int c = 0; c < 3; ++c)
    gain[c] = g * std::pow(centre[1] / std::max(centre[c], 1e-9), o.white_balance);

  // Smooth terms on a grid every kStep pixels, bilinearly interpolated.
  constexpr int kStep = 8;
  const int gw = (size.width - 1) / kStep + 2, gh = (size.height - 1) / kStep + 2;
  std::vector<float> grid(static_cast<size_t>(gw) * gh * 9);
  for (int j = 0; j < gh; ++j)
    for (int i = 0; i < gw; ++i) m.Terms(i * kStep, j * kStep, &grid[(j * gw + i) * 9]);

  const float* to_lin = SrgbToLinearLut();
  cv::Mat img(size, CV_32FC3);
#pragma omp parallel for schedule(static)
  for (int y = 0; y < size.height; ++y) {
    const auto* in = warped.ptr<cv::Vec3b>(y);
    auto* out = img.ptr<cv::Vec3f>(y);
    const int j = y / kStep;
    const float ay = static_cast<float>(y - j * kStep) / kStep;
    for (int x = 0; x < size.width; ++x) {
      const int i = x / kStep;
      const float ax = static_cast<float>(x - i * kStep) / kStep;
      const float* g00 = &grid[(j * gw + i) * 9];
      const float* g01 = g00 + 9;
      const float* g10 = g00 + gw * 9;
      const float* g11 = g10 + 9;
      float t[9];
      for (int k = 0; k < 9; ++k)
        t[k] =
            (g00[k] * (1 - ax) + g01[k] * ax) * (1 - ay) + (g10[k] * (1 - ax) + g11[k] * ax) * ay;
      const float caus = static_cast<float>(m.Caustic(x, y));
      // Map is BGR; the model works in RGB (index c), the output is BGR again.
      for (int c = 0; c < 3; ++c) {
        const float J = to_lin[in[x][2 - c]];
        out[x][2 - c] = static_cast<float>((J * (t[c] + t[3 + c] * caus) + t[6 + c]) * gain[c]);
      }
    }
  }

  // Motion blur along the track (image up/down): a centred box of length L with fractional ends.
  const double L = o.motion_blur_px;
  if (L > 1.0) {
    const int half = static_cast<int>(std::ceil((L - 1) / 2.0));
    cv::Mat k(2 * half + 1, 1, CV_32F, cv::Scalar(1.0f));
    const float edge = static_cast<float>((L - (2 * half - 1)) / 2.0);
    if (half > 0) {
      k.at<float>(0) = edge;
      k.at<float>(2 * half) = edge;
    }
    k /= cv::sum(k)[0];
    cv::Mat kx(1, 1, CV_32F, cv::Scalar(1.0f));
    cv::Mat blurred;
    cv::sepFilter2D(img, blurred, -1, kx, k, cv::Point(-1, -1), 0, cv::BORDER_REFLECT101);
    img = blurred;
  }

  return img;
}

// Sensor noise (std = sqrt(read^2 + shot^2 * signal)) on a linear image, then sRGB encoding.
cv::Mat AddNoiseAndEncode(const cv::Mat& img, const OpticsOptions& o, std::uint64_t noise_seed) {
  const cv::Size size = img.size();
  cv::Mat noise(size, CV_32FC3);
  cv::RNG rng(noise_seed);
  rng.fill(noise, cv::RNG::NORMAL, 0.0, 1.0);
  const float read2 = static_cast<float>(o.read_noise * o.read_noise);
  const float shot2 = static_cast<float>(o.shot_noise * o.shot_noise);
  const std::uint8_t* to_srgb = LinearToSrgbLut();
  cv::Mat out(size, CV_8UC3);
  for (int y = 0; y < size.height; ++y) {
    const auto* s = img.ptr<cv::Vec3f>(y);
    const auto* nz = noise.ptr<cv::Vec3f>(y);
    auto* d = out.ptr<cv::Vec3b>(y);
    for (int x = 0; x < size.width; ++x) {
      for (int c = 0; c < 3; ++c) {
        const float v = std::max(0.0f, s[x][c]);
        const float lin = v + std::sqrt(read2 + shot2 * v) * nz[x][c];
        const int idx = static_cast<int>(std::clamp(lin, 0.0f, 1.0f) * kEncodeLutSize + 0.5f);
        d[x][c] = to_srgb[idx];
      }
    }
  }
  return out;
}

}  // namespace

cv::Mat RenderImage(const cv::Mat& map_bgr, const MapGeometry& geom, const CameraModel& camera,
                    const CameraPose& pose, const VisitOptics& vo, const OpticsOptions& o,
                    int supersample, std::uint64_t noise_seed, double time_s,
                    const DistortionRemap* remap) {
  cv::Mat img;
  if (!camera.HasDistortion()) {
    img = RenderIdeal(map_bgr, geom, camera, pose, vo, o, supersample, time_s);
  } else {
    DistortionRemap local;
    if (remap == nullptr) {
      local = MakeDistortionRemap(camera, DistortionPadPx(o));
      remap = &local;
    }
    img = ApplyDistortion(RenderIdeal(map_bgr, geom, remap->view, pose, vo, o, supersample, time_s),
                          *remap);
  }
  return o.enabled ? AddNoiseAndEncode(img, o, noise_seed) : img;
}

int DistortionPadPx(const OpticsOptions& o) {
  return o.enabled ? static_cast<int>(std::ceil(o.motion_blur_px / 2)) + 1 : 1;
}

}  // namespace underloc::simulate
