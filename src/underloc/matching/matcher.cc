#include "underloc/matching/matcher.h"

#include <Eigen/Core>
#include <cmath>
#include <limits>
#include <map>
#include <mutex>
#include <opencv2/features2d.hpp>
#include <opencv2/flann.hpp>
#include <sstream>

#include "underloc/core/error.h"

namespace underloc {

void MatcherOptions::Check() const {
  if (!(ratio > 0 && ratio <= 1)) throw OptionError("matcher.ratio must be in (0, 1]");
  if (backend != "gemm" && backend != "flann")
    throw OptionError("matcher.backend must be gemm or flann, got '" + backend + "'");
}

std::string MatcherOptions::Tag() const {
  std::ostringstream s;
  s << type << ",ratio" << ratio << (mutual ? ",mutual" : "") << "," << backend;
  return s.str();
}

nlohmann::json MatcherOptions::ToJson() const {
  return {{"type", type}, {"ratio", ratio}, {"mutual", mutual}, {"backend", backend}};
}

namespace {

using RowMat = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

// For every row i of `a`: nearest and second nearest rows of `b` (squared L2), exact.
void NearestTwoGemm(const cv::Mat& a, const cv::Mat& b, std::vector<int>* nn,
                    std::vector<float>* d1, std::vector<float>* d2, std::vector<int>* back_nn) {
  Eigen::Map<const RowMat> A(a.ptr<float>(), a.rows, a.cols);
  Eigen::Map<const RowMat> B(b.ptr<float>(), b.rows, b.cols);
  const Eigen::VectorXf na = A.rowwise().squaredNorm();
  const Eigen::VectorXf nb = B.rowwise().squaredNorm();
  RowMat S = A * B.transpose();  // N0 x N1 dot products
  const int n0 = a.rows, n1 = b.rows;
  nn->assign(n0, -1);
  d1->assign(n0, std::numeric_limits<float>::max());
  d2->assign(n0, std::numeric_limits<float>::max());
  back_nn->assign(n1, -1);
  std::vector<float> back_d(n1, std::numeric_limits<float>::max());
  for (int i = 0; i < n0; ++i) {
    const float* s = S.row(i).data();
    float b1 = std::numeric_limits<float>::max(), b2 = b1;
    int j1 = -1;
    for (int j = 0; j < n1; ++j) {
      const float d = na[i] + nb[j] - 2.f * s[j];
      if (d < b1) {
        b2 = b1;
        b1 = d;
        j1 = j;
      } else if (d < b2) {
        b2 = d;
      }
      if (d < back_d[j]) {
        back_d[j] = d;
        (*back_nn)[j] = i;
      }
    }
    (*nn)[i] = j1;
    (*d1)[i] = std::max(b1, 0.f);
    (*d2)[i] = std::max(b2, 0.f);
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
    NearestTwoGemm(ca, cb, &nn, &d1, &d2, &back);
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
