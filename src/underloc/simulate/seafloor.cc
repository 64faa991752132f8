#include "underloc/simulate/seafloor.h"

#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>
#include <random>

#include "underloc/core/error.h"

namespace underloc::simulate {
namespace {

constexpr double kPi = 3.14159265358979323846;

double Uniform(std::mt19937_64& rng, double lo, double hi) {
  return std::uniform_real_distribution<double>(lo, hi)(rng);
}
double LogUniform(std::mt19937_64& rng, double lo, double hi) {
  return std::exp(Uniform(rng, std::log(lo), std::log(hi)));
}

float Smoothstep(float e0, float e1, float x) {
  const float t = std::clamp((x - e0) / (e1 - e0), 0.0f, 1.0f);
  return t * t * (3 - 2 * t);
}

// 64-bit mix (splitmix64 finaliser): a pure function, so per-pixel noise is thread-count
// independent.
std::uint64_t Mix(std::uint64_t z) {
  z += 0x9e3779b97f4a7c15ULL;
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
  return z ^ (z >> 31);
}
float HashNoise(std::uint64_t seed, int u, int v) {  // uniform in [-1, 1)
  const std::uint64_t h =
      Mix(seed ^ (static_cast<std::uint64_t>(static_cast<std::uint32_t>(u)) << 32 |
                  static_cast<std::uint32_t>(v)));
  return static_cast<float>((h >> 40) * (1.0 / 8388608.0) - 1.0);
}

// Band-limited value noise of size `size` with features of about `wavelength_px`: a grid of
// uniform values in [-1, 1] upsampled bicubically. Roughly zero mean, std ~0.4.
cv::Mat BandNoise(std::mt19937_64& rng, cv::Size size, double wavelength_px) {
  const int gw = std::max(2, static_cast<int>(std::ceil(size.width / wavelength_px)) + 2);
  const int gh = std::max(2, static_cast<int>(std::ceil(size.height / wavelength_px)) + 2);
  cv::Mat grid(gh, gw, CV_32F);
  std::uniform_real_distribution<float> d(-1.0f, 1.0f);
  for (int y = 0; y < gh; ++y) {
    float* row = grid.ptr<float>(y);
    for (int x = 0; x < gw; ++x) row[x] = d(rng);
  }
  cv::Mat out;
  cv::resize(grid, out, size, 0, 0, cv::INTER_CUBIC);
  return out;
}

// Sum of octaves from wavelength `wl_max_px` down to `wl_min_px`, amplitude ratio `gain` per
// octave, normalised to std ~0.4.
cv::Mat Fbm(std::mt19937_64& rng, cv::Size size, double wl_max_px, double wl_min_px,
            double gain = 0.6) {
  cv::Mat acc = cv::Mat::zeros(size, CV_32F);
  double amp = 1, total = 0;
  for (double wl = wl_max_px; wl >= wl_min_px * 0.999; wl /= 2) {
    cv::Mat n = BandNoise(rng, size, std::max(wl, 1.5));
    cv::scaleAdd(n, amp, acc, acc);
    total += amp * amp;
    amp *= gain;
  }
  if (total > 0) acc *= 1.0 / std::sqrt(total);
  return acc;
}

float Bilinear(const cv::Mat& f, float x, float y) {
  x = std::clamp(x, 0.0f, static_cast<float>(f.cols - 1));
  y = std::clamp(y, 0.0f, static_cast<float>(f.rows - 1));
  const int x0 = std::min(static_cast<int>(x), f.cols - 2 < 0 ? 0 : f.cols - 2);
  const int y0 = std::min(static_cast<int>(y), f.rows - 2 < 0 ? 0 : f.rows - 2);
  const int x1 = std::min(x0 + 1, f.cols - 1), y1 = std::min(y0 + 1, f.rows - 1);
  const float ax = x - x0, ay = y - y0;
  const float a = f.at<float>(y0, x0), b = f.at<float>(y0, x1);
  const float c = f.at<float>(y1, x0), d = f.at<float>(y1, x1);
  return (a * (1 - ax) + b * ax) * (1 - ay) + (c * (1 - ax) + d * ax) * ay;
}

cv::Vec3f Mix3(const cv::Vec3f& a, const cv::Vec3f& b, float t) { return a * (1 - t) + b * t; }

const cv::Vec3f kColonyPalette[] = {
    {70, 95, 130},    // brown
    {60, 140, 180},   // ochre
    {120, 70, 115},   // purple
    {80, 130, 90},    // green
    {150, 125, 200},  // pink
    {50, 120, 210},   // orange
    {150, 185, 205},  // cream
    {115, 95, 80},    // blue-grey sponge
};
const cv::Vec3f kAlgaePalette[] = {{40, 110, 85}, {50, 115, 110}, {60, 55, 130}, {35, 95, 70}};

// Texture fields of one blob, anchored to map pixels so that growth does not move its interior.
struct BlobTexture {
  cv::Point origin;  // map pixel of texture pixel (0, 0)
  cv::Mat f1, f2, f3, low;
};

double HarmonicSum(const Blob& b, double theta) {
  double s = 0;
  for (int k = 0; k < 4; ++k) s += b.harm_amp[k] * std::cos((k + 2) * theta + b.harm_phase[k]);
  return s;
}
// HarmonicSum at the angle of (dx, dy) without trigonometry (cos/sin of k*theta by recurrence).
double HarmonicSumXY(const Blob& b, double dx, double dy, double r) {
  if (r < 1e-9) return HarmonicSum(b, 0);
  const double c1 = dx / r, s1 = dy / r;
  double ck = c1 * c1 - s1 * s1, sk = 2 * c1 * s1;  // k = 2
  double sum = 0;
  for (int k = 0; k < 4; ++k) {
    sum += b.harm_amp[k] * (ck * b.harm_cos[k] - sk * b.harm_sin[k]);
    const double cn = ck * c1 - sk * s1, sn = sk * c1 + ck * s1;
    ck = cn;
    sk = sn;
  }
  return sum;
}

double MaxHarmonic(const Blob& b) {
  double s = 0;
  for (double a : b.harm_amp) s += std::abs(a);
  return s;
}

BlobTexture MakeTexture(const Blob& b, double max_scale, const MapGeometry& g) {
  const double mpp = g.metres_per_px;
  const cv::Point2d c = g.ToMap(b.centre_m);
  const int half =
      static_cast<int>(std::ceil(b.radius_m * max_scale * 1.15 * (1 + MaxHarmonic(b)) / mpp)) + 3;
  BlobTexture t;
  t.origin = {static_cast<int>(std::floor(c.x)) - half, static_cast<int>(std::floor(c.y)) - half};
  const cv::Size size(2 * half + 2, 2 * half + 2);
  std::mt19937_64 rng(b.seed);
  double wl1 = 0.025, wl2 = 0.01, wl3 = 0.05;  // metres
  if (b.kind == BlobKind::kColony) {
    const double wl[] = {0.025, 0.012, 0.015, 0.04};
    wl1 = wl[b.style] * Uniform(rng, 0.7, 1.4);
  } else if (b.kind == BlobKind::kRock) {
    wl1 = 0.03, wl2 = 0.008, wl3 = 0.02;
  } else {
    wl1 = 0.008, wl2 = 0.004, wl3 = 0.08;
  }
  t.f1 = BandNoise(rng, size, wl1 / mpp);
  t.f2 = BandNoise(rng, size, wl2 / mpp);
  t.f3 = BandNoise(rng, size, wl3 / mpp);
  t.low = BandNoise(rng, size, std::max(4.0, b.radius_m / 2 / mpp));
  return t;
}

cv::Vec3f SamplePhoto(const cv::Mat& photo, float x, float y) {
  x = std::clamp(x, 0.0f, photo.cols - 1.001f);
  y = std::clamp(y, 0.0f, photo.rows - 1.001f);
  const int x0 = static_cast<int>(x), y0 = static_cast<int>(y);
  const float ax = x - x0, ay = y - y0;
  const auto& a = photo.at<cv::Vec3b>(y0, x0);
  const auto& b = photo.at<cv::Vec3b>(y0, x0 + 1);
  const auto& c = photo.at<cv::Vec3b>(y0 + 1, x0);
  const auto& d = photo.at<cv::Vec3b>(y0 + 1, x0 + 1);
  cv::Vec3f out;
  for (int k = 0; k < 3; ++k)
    out[k] = (a[k] * (1 - ax) + b[k] * ax) * (1 - ay) + (c[k] * (1 - ax) + d[k] * ax) * ay;
  return out;
}

void PaintBlob(const Blob& b, const BlobState& s, const BlobTexture& tex, const MapGeometry& g,
               const std::vector<cv::Mat>& photos, cv::Mat& bgr, cv::Mat& labels, cv::Mat& ids) {
  const double mpp = g.metres_per_px;
  const cv::Point2d c = g.ToMap(b.centre_m);
  const bool rubble = s.rubble;
  const double R = b.radius_m * s.scale * (rubble ? 1.15 : 1.0) / mpp;
  const int reach = static_cast<int>(std::ceil(R * (1 + MaxHarmonic(b)))) + 2;
  const int u0 = std::max(0, static_cast<int>(std::floor(c.x)) - reach);
  const int u1 = std::min(g.width_px - 1, static_cast<int>(std::floor(c.x)) + reach);
  const int v0 = std::max(0, static_cast<int>(std::floor(c.y)) - reach);
  const int v1 = std::min(g.height_px - 1, static_cast<int>(std::floor(c.y)) + reach);
  const float rim_px = static_cast<float>(0.02 / mpp);
  const cv::Mat* photo =
      b.photo >= 0 && b.photo < static_cast<int>(photos.size()) ? &photos[b.photo] : nullptr;
  Label label = kSand;
  switch (b.kind) {
    case BlobKind::kRock:
      label = kRock;
      break;
    case BlobKind::kAlgae:
      label = kAlgae;
      break;
    case BlobKind::kColony:
      label = rubble ? kRubble : (s.bleached ? kBleached : kColony);
      break;
  }
  // Parallel only for large blobs: a parallel region per small blob costs more than it saves.
  const bool big = static_cast<long>(v1 - v0 + 1) * (u1 - u0 + 1) > 250000;
#pragma omp parallel for schedule(static) if (big)
  for (int v = v0; v <= v1; ++v) {
    auto* out = bgr.ptr<cv::Vec3b>(v);
    auto* lab = labels.ptr<std::uint8_t>(v);
    auto* idp = ids.ptr<std::uint16_t>(v);
    const int tv = v - tex.origin.y;
    if (tv < 0 || tv >= tex.f1.rows) continue;
    for (int u = u0; u <= u1; ++u) {
      const int tu = u - tex.origin.x;
      if (tu < 0 || tu >= tex.f1.cols) continue;
      const double dx = u - c.x, dy = v - c.y;
      const double r = std::sqrt(dx * dx + dy * dy);
      const double Rt = R * (1 + HarmonicSumXY(b, dx, dy, r));
      const float edge = static_cast<float>(Rt - r);  // px inside the outline
      float alpha = std::clamp(edge + 0.5f, 0.0f, 1.0f);
      if (alpha <= 0) continue;
      const float f1 = tex.f1.at<float>(tv, tu), f2 = tex.f2.at<float>(tv, tu);
      const float f3 = tex.f3.at<float>(tv, tu), low = tex.low.at<float>(tv, tu);
      const float rim = 0.65f + 0.35f * Smoothstep(0, rim_px, edge);
      cv::Vec3f col;
      if (b.kind == BlobKind::kRock) {
        float val = 0.8f + 0.35f * f1 + 0.2f * f2 + 0.2f * low;
        col = b.colour * val;
        col = Mix3(col, cv::Vec3f(140, 115, 185), 0.7f * Smoothstep(0.45f, 0.6f, f3));
        col *= rim;
      } else if (b.kind == BlobKind::kAlgae) {
        const float t = static_cast<float>(r / std::max(Rt, 1e-6));
        const float cover = Smoothstep(-0.5f + 1.1f * t * t, -0.35f + 1.1f * t * t, f3);
        alpha *= cover;
        if (alpha <= 0.01f) continue;
        col = b.colour * (0.75f + 0.5f * f1 + 0.25f * f2 + 0.2f * low);
      } else if (rubble) {
        const float frag = Smoothstep(-0.05f, 0.15f, f1);
        col = Mix3(cv::Vec3f(85, 95, 105), cv::Vec3f(185, 192, 200) * (0.8f + 0.4f * f2), frag);
        col *= 0.9f + 0.2f * low;
      } else {
        float val = 1;
        switch (b.style) {
          case 0:
            val = 0.5f + 0.8f * std::pow(1 - std::min(1.0f, std::abs(f1) * 2.2f), 2.0f);
            break;
          case 1:
            val = 0.65f + 0.6f * Smoothstep(0.15f, 0.35f, f1);
            break;
          case 2:
            val = 0.95f - 0.55f * Smoothstep(0.3f, 0.45f, f1) + 0.15f * f2;
            break;
          default:
            val = 0.3f + 0.9f * Smoothstep(0.5f, 0.75f, 1 - std::abs(f1));
            break;
        }
        val *= 1 + 0.12f * f2;
        if (photo) {
          const float sx = (photo->cols - 1) / static_cast<float>(tex.f1.cols - 1);
          const float sy = (photo->rows - 1) / static_cast<float>(tex.f1.rows - 1);
          col = SamplePhoto(*photo, tu * sx, tv * sy);
          val = 1.0f + 0.1f * f2;
        } else {
          col = b.colour;
        }
        col *= val * (1 + 0.15f * low);
        if (s.bleached) {
          const float lum = std::clamp(val, 0.3f, 1.4f);
          col = Mix3(cv::Vec3f(215, 225, 232) * (0.7f + 0.3f * lum), col, 0.15f);
        }
        col *= rim;
      }
      const cv::Vec3b& under = out[u];
      for (int k = 0; k < 3; ++k)
        out[u][k] = cv::saturate_cast<std::uint8_t>(alpha * col[k] + (1 - alpha) * under[k]);
      if (alpha >= 0.5f) {
        lab[u] = label;
        idp[u] = static_cast<std::uint16_t>(b.id);
      }
    }
  }
}

}  // namespace

const std::vector<std::string>& LabelNames() {
  static const std::vector<std::string> names = {
      "sand", "rock", "colony", "algae", "bleached_colony", "rubble"};
  return names;
}

Seafloor PlanSeafloor(const SimulatorOptions& o, const MapGeometry& g, std::uint64_t seed,
                      int num_photos) {
  Seafloor sf;
  sf.geom = g;
  std::mt19937_64 rng(seed);
  sf.sand_seed = rng();
  sf.ripple_direction_rad = Uniform(rng, 0, kPi);
  const double area = (g.width_px * g.metres_per_px) * (g.height_px * g.metres_per_px);
  const auto& s = o.seafloor;
  auto place = [&](BlobKind kind, double density, double rmin, double rmax, int visit,
                   std::vector<Blob>& out) {
    const int n = static_cast<int>(std::llround(density * area));
    for (int i = 0; i < n; ++i) {
      Blob b;
      b.kind = kind;
      b.appear_visit = visit;
      b.centre_m = g.ToMetres({Uniform(rng, 0, g.width_px - 1), Uniform(rng, 0, g.height_px - 1)});
      b.radius_m = LogUniform(rng, rmin, rmax);
      const double irregular = kind == BlobKind::kAlgae  ? 0.15
                               : kind == BlobKind::kRock ? 0.2
                                                         : 0.16;
      for (int k = 0; k < 4; ++k) {
        b.harm_amp[k] = Uniform(rng, 0, irregular / (k + 1));
        b.harm_phase[k] = Uniform(rng, 0, 2 * kPi);
        b.harm_cos[k] = std::cos(b.harm_phase[k]);
        b.harm_sin[k] = std::sin(b.harm_phase[k]);
      }
      b.seed = rng();
      if (kind == BlobKind::kColony) {
        b.style = static_cast<int>(rng() % 4);
        b.colour = kColonyPalette[rng() % 8] * static_cast<float>(Uniform(rng, 0.8, 1.15));
        const double pick = Uniform(rng, 0, 1);
        if (num_photos > 0 && pick < s.texture_fraction)
          b.photo = static_cast<int>(rng() % num_photos);
      } else if (kind == BlobKind::kRock) {
        const float grey = static_cast<float>(Uniform(rng, 80, 130));
        b.colour =
            cv::Vec3f(grey * 0.95f, grey, grey * static_cast<float>(Uniform(rng, 1.0, 1.15)));
      } else {
        b.colour = kAlgaePalette[rng() % 4] * static_cast<float>(Uniform(rng, 0.8, 1.2));
      }
      out.push_back(b);
    }
  };
  std::vector<Blob> rocks, algae, colonies;
  place(BlobKind::kRock, s.rock_density_per_m2, s.rock_radius_min_m, s.rock_radius_max_m, 1, rocks);
  place(BlobKind::kAlgae, s.algae_density_per_m2, s.algae_radius_min_m, s.algae_radius_max_m, 1,
        algae);
  place(BlobKind::kColony, s.colony_density_per_m2, s.colony_radius_min_m, s.colony_radius_max_m, 1,
        colonies);
  for (int v = 2; v <= o.site.visits; ++v)
    place(BlobKind::kAlgae, o.change.new_algae_density_per_m2, s.algae_radius_min_m,
          s.algae_radius_max_m * 0.6, v, algae);
  for (auto* group : {&rocks, &algae, &colonies})
    sf.blobs.insert(sf.blobs.end(), group->begin(), group->end());
  if (sf.blobs.size() >= 65535)
    throw OptionError("simulator: " + std::to_string(sf.blobs.size()) +
                      " seafloor objects exceed the limit of 65534; lower the seafloor densities");
  for (size_t i = 0; i < sf.blobs.size(); ++i) sf.blobs[i].id = static_cast<int>(i) + 1;

  // Per-visit states.
  const auto& c = o.change;
  std::vector<BlobState> st(sf.blobs.size());
  for (size_t i = 0; i < st.size(); ++i) st[i].present = sf.blobs[i].appear_visit == 1;
  sf.states.push_back(st);
  sf.changes.push_back({});
  for (int v = 2; v <= o.site.visits; ++v) {
    ChangeCounts cc;
    std::mt19937_64 vr(Mix(seed ^ (0x51ed27ULL * v)));
    for (size_t i = 0; i < st.size(); ++i) {
      const Blob& b = sf.blobs[i];
      BlobState& x = st[i];
      const double r1 = Uniform(vr, 0, 1), r2 = Uniform(vr, 0, 1), r3 = Uniform(vr, 0.3, 1);
      if (b.kind == BlobKind::kAlgae) {
        if (b.appear_visit == v) {
          x.present = true;
          ++cc.algae_new;
        } else if (x.present && r1 < c.algae_spread_prob) {
          x.scale *= 1 + r3 * c.algae_spread_max;
          ++cc.algae_spread;
        }
      } else if (b.kind == BlobKind::kColony && x.present && !x.rubble) {
        double acc = c.bleach_prob;
        if (r1 < acc) {
          if (!x.bleached) ++cc.bleached;
          x.bleached = true;
        } else if (r1 < (acc += c.remove_prob)) {
          ++cc.removed;
          if (r2 < c.rubble_fraction) {
            x.rubble = true;
            ++cc.rubble;
          } else {
            x.present = false;
          }
        } else if (r1 < (acc += c.grow_prob)) {
          x.scale *= 1 + r3 * c.growth_max;
          ++cc.grown;
        } else if (r1 < (acc += c.shrink_prob)) {
          x.scale *= std::max(0.2, 1 - r3 * c.growth_max);
          ++cc.shrunk;
        }
      }
    }
    sf.states.push_back(st);
    sf.changes.push_back(cc);
  }
  return sf;
}

cv::Mat RenderSand(const Seafloor& sf, const SimulatorOptions& o) {
  const MapGeometry& g = sf.geom;
  const double mpp = g.metres_per_px;
  std::mt19937_64 rng(sf.sand_seed);
  const cv::Size full(g.width_px, g.height_px);
  constexpr int kLo = 8;  // low-frequency fields are stored at 1/8 resolution
  const cv::Size lo((g.width_px + kLo - 1) / kLo + 1, (g.height_px + kLo - 1) / kLo + 1);
  const double lo_mpp = mpp * kLo;
  const cv::Mat albedo_lo = Fbm(rng, lo, 4.0 / lo_mpp, std::max(2.0, 0.3 / lo_mpp));
  const cv::Mat hue_lo = Fbm(rng, lo, 3.0 / lo_mpp, std::max(2.0, 0.5 / lo_mpp));
  const cv::Mat warp_lo = Fbm(rng, lo, 1.5 / lo_mpp, std::max(2.0, 0.3 / lo_mpp));
  const cv::Mat amp_lo = Fbm(rng, lo, 2.5 / lo_mpp, std::max(2.0, 0.6 / lo_mpp));
  // High-frequency detail at full resolution: octaves from ~20 cm down to 3 px.
  const cv::Mat hi = Fbm(rng, full, std::max(3.0, 0.2 / mpp), 3.0, 0.75);
  const cv::Mat pebbles = BandNoise(rng, full, std::max(2.5, 0.012 / mpp));
  const std::uint64_t grain_seed = rng();
  const double k_ripple = 2 * kPi / o.seafloor.ripple_wavelength_m;
  const double cd = std::cos(sf.ripple_direction_rad), sd = std::sin(sf.ripple_direction_rad);
  const float strength = static_cast<float>(o.seafloor.ripple_strength);
  const cv::Vec3f light(150, 182, 205), grey(128, 145, 160), dark(95, 115, 135);
  cv::Mat out(full, CV_8UC3);
#pragma omp parallel for schedule(static)
  for (int v = 0; v < g.height_px; ++v) {
    auto* row = out.ptr<cv::Vec3b>(v);
    const float* hrow = hi.ptr<float>(v);
    const float* prow = pebbles.ptr<float>(v);
    const float lv = static_cast<float>(v) / kLo;
    for (int u = 0; u < g.width_px; ++u) {
      const float lu = static_cast<float>(u) / kLo;
      const float a_lo = Bilinear(albedo_lo, lu, lv);
      const float h_lo = Bilinear(hue_lo, lu, lv);
      const float w_lo = Bilinear(warp_lo, lu, lv);
      const float m_lo = std::clamp(0.5f + 1.4f * Bilinear(amp_lo, lu, lv), 0.0f, 1.0f);
      const double x = g.x0_m + u * mpp, y = g.y0_m - v * mpp;
      const double phase = k_ripple * (x * cd + y * sd) + 6.0 * w_lo;
      // Asymmetric ripple profile and its slope (lit and shadowed flanks).
      const double sp = std::sin(phase), cp = std::cos(phase);  // one sincos
      const double s2 = 2 * sp * cp, c2 = cp * cp - sp * sp;
      const float ripple = static_cast<float>(sp + 0.3 * (s2 * 0.764842187 + c2 * 0.644217687));
      const float slope = static_cast<float>(cp);
      float val = 1.0f + 0.22f * a_lo + 0.16f * hrow[u] + 0.07f * HashNoise(grain_seed, u, v);
      val *= 1.0f + strength * m_lo * (0.12f * ripple + 0.18f * slope);
      cv::Vec3f col = Mix3(light, grey, std::clamp(0.5f + 1.2f * h_lo, 0.0f, 1.0f));
      col = Mix3(col, dark, 0.8f * Smoothstep(0.45f, 0.6f, prow[u]));
      col *= val;
      row[u] = cv::Vec3b(cv::saturate_cast<std::uint8_t>(col[0]),
                         cv::saturate_cast<std::uint8_t>(col[1]),
                         cv::saturate_cast<std::uint8_t>(col[2]));
    }
  }
  return out;
}

void RenderVisitMap(const Seafloor& sf, int visit, const cv::Mat& sand,
                    const std::vector<cv::Mat>& photos, cv::Mat& bgr, cv::Mat& labels,
                    cv::Mat& ids) {
  if (visit < 1 || visit > static_cast<int>(sf.states.size()))
    throw Error("RenderVisitMap: visit " + std::to_string(visit) + " out of range");
  sand.copyTo(bgr);
  labels = cv::Mat::zeros(sand.size(), CV_8U);
  ids = cv::Mat::zeros(sand.size(), CV_16U);
  const auto& states = sf.states[visit - 1];
  for (size_t i = 0; i < sf.blobs.size(); ++i) {
    const BlobState& s = states[i];
    if (!s.present) continue;
    double max_scale = 1;
    for (const auto& vs : sf.states) max_scale = std::max(max_scale, vs[i].scale);
    const BlobTexture tex = MakeTexture(sf.blobs[i], max_scale, sf.geom);
    PaintBlob(sf.blobs[i], s, tex, sf.geom, photos, bgr, labels, ids);
  }
}

}  // namespace underloc::simulate
