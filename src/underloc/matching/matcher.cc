#include "underloc/matching/matcher.h"

#include <Eigen/Core>
#ifdef _OPENMP
#include <omp.h>
#endif
#include <cmath>
#include <exception>
#include <limits>
#include <map>
#include <mutex>
#include <opencv2/features2d.hpp>
#include <opencv2/flann.hpp>
#include <sstream>

#include "underloc/core/error.h"
#include "underloc/core/json_fields.h"

namespace underloc {

void MatcherOptions::Check() const {
  if (!(ratio > 0 && ratio <= 1)) throw OptionError("matcher.ratio must be in (0, 1]");
  if (backend != "gemm" && backend != "flann")
    throw OptionError("matcher.backend must be gemm or flann, got '" + backend + "'");
  if (threads < 1 || threads > 1024) throw OptionError("matcher.threads must be in [1, 1024]");
}

std::string MatcherOptions::Tag() const {
  std::ostringstream s;
  s << type << ",ratio" << ratio << (mutual ? ",mutual" : "") << "," << backend;
  return s.str();
}

nlohmann::json MatcherOptions::ToJson() const {
  return {{"type", type},       {"ratio", ratio},         {"mutual", mutual},
          {"backend", backend}, {"model_dir", model_dir}, {"threads", threads}};
}

MatcherOptions MatcherOptions::FromJson(const nlohmann::json& j) {
  const JsonFields f(j, "matcher");
  MatcherOptions o;
  f.Get("type", o.type);
  f.Get("ratio", o.ratio);
  f.Get("mutual", o.mutual);
  f.Get("backend", o.backend);
  f.Get("model_dir", o.model_dir);
  f.Get("threads", o.threads);
  o.Check();
  return o;
}

std::string MatcherTag(const Matcher& matcher, const MatcherOptions& options) {
  const std::string model = matcher.ModelId();
  return model.empty() ? options.Tag() : options.Tag() + ";model=" + model;
}

namespace {

using RowMat = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

// The scans below run once per entry of the N0 x N1 distance matrix, as often as the GEMM's
// multiply-adds divided by the descriptor length: they are written for the vectoriser
// (`omp simd`, branch-free selects) and compiled for AVX-512, AVX2 and baseline SSE2, picked at
// run time. A select `v < m ? v : m` ignores NaN in v, like the comparisons it replaces.
// A TSan build gets the baseline only: the clones' ifunc resolvers run while the program is
// relocated, before the TSan runtime is initialised, and clang instruments them.
#if defined(__has_feature)
#if __has_feature(thread_sanitizer)
#define UNDERLOC_NO_SIMD_CLONES
#endif
#endif
#if defined(__SANITIZE_THREAD__)
#define UNDERLOC_NO_SIMD_CLONES
#endif
#if defined(__x86_64__) && defined(__GNUC__) && !defined(UNDERLOC_NO_SIMD_CLONES)
#define UNDERLOC_SIMD_CLONES __attribute__((target_clones("avx512f", "avx2", "default")))
#else
#define UNDERLOC_SIMD_CLONES  // other architectures: the baseline vector ISA only
#endif

// In place: e[j] = |a_i|^2 + |b_j|^2 - 2 a_i.b_j (squared distance, from the dot product e[j]);
// column minima (bd) and their first row (back) updated with row i. Returns the row's minimum
// (`init` when every distance is NaN).
UNDERLOC_SIMD_CLONES
float DistanceRow(float* __restrict e, const float* __restrict nb, float nai, int i, int n,
                  float* __restrict bd, int* __restrict back, float init) {
  float m = init;
#pragma omp simd reduction(min : m)
  for (int j = 0; j < n; ++j) {
    const float d = nai + nb[j] - 2.f * e[j];
    e[j] = d;
    const bool closer = d < bd[j];
    bd[j] = closer ? d : bd[j];
    back[j] = closer ? i : back[j];
    m = d < m ? d : m;
  }
  return m;
}

// First j with v[j] == x, or -1: blocks of 64 tested with a vectorised any-equal first.
UNDERLOC_SIMD_CLONES
int FirstIndexOf(const float* __restrict v, int n, float x) {
  constexpr int kBlock = 64;
  for (int j0 = 0; j0 < n; j0 += kBlock) {
    const int j1 = std::min(n, j0 + kBlock);
    int found = 0;
#pragma omp simd reduction(| : found)
    for (int j = j0; j < j1; ++j) found |= v[j] == x;
    if (found)
      for (int j = j0; j < j1; ++j)
        if (v[j] == x) return j;
  }
  return -1;
}

// Smallest value of v[0..n) (NaN never wins; `init` when there is none).
UNDERLOC_SIMD_CLONES
float MinOf(const float* __restrict v, int n, float init) {
  float m = init;
#pragma omp simd reduction(min : m)
  for (int j = 0; j < n; ++j) m = v[j] < m ? v[j] : m;
  return m;
}

// For every row i of `a`: nearest and second nearest rows of `b` (squared L2), exact; for every
// row j of `b`: its nearest row of `a`. Ties go to the lower index. The dot products are computed
// in blocks of rows (one GEMM each) so the working buffer stays in cache and no N0 x N1 matrix is
// allocated; every scan over a block row is vectorisable.
void NearestTwoGemm(const cv::Mat& a, const cv::Mat& b, int threads, std::vector<int>* nn,
                    std::vector<float>* d1, std::vector<float>* d2, std::vector<int>* back_nn) {
  constexpr float kMax = std::numeric_limits<float>::max();
  constexpr int kBlockRows = 256;  // 256 x 2048 floats: 2 MB, one core's L2
  Eigen::Map<const RowMat> A(a.ptr<float>(), a.rows, a.cols);
  Eigen::Map<const RowMat> B(b.ptr<float>(), b.rows, b.cols);
  const Eigen::VectorXf na = A.rowwise().squaredNorm();
  const Eigen::VectorXf nb = B.rowwise().squaredNorm();
  const int n0 = a.rows, n1 = b.rows;
  nn->assign(n0, -1);
  d1->assign(n0, kMax);
  d2->assign(n0, kMax);
  const int blocks = (n0 + kBlockRows - 1) / kBlockRows;
  const int nt = std::max(1, std::min(threads, blocks));
  // Column minima per thread over its (contiguous, ascending) range of blocks; merged below in
  // thread order, so ties still go to the lowest row whatever the thread count.
  std::vector<std::vector<float>> back_d(nt, std::vector<float>(n1, kMax));
  std::vector<std::vector<int>> back(nt, std::vector<int>(n1, -1));
  int team = 1;  // threads that actually ran (fewer than nt inside an active parallel region)
  std::exception_ptr failure;
#pragma omp parallel num_threads(nt) if (nt > 1)
  {
#ifdef _OPENMP
    const int t = omp_get_thread_num(), size = omp_get_num_threads();
#else
    const int t = 0, size = 1;
#endif
    if (t == 0) team = size;
    try {
      const int first = blocks * t / size, last = blocks * (t + 1) / size;
      int* bk = back[t].data();
      float* bd = back_d[t].data();
      RowMat S(std::min(kBlockRows, n0), n1);
      for (int blk = first; blk < last; ++blk) {
        const int r0 = blk * kBlockRows;
        const int rows = std::min(kBlockRows, n0 - r0);
        S.topRows(rows).noalias() = A.middleRows(r0, rows) * B.transpose();
        for (int r = 0; r < rows; ++r) {
          const int i = r0 + r;
          float* e = S.row(r).data();
          const float b1 = DistanceRow(e, nb.data(), na[i], i, n1, bd, bk, kMax);
          const int j1 = FirstIndexOf(e, n1, b1);
          if (j1 < 0) continue;  // every distance NaN
          e[j1] = kMax;          // the second nearest: the minimum of the others
          const float b2 = MinOf(e, n1, kMax);
          (*nn)[i] = j1;
          (*d1)[i] = std::max(b1, 0.f);
          (*d2)[i] = std::max(b2, 0.f);
        }
      }
    } catch (...) {  // e.g. bad_alloc: must not leave the parallel region
#pragma omp critical(underloc_match_failure)
      if (!failure) failure = std::current_exception();
    }
  }
  if (failure) std::rethrow_exception(failure);
  *back_nn = std::move(back[0]);
  for (int t = 1; t < team; ++t)
    for (int j = 0; j < n1; ++j)
      if (back_d[t][j] < back_d[0][j]) {
        back_d[0][j] = back_d[t][j];
        (*back_nn)[j] = back[t][j];
      }
}

void NearestTwoKnn(const cv::Mat& a, const cv::Mat& b, bool binary, std::vector<int>* nn,
                   std::vector<float>* d1, std::vector<float>* d2, std::vector<int>* back_nn) {
  cv::Ptr<cv::DescriptorMatcher> m;
  if (binary)
    m = cv::BFMatcher::create(cv::NORM_HAMMING);
  else
    m = cv::makePtr<cv::FlannBasedMatcher>(cv::makePtr<cv::flann::KDTreeIndexParams>(4),
                                           cv::makePtr<cv::flann::SearchParams>(64));
  std::vector<std::vector<cv::DMatch>> fw, bw;
  m->knnMatch(a, b, fw, 2);
  m->knnMatch(b, a, bw, 1);
  nn->assign(a.rows, -1);
  d1->assign(a.rows, std::numeric_limits<float>::max());
  d2->assign(a.rows, std::numeric_limits<float>::max());
  back_nn->assign(b.rows, -1);
  for (int i = 0; i < a.rows; ++i) {
    if (fw[i].empty()) continue;
    (*nn)[i] = fw[i][0].trainIdx;
    // Squared, like the GEMM path, so the ratio test below is uniform.
    (*d1)[i] = fw[i][0].distance * fw[i][0].distance;
    if (fw[i].size() > 1) (*d2)[i] = fw[i][1].distance * fw[i][1].distance;
  }
  for (int j = 0; j < b.rows; ++j)
    if (!bw[j].empty()) (*back_nn)[j] = bw[j][0].trainIdx;
}

class MnnMatcher : public Matcher {
 public:
  explicit MnnMatcher(const MatcherOptions& o) : opt_(o) {}
  std::vector<FeatureMatch> Match(const LocalFeatures& a, const LocalFeatures& b) const override {
    return MatchMutualNearestNeighbour(a, b, opt_);
  }
  std::string Name() const override { return "mnn"; }

