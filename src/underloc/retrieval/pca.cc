#include "underloc/retrieval/pca.h"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>
#include <vector>

#include "underloc/core/error.h"
#include "underloc/core/json_fields.h"

namespace underloc {

namespace {

constexpr double kDefaultEps = PcaWhiteningOptions{}.eps;
constexpr char kFormat[] = "underloc.pca_whitening.v1";
// Eigenvalues below this fraction of the largest are numerically zero: their directions are not
// determined by the data (and the Gram trick would divide by ~0).
constexpr double kRankTolerance = 1e-10;
constexpr Eigen::Index kBlock = 512;  // columns (Gram) or rows (covariance) per pass

std::string Num(double v) {
  std::ostringstream s;
  s << v;
  return s.str();
}

// Flips `v` so that its largest-magnitude component (first one on ties) is positive.
void FixSign(Eigen::Ref<Eigen::VectorXd> v) {
  Eigen::Index best = 0;
  for (Eigen::Index j = 1; j < v.size(); ++j)
    if (std::abs(v[j]) > std::abs(v[best])) best = j;
  if (v[best] < 0) v = -v;
}

}  // namespace

void PcaWhiteningOptions::Check() const {
  if (dim < 0) throw OptionError("pca.dim must be >= 0 (0 = off), got " + std::to_string(dim));
  if (!std::isfinite(eps) || eps < 0)
    throw OptionError(
        "pca.eps must be a finite value >= 0 (relative to the mean retained "
        "eigenvalue), got " +
        Num(eps));
  if (max_training_rows < 2)
    throw OptionError("pca.max_training_rows must be >= 2, got " +
                      std::to_string(max_training_rows));
  if (dim > max_training_rows - 1)
    throw OptionError("pca.dim (" + std::to_string(dim) + ") must be < pca.max_training_rows (" +
                      std::to_string(max_training_rows) +
                      "): N training rows give at most N - 1 principal directions");
}

std::string PcaWhiteningOptions::Tag() const {
  if (dim == 0) return "";
  std::ostringstream s;
  s << (whiten ? "pcaw" : "pca") << dim;
  if (whiten && eps != kDefaultEps) s << ",eps" << eps;
  return s.str();
}

nlohmann::json PcaWhiteningOptions::ToJson() const {
  return {{"dim", dim},
          {"eps", eps},
          {"whiten", whiten},
          {"max_training_rows", max_training_rows},
          {"tag", Tag()}};
}

PcaWhiteningOptions PcaWhiteningOptions::FromJson(const nlohmann::json& j) {
  const JsonFields f(j, "pca");
  PcaWhiteningOptions o;
  f.Get("dim", o.dim);
  f.Get("eps", o.eps);
  f.Get("whiten", o.whiten);
  f.Get("max_training_rows", o.max_training_rows);
  o.Check();
  return o;
}

PcaWhitening PcaWhitening::Train(const RowMatrixXf& rows, const PcaWhiteningOptions& opt,
                                 PcaSolver solver) {
  opt.Check();
  if (opt.dim == 0)
    throw Error("PCA-whitening: dim is 0 (whitening off), there is nothing to train");
  if (rows.rows() == 0 || rows.cols() == 0)
    throw Error("PCA-whitening: the training matrix is empty (" + std::to_string(rows.rows()) +
                " x " + std::to_string(rows.cols()) + ")");
  for (Eigen::Index i = 0; i < rows.rows(); ++i)
    if (!rows.row(i).allFinite())
      throw Error("PCA-whitening: training row " + std::to_string(i) +
                  " has a non-finite value (NaN or Inf)");

  // Evenly spaced rows, deterministic: row floor(i * N / n) for i < n.
  const Eigen::Index total = rows.rows(), d = rows.cols();
  const Eigen::Index n = std::min<Eigen::Index>(total, opt.max_training_rows);
  std::vector<Eigen::Index> idx(n);
  for (Eigen::Index i = 0; i < n; ++i) idx[i] = i * total / n;
  const std::string capped =
      n < total ? " (capped from " + std::to_string(total) + " by pca.max_training_rows)" : "";
  if (opt.dim > n - 1)
    throw Error("PCA-whitening: dim " + std::to_string(opt.dim) + " exceeds the rank of " +
                std::to_string(n) + " centred training rows" + capped + ", which is at most " +
                std::to_string(n - 1) + "; lower pca.dim or train on more images");
  if (opt.dim > d)
    throw Error("PCA-whitening: dim " + std::to_string(opt.dim) + " exceeds the input dimension " +
                std::to_string(d));

  // Mean in double.
  Eigen::VectorXd mean = Eigen::VectorXd::Zero(d);
  for (Eigen::Index i = 0; i < n; ++i) mean += rows.row(idx[i]).transpose().cast<double>();
  mean /= static_cast<double>(n);

  // Centred block of the sampled rows in double: rows [r0, r0+nr) x columns [c0, c0+nc).
  auto centred = [&](Eigen::Index r0, Eigen::Index nr, Eigen::Index c0, Eigen::Index nc) {
    Eigen::MatrixXd b(nr, nc);
    for (Eigen::Index i = 0; i < nr; ++i)
      b.row(i) =
          rows.row(idx[r0 + i]).segment(c0, nc).cast<double>() - mean.segment(c0, nc).transpose();
    return b;
  };

  const bool gram = solver == PcaSolver::kGram || (solver == PcaSolver::kAuto && n <= d);
  const int k = opt.dim;
  Eigen::VectorXd mu(k);       // eigenvalues of X^T X (= of X X^T), decreasing
  Eigen::MatrixXd dirs(d, k);  // unit principal directions as columns
  Eigen::VectorXd all_eig;     // ascending, for the rank check
  if (gram) {
    Eigen::MatrixXd g = Eigen::MatrixXd::Zero(n, n);
    for (Eigen::Index c0 = 0; c0 < d; c0 += kBlock) {
      const Eigen::MatrixXd b = centred(0, n, c0, std::min(kBlock, d - c0));
      g.noalias() += b * b.transpose();
    }
    Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(g);
    if (es.info() != Eigen::Success)
      throw Error("PCA-whitening: eigen-decomposition of the Gram matrix did not converge");
    all_eig = es.eigenvalues();
    Eigen::MatrixXd u(n, k);
    for (int j = 0; j < k; ++j) {
      mu[j] = all_eig[n - 1 - j];
      u.col(j) = es.eigenvectors().col(n - 1 - j);
    }
    // v = X^T u / sqrt(mu); normalised explicitly below.
    for (Eigen::Index c0 = 0; c0 < d; c0 += kBlock) {
      const Eigen::Index nc = std::min(kBlock, d - c0);
      dirs.middleRows(c0, nc).noalias() = centred(0, n, c0, nc).transpose() * u;
    }
  } else {
    Eigen::MatrixXd c = Eigen::MatrixXd::Zero(d, d);
    for (Eigen::Index r0 = 0; r0 < n; r0 += kBlock) {
      const Eigen::MatrixXd b = centred(r0, std::min(kBlock, n - r0), 0, d);
      c.noalias() += b.transpose() * b;
    }
    Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(c);
    if (es.info() != Eigen::Success)
      throw Error("PCA-whitening: eigen-decomposition of the covariance did not converge");
    all_eig = es.eigenvalues();
    for (int j = 0; j < k; ++j) {
      mu[j] = all_eig[d - 1 - j];
      dirs.col(j) = es.eigenvectors().col(d - 1 - j);
    }
  }
  const double top = all_eig[all_eig.size() - 1];
  const double tol = kRankTolerance * top;
  if (!(top > 0) || !(mu[k - 1] > tol)) {
    const Eigen::Index rank = top > 0 ? (all_eig.array() > tol).count() : 0;
    throw Error("PCA-whitening: dim " + std::to_string(k) + " exceeds the numerical rank " +
                std::to_string(rank) + " of the " + std::to_string(n) + " training rows" + capped +
                " (duplicate or degenerate descriptors); lower pca.dim");
  }
  for (int j = 0; j < k; ++j) {
    dirs.col(j).normalize();
    FixSign(dirs.col(j));
  }

  PcaWhitening p;
  p.options_ = opt;
  p.training_rows_ = static_cast<int>(n);
  p.solver_ = gram ? "gram" : "covariance";
  p.eigenvalues_ = mu / static_cast<double>(n - 1);
  p.regulariser_ = opt.whiten ? opt.eps * p.eigenvalues_.mean() : 0.0;
  p.mean_ = mean.cast<float>();
  p.projection_.resize(k, d);
  for (int j = 0; j < k; ++j) {
    const double s = opt.whiten ? 1.0 / std::sqrt(p.eigenvalues_[j] + p.regulariser_) : 1.0;
    p.projection_.row(j) = (dirs.col(j) * s).transpose().cast<float>();
  }
  return p;
}

RowMatrixXf PcaWhitening::directions() const {
  RowMatrixXf d = projection_;
  d.rowwise().normalize();
  return d;
}

Eigen::VectorXf PcaWhitening::Apply(const Eigen::VectorXf& x) const {
  if (x.size() != input_dim() || dim() == 0)
    throw Error("PCA-whitening: input descriptor is " + std::to_string(x.size()) +
                "-d, the model expects " + std::to_string(input_dim()) + "-d" +
                (dim() == 0 ? " (model not trained)" : ""));
  if (!x.allFinite())
    return Eigen::VectorXf::Constant(dim(), std::numeric_limits<float>::quiet_NaN());
  Eigen::VectorXf y = projection_ * (x - mean_);
  const float nrm = y.norm();
  if (nrm > 0)
    y /= nrm;
  else
    y.setZero();
  return y;
}

RowMatrixXf PcaWhitening::ApplyRowsUnnormalised(const RowMatrixXf& rows) const {
  if ((rows.cols() != input_dim() && rows.rows() > 0) || dim() == 0)
    throw Error("PCA-whitening: input descriptors are " + std::to_string(rows.cols()) +
                "-d, the model expects " + std::to_string(input_dim()) + "-d" +
                (dim() == 0 ? " (model not trained)" : ""));
  RowMatrixXf out(rows.rows(), dim());
  constexpr Eigen::Index kRows = 4096;  // bounds the centred temporary
  for (Eigen::Index s = 0; s < rows.rows(); s += kRows) {
    const Eigen::Index m = std::min(kRows, rows.rows() - s);
    const RowMatrixXf c = rows.middleRows(s, m).rowwise() - mean_.transpose();
    out.middleRows(s, m).noalias() = c * projection_.transpose();
  }
  return out;
}

RowMatrixXf PcaWhitening::ApplyRows(const RowMatrixXf& rows) const {
  RowMatrixXf out = ApplyRowsUnnormalised(rows);
  for (Eigen::Index i = 0; i < out.rows(); ++i) {
    if (!rows.row(i).allFinite()) {
      out.row(i).setConstant(std::numeric_limits<float>::quiet_NaN());
      continue;
    }
    const float nrm = out.row(i).norm();
    if (nrm > 0)
      out.row(i) /= nrm;
    else
      out.row(i).setZero();
  }
  return out;
}

void PcaWhitening::Write(const std::filesystem::path& path,
                         const nlohmann::json& provenance) const {
  if (dim() == 0) throw Error("PCA-whitening: cannot write an untrained model to " + path.string());
  RowMatrixXf m(dim() + 1, input_dim());
  m.row(0) = mean_.transpose();
  m.bottomRows(dim()) = projection_;
  std::vector<std::string> names;
  names.reserve(m.rows());
  names.push_back("mean");
  for (int j = 1; j <= dim(); ++j) names.push_back("pc" + std::to_string(j));
  nlohmann::json prov = provenance.is_object() ? provenance : nlohmann::json::object();
  if (!provenance.is_null() && !provenance.is_object()) prov["user"] = provenance;
  prov["pca_whitening"] = {
      {"format", kFormat},
      {"layout", "row 0 = mean; rows 1..dim = principal directions (decreasing eigenvalue)" +
                     std::string(options_.whiten ? " scaled by 1/sqrt(eigenvalue + regulariser)"
                                                 : ", unit L2")},
      {"options", options_.ToJson()},
      {"input_dim", input_dim()},
      {"dim", dim()},
      {"eigenvalues",
       std::vector<double>(eigenvalues_.data(), eigenvalues_.data() + eigenvalues_.size())},
      {"regulariser", regulariser_},
      {"training_rows", training_rows_},
      {"solver", solver_}};
  WriteMatrixFile(path, m, names, prov);
}

PcaWhitening PcaWhitening::Read(const std::filesystem::path& path, nlohmann::json* provenance) {
  const std::string where = "PCA-whitening model " + path.string();
  std::vector<std::string> names;
  nlohmann::json prov;
  RowMatrixXf m;
  try {
    m = ReadMatrixFile(path, &names, &prov);
  } catch (const Error& e) {
    throw Error("reading " + where + ": " + e.what());
  } catch (const std::exception& e) {
    throw Error("corrupt " + where + ": " + e.what());
  }
  auto bad = [&](const std::string& why) { return Error("invalid " + where + ": " + why); };
  if (!prov.is_object() || !prov.contains("pca_whitening") || !prov["pca_whitening"].is_object())
    throw bad("no \"pca_whitening\" provenance (not a PCA-whitening file?)");
  const nlohmann::json& h = prov["pca_whitening"];
  PcaWhitening p;
  try {
    if (h.at("format").get<std::string>() != kFormat)
      throw bad("format is \"" + h.at("format").get<std::string>() + "\", expected \"" + kFormat +
                "\"");
    const int dim = h.at("dim").get<int>(), input_dim = h.at("input_dim").get<int>();
    if (dim < 1 || input_dim < 1 || dim > input_dim)
      throw bad("dim " + std::to_string(dim) + " / input_dim " + std::to_string(input_dim) +
                " out of range");
    if (m.rows() != dim + 1 || m.cols() != input_dim)
      throw bad("matrix is " + std::to_string(m.rows()) + " x " + std::to_string(m.cols()) +
                ", expected (dim + 1) x input_dim = " + std::to_string(dim + 1) + " x " +
                std::to_string(input_dim));
    if (!m.allFinite()) throw bad("matrix has non-finite values");
    const auto eig = h.at("eigenvalues").get<std::vector<double>>();
    if (static_cast<int>(eig.size()) != dim)
      throw bad(std::to_string(eig.size()) + " eigenvalues for dim " + std::to_string(dim));
    for (double e : eig)
      if (!std::isfinite(e) || e <= 0) throw bad("eigenvalue " + Num(e) + " is not positive");
    const auto& o = h.at("options");
    p.options_.dim = o.at("dim").get<int>();
    p.options_.eps = o.at("eps").get<double>();
    p.options_.whiten = o.at("whiten").get<bool>();
    p.options_.max_training_rows = o.at("max_training_rows").get<int>();
    if (p.options_.dim != dim) throw bad("options.dim does not match dim");
    p.options_.Check();
    p.regulariser_ = h.at("regulariser").get<double>();
    if (!std::isfinite(p.regulariser_) || p.regulariser_ < 0)
      throw bad("regulariser " + Num(p.regulariser_) + " is not >= 0");
    p.training_rows_ = h.value("training_rows", 0);
    p.solver_ = h.value("solver", std::string());
    p.eigenvalues_ = Eigen::Map<const Eigen::VectorXd>(eig.data(), dim);
  } catch (const nlohmann::json::exception& e) {
    throw bad(std::string("metadata: ") + e.what());
  } catch (const OptionError& e) {
    throw bad(std::string("options: ") + e.what());
  }
  p.mean_ = m.row(0).transpose();
  p.projection_ = m.bottomRows(m.rows() - 1);
  if (provenance) *provenance = std::move(prov);
  return p;
}

}  // namespace underloc
