#include "underloc/onnx/model_registry.h"

#include <algorithm>
#include <array>
#include <cstdint>
#include <cstdio>
#include <fstream>
#include <regex>

#include "underloc/core/error.h"

namespace underloc::onnx {

namespace fs = std::filesystem;

const std::vector<ModelInfo>& ModelRegistry() {
  static const std::vector<ModelInfo> registry = {
      {"xfeat",
       "local features",
       "--features xfeat --models DIR",
       "xfeat_<K>_640x360.onnx (K = baked-in top-k; the file with K = --max-keypoints, else the "
       "largest K below it)",
       "images float32 [1,3,640,360] (NCHW: 640 rows, 360 columns) -> keypoints [N,2] (x,y), "
       "descriptors [N,64] (unit length), scores [N]",
       "working BGR image resized to 360x640 as it is (orientation stretch; option auto transposes "
       "a landscape image first), RGB / 255; keypoints mapped back to working pixels with the "
       "pixel-centre convention (incl. the graph's multiple-of-32 resize); strongest "
       "--max-keypoints kept",
       "https://github.com/verlab/accelerated_features (weights; ONNX export of XFeat)",
       "Apache-2.0",
       {{"xfeat_1024_640x360.onnx",
         "1cedb09368994d8fe9721ce352f027537ec5179dde423728fe5aab71f52c99cd"},
        {"xfeat_2048_640x360.onnx",
         "78038a53f1f095a67ed1a0be424a5a5e7e64df4cc572e269df9de5d60c564fba"}}},
      {"lighterglue",
       "matcher",
       "--matcher lighterglue --models DIR",
       "lighterglue*.onnx",
       "kpts0 [1,N0,2], kpts1 [1,N1,2], desc0 [1,N0,64], desc1 [1,N1,64] (float32) -> matches "
       "[M,2] int64, scores [M] (3 layers, filter threshold 0.1 inside)",
       "keypoints normalised as LightGlue does: (k - size/2) / (max(size)/2), size = working image",
       "https://github.com/verlab/accelerated_features (LighterGlue weights; ONNX export)",
       "Apache-2.0",
       {{"lighterglue_L3.onnx",
         "a721f366f54b20328fa98c799cc31478edb1c31f0c941528df3d363c3753760d"}}},
      {"superpoint",
       "local features",
       "--features superpoint --models DIR",
       "superpoint*.onnx",
       "image float32 [1,1,H,W] (H,W multiples of 8) -> sparse: keypoints [1,N,2] (int64 or "
       "float), scores [1,N], descriptors [1,N,256] (LightGlue-ONNX legacy export); or dense: "
       "scores [1,H,W] or [1,65,H/8,W/8] + descriptors [1,256,H/8,W/8]",
       "grey / 255, working image resized to multiples of 8 (resize_long_side 0 = working size; "
       "LightGlue's default is 1024); dense maps: NMS radius 4, threshold 0.0005, border 4, top-k, "
       "bilinear descriptor sampling + L2 norm in C++",
       "https://github.com/fabio-sim/LightGlue-ONNX (releases: superpoint.onnx); original weights "
       "https://github.com/magicleap/SuperPointPretrainedNetwork",
       "NON-COMMERCIAL: Magic Leap's SuperPoint weights are licensed for non-commercial research "
       "use only",
       {}},
      {"lightglue",
       "matcher",
       "--matcher lightglue --models DIR",
       "lightglue*.onnx",
       "LightGlue-ONNX legacy: kpts0 [1,N0,2], kpts1, desc0 [1,N0,D], desc1 -> matches0 [M,2], "
       "mscores0 [M]; COLMAP: + image_size0, image_size1 -> matches0 [N0] (-1 = none), mscores0",
       "legacy: keypoints normalised (k - size/2) / (max(size)/2) (option: 2k/size - 1); COLMAP: "
       "raw working-image pixels plus [w,h]",
       "https://github.com/fabio-sim/LightGlue-ONNX (releases), https://github.com/colmap/colmap "
       "(LightGlue ONNX for COLMAP); weights https://github.com/cvg/LightGlue",
       "Apache-2.0 (LightGlue weights); used with SuperPoint features the SuperPoint licence "
       "(non-commercial) applies too",
       {}},
      {"superpoint_lightglue",
       "matcher",
       "library: LightGlueEndToEnd",
       "superpoint_lightglue*.onnx (end-to-end)",
       "images float32 [B,1,H,W] (B even; 2k, 2k+1 a pair; H,W multiples of 8) -> keypoints "
       "[B,N,2], matches [M,3] (pair, idx0, idx1), mscores [M]",
       "grey / 255, all images resized to one size",
       "https://github.com/fabio-sim/LightGlue-ONNX",
       "NON-COMMERCIAL (SuperPoint weights) + Apache-2.0 (LightGlue)",
       {}},
      {"megaloc",
       "global descriptor",
       "preset megaloc / megaloc-native / megaloc-colmap",
       "any .onnx given as model_path",
       "input [1,3,H,W] float32 -> [1,8448] (L2-normalised)",
       "megaloc: 322x322 + ImageNet mean/std; megaloc-native: native size rounded to a multiple of "
       "14 + ImageNet; megaloc-colmap: 518x518, no normalisation",
       "https://github.com/gmberton/MegaLoc (export with torch.onnx), or COLMAP's MegaLoc ONNX "
       "export (https://github.com/colmap/colmap)",
       "MIT (MegaLoc); DINOv2 backbone Apache-2.0",
       {}},
      {"mixvpr",
       "global descriptor",
       "preset mixvpr",
       "any .onnx",
       "input [1,3,320,320] -> [1,4096]",
       "320x320, ImageNet mean/std",
       "https://github.com/amaralibey/MixVPR (export with torch.onnx)",
       "MIT (see repository)",
       {}},
      {"cosplace",
       "global descriptor",
       "preset cosplace",
       "any .onnx",
       "input [1,3,512,512] -> [1,D], D 512-2048 by backbone",
       "512x512, ImageNet mean/std",
       "https://github.com/gmberton/CosPlace (export with torch.onnx)",
       "MIT (see repository)",
       {}},
      {"netvlad",
       "global descriptor",
       "preset netvlad",
       "any .onnx",
       "input [1,3,480,640] -> [1,4096] (PCA) or [1,32768] (set dim)",
       "640x480, ImageNet mean/std",
       "https://github.com/Relja/netvlad (original), PyTorch ports (export with torch.onnx)",
       "see the repository of the weights you use",
       {}},
      {"cricavpr",
       "global descriptor",
       "preset cricavpr",
       "any .onnx",
       "input [1,3,224,224] -> [1,10752]",
       "224x224, ImageNet mean/std",
       "https://github.com/Lu-Feng/CricaVPR (export with torch.onnx)",
       "see the repository (check before commercial use)",
       {}},
      {"custom",
       "global descriptor",
       "preset custom",
       "any .onnx",
       "input [1,3,H,W] -> [1,D] or [D]",
       "given by the user: size policy (fixed WxH or multiple of m), mean/std, rgb|bgr, output "
       "name, dimension",
       "your own export",
       "yours",
       {}},
  };
  return registry;
}

nlohmann::json ModelInfoToJson(const ModelInfo& m) {
  nlohmann::json files = nlohmann::json::array();
  for (const auto& f : m.known_files) files.push_back({{"name", f.name}, {"sha256", f.sha256}});
  return {{"name", m.name},          {"kind", m.kind},         {"use", m.use},
          {"files", m.file_pattern}, {"contract", m.contract}, {"preprocessing", m.preprocessing},
          {"source", m.source},      {"licence", m.licence},   {"known_files", files}};
}

namespace {
// FIPS 180-4 SHA-256.
class Sha256 {
 public:
  void Update(const unsigned char* p, size_t n) {
    total_ += n;
    while (n > 0) {
      const size_t take = std::min(n, 64 - fill_);
      std::copy(p, p + take, buf_.begin() + fill_);
      fill_ += take;
      p += take;
      n -= take;
      if (fill_ == 64) {
        Block(buf_.data());
        fill_ = 0;
      }
    }
  }
  std::string Hex() {
    const uint64_t bits = total_ * 8;
    const unsigned char pad = 0x80;
    Update(&pad, 1);
    const unsigned char zero = 0;
    while (fill_ != 56) Update(&zero, 1);
    unsigned char len[8];
    for (int k = 0; k < 8; ++k) len[k] = static_cast<unsigned char>(bits >> (56 - 8 * k));
    Update(len, 8);
    char out[65];
    for (int k = 0; k < 8; ++k) std::snprintf(out + 8 * k, 9, "%08x", h_[k]);
    return std::string(out, 64);
  }