 private:
  MatcherOptions opt_;
};

std::mutex& RegistryMutex() {
  static std::mutex m;
  return m;
}
std::map<std::string, MatcherFactory>& Registry() {
  static std::map<std::string, MatcherFactory> r = {
      {"mnn", [](const MatcherOptions& o) { return std::make_unique<MnnMatcher>(o); }}};
  return r;
}

}  // namespace

std::vector<FeatureMatch> MatchMutualNearestNeighbour(const LocalFeatures& a,
                                                      const LocalFeatures& b,
                                                      const MatcherOptions& opt) {
  std::vector<FeatureMatch> out;
  if (a.size() == 0 || b.size() == 0) return out;
  if (a.descriptors.type() != b.descriptors.type() || a.descriptors.cols != b.descriptors.cols)
    throw Error("cannot match descriptors of different kinds: " + a.type + " vs " + b.type);
  std::vector<int> nn, back;
  std::vector<float> d1, d2;
  const bool binary = a.binary();
  if (!binary && opt.backend == "gemm") {
    cv::Mat ca = a.descriptors.isContinuous() ? a.descriptors : a.descriptors.clone();
    cv::Mat cb = b.descriptors.isContinuous() ? b.descriptors : b.descriptors.clone();
    NearestTwoGemm(ca, cb, opt.threads, &nn, &d1, &d2, &back);
  } else {
    NearestTwoKnn(a.descriptors, b.descriptors, binary, &nn, &d1, &d2, &back);
  }
  const float r2 = static_cast<float>(opt.ratio * opt.ratio);
  for (int i = 0; i < a.size(); ++i) {
    const int j = nn[i];
    if (j < 0) continue;
    if (!std::isfinite(d1[i])) continue;  // NaN descriptors never match
    if (opt.ratio < 1 && b.size() > 1 && !(d1[i] < r2 * d2[i])) continue;
    if (opt.mutual && back[j] != i) continue;
    out.push_back({i, j, std::sqrt(d1[i])});
  }
  return out;
}

void RegisterMatcher(const std::string& type, MatcherFactory factory) {
  std::lock_guard lock(RegistryMutex());
  Registry()[type] = std::move(factory);
}

std::unique_ptr<Matcher> CreateMatcher(const MatcherOptions& options) {
  options.Check();
  std::lock_guard lock(RegistryMutex());
  auto it = Registry().find(options.type);
  if (it == Registry().end()) {
    std::string known;
    for (const auto& [k, v] : Registry()) known += (known.empty() ? "" : ", ") + k;
    throw OptionError("unknown matcher '" + options.type + "' (known: " + known + ")");
  }
  return it->second(options);
}

}  // namespace underloc