 private:
  static uint32_t Rotr(uint32_t x, int n) { return (x >> n) | (x << (32 - n)); }
  void Block(const unsigned char* b) {
    static const uint32_t k[64] = {
        0x428a2f98, 0x71374491, 0xb5c0fbcf, 0xe9b5dba5, 0x3956c25b, 0x59f111f1, 0x923f82a4,
        0xab1c5ed5, 0xd807aa98, 0x12835b01, 0x243185be, 0x550c7dc3, 0x72be5d74, 0x80deb1fe,
        0x9bdc06a7, 0xc19bf174, 0xe49b69c1, 0xefbe4786, 0x0fc19dc6, 0x240ca1cc, 0x2de92c6f,
        0x4a7484aa, 0x5cb0a9dc, 0x76f988da, 0x983e5152, 0xa831c66d, 0xb00327c8, 0xbf597fc7,
        0xc6e00bf3, 0xd5a79147, 0x06ca6351, 0x14292967, 0x27b70a85, 0x2e1b2138, 0x4d2c6dfc,
        0x53380d13, 0x650a7354, 0x766a0abb, 0x81c2c92e, 0x92722c85, 0xa2bfe8a1, 0xa81a664b,
        0xc24b8b70, 0xc76c51a3, 0xd192e819, 0xd6990624, 0xf40e3585, 0x106aa070, 0x19a4c116,
        0x1e376c08, 0x2748774c, 0x34b0bcb5, 0x391c0cb3, 0x4ed8aa4a, 0x5b9cca4f, 0x682e6ff3,
        0x748f82ee, 0x78a5636f, 0x84c87814, 0x8cc70208, 0x90befffa, 0xa4506ceb, 0xbef9a3f7,
        0xc67178f2};
    uint32_t w[64];
    for (int t = 0; t < 16; ++t)
      w[t] = (uint32_t(b[4 * t]) << 24) | (uint32_t(b[4 * t + 1]) << 16) |
             (uint32_t(b[4 * t + 2]) << 8) | uint32_t(b[4 * t + 3]);
    for (int t = 16; t < 64; ++t) {
      const uint32_t s0 = Rotr(w[t - 15], 7) ^ Rotr(w[t - 15], 18) ^ (w[t - 15] >> 3);
      const uint32_t s1 = Rotr(w[t - 2], 17) ^ Rotr(w[t - 2], 19) ^ (w[t - 2] >> 10);
      w[t] = w[t - 16] + s0 + w[t - 7] + s1;
    }
    uint32_t a = h_[0], bb = h_[1], c = h_[2], d = h_[3], e = h_[4], f = h_[5], g = h_[6],
             h = h_[7];
    for (int t = 0; t < 64; ++t) {
      const uint32_t S1 = Rotr(e, 6) ^ Rotr(e, 11) ^ Rotr(e, 25);
      const uint32_t ch = (e & f) ^ (~e & g);
      const uint32_t t1 = h + S1 + ch + k[t] + w[t];
      const uint32_t S0 = Rotr(a, 2) ^ Rotr(a, 13) ^ Rotr(a, 22);
      const uint32_t maj = (a & bb) ^ (a & c) ^ (bb & c);
      const uint32_t t2 = S0 + maj;
      h = g;
      g = f;
      f = e;
      e = d + t1;
      d = c;
      c = bb;
      bb = a;
      a = t1 + t2;
    }
    h_[0] += a;
    h_[1] += bb;
    h_[2] += c;
    h_[3] += d;
    h_[4] += e;
    h_[5] += f;
    h_[6] += g;
    h_[7] += h;
  }
  uint32_t h_[8] = {0x6a09e667, 0xbb67ae85, 0x3c6ef372, 0xa54ff53a,
                    0x510e527f, 0x9b05688c, 0x1f83d9ab, 0x5be0cd19};
  std::array<unsigned char, 64> buf_{};
  size_t fill_ = 0;
  uint64_t total_ = 0;
};
}  // namespace

std::string Sha256Hex(const std::string& bytes) {
  Sha256 s;
  s.Update(reinterpret_cast<const unsigned char*>(bytes.data()), bytes.size());
  return s.Hex();
}

std::string Sha256File(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw Error("cannot read " + path.string() + " for sha256");
  Sha256 s;
  std::vector<char> buf(1 << 16);
  while (in) {
    in.read(buf.data(), static_cast<std::streamsize>(buf.size()));
    const std::streamsize got = in.gcount();
    if (got > 0)
      s.Update(reinterpret_cast<const unsigned char*>(buf.data()), static_cast<size_t>(got));
  }
  if (in.bad()) throw Error("read error in " + path.string() + " while hashing");
  return s.Hex();
}

std::vector<ModelFileCheck> CheckModelDir(const fs::path& dir) {
  if (!fs::is_directory(dir)) throw Error("model folder not found: " + dir.string());
  std::vector<fs::path> files;
  for (const auto& e : fs::directory_iterator(dir))
    if (e.is_regular_file() && e.path().extension() == ".onnx") files.push_back(e.path());
  std::sort(files.begin(), files.end());
  std::vector<ModelFileCheck> out;
  static const std::regex xfeat_re("xfeat_[0-9]+_.*\\.onnx");
  for (const auto& p : files) {
    ModelFileCheck c;
    c.path = p;
    const std::string name = p.filename().string();
    for (const auto& m : ModelRegistry())
      for (const auto& k : m.known_files)
        if (k.name == name) {
          c.model = m.name;
          c.expected = k.sha256;
        }
    if (c.model.empty()) {
      if (std::regex_match(name, xfeat_re))
        c.model = "xfeat";
      else if (name.rfind("lighterglue", 0) == 0)
        c.model = "lighterglue";
      else if (name.rfind("superpoint_lightglue", 0) == 0)
        c.model = "superpoint_lightglue";
      else if (name.rfind("superpoint", 0) == 0)
        c.model = "superpoint";
      else if (name.rfind("lightglue", 0) == 0)
        c.model = "lightglue";
    }
    c.sha256 = Sha256File(p);
    out.push_back(std::move(c));
  }
  return out;
}

}  // namespace underloc::onnx
