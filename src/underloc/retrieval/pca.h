#pragma once
// PCA-whitening of global descriptors (Jegou & Chum, ECCV 2012, "Negative evidences and
// co-occurrences in image retrieval"): centre on the training mean, project on the top `dim`
// principal directions, divide every component by sqrt(eigenvalue + regulariser), then
// L2-normalise. Learned on the database's own global descriptors (rows = images).
//
// Training is exact: the eigen-decomposition (Eigen::SelfAdjointEigenSolver, double) is done on
// the N x N centred Gram matrix when N <= D (principal directions recovered as X^T u / sqrt(mu)),
// on the D x D covariance otherwise; its cost is O(N^2 D + min(N, D)^3), dominated by the
// eigen-solver (serial): D = 8192 on this project's 2-core VM, N = 500 0.2 s, N = 2000 11-15 s
// (`bench_pipeline --benchmark_filter=PcaTrain`), growing ~N^3: hence the default cap of 2000
// training rows.
#include <Eigen/Core>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>

#include "underloc/retrieval/vlad.h"

namespace underloc {

struct PcaWhiteningOptions {
  // Output dimension; 0 = PCA-whitening off (Train refuses dim 0). At Train time it must be
  // <= min(N - 1, input dim) and <= the numerical rank of the training rows.
  int dim = 0;
  // Relative regulariser: every eigenvalue gets eps * mean(top `dim` eigenvalues) added before
  // the 1/sqrt, which bounds the boost of low-variance (noisy) components to at most
  // 1/sqrt(eps) times that of an average retained component. 0 = exact whitening. Unused when
  // whiten is false.
  double eps = 0.1;
  bool whiten = true;            // false = plain PCA projection (no eigenvalue division)
  int max_training_rows = 2000;  // at most this many rows (evenly spaced, deterministic) train
  void Check() const;
  // "pcaw256" (default eps), "pcaw256,eps0.01" (other eps), "pca256" (no whitening); "" when
  // dim == 0.
  std::string Tag() const;
  nlohmann::json ToJson() const;  // every field, plus the derived "tag"
  // Inverse of ToJson, FromJson(o.ToJson()) == o: missing keys keep the in-class defaults, a key
  // of the wrong type throws Error naming "pca.<key>", unknown keys and "tag" are ignored;
  // OptionError when Check() refuses the values.
  static PcaWhiteningOptions FromJson(const nlohmann::json& j);
  bool operator==(const PcaWhiteningOptions&) const = default;
};

// Which eigen-problem Train solves. kAuto: Gram when N <= D, covariance otherwise; both give the
// same model up to rounding (forcing one is for tests and benchmarks).
enum class PcaSolver { kAuto, kGram, kCovariance };

class PcaWhitening {
 public:
  PcaWhitening() = default;
  // Trains on `rows` (one global descriptor per row). Throws Error on empty or non-finite input,
  // dim == 0, or dim larger than the available rank (N - 1, D, or the numerical rank).
  static PcaWhitening Train(const RowMatrixXf& rows, const PcaWhiteningOptions& options,
                            PcaSolver solver = PcaSolver::kAuto);

  // Unit-L2 vector of dim() components. x equal to the mean gives the zero vector; a non-finite
  // x gives an all-NaN vector (ExactTopK then returns no neighbours for it). Throws Error when
  // x.size() != input_dim().
  Eigen::VectorXf Apply(const Eigen::VectorXf& x) const;
  // Batch version: row i equals Apply(rows.row(i)) up to float rounding.
  RowMatrixXf ApplyRows(const RowMatrixXf& rows) const;
  // Centred, projected (and whitened) rows without the final L2 normalisation; with eps = 0 the
  // training rows come out with identity sample covariance.
  RowMatrixXf ApplyRowsUnnormalised(const RowMatrixXf& rows) const;

  int input_dim() const { return static_cast<int>(mean_.size()); }
  int dim() const { return static_cast<int>(projection_.rows()); }
  const Eigen::VectorXf& mean() const { return mean_; }
  // dim x input_dim; row k = k-th principal direction, scaled by 1/sqrt(eigenvalue_k +
  // regulariser) when whitening.
  const RowMatrixXf& projection() const { return projection_; }
  // Principal directions as unit-L2 rows (dim x input_dim), sorted by decreasing eigenvalue; the
  // largest-magnitude component of each is positive.
  RowMatrixXf directions() const;
  // Sample-covariance eigenvalues (1/(N-1) normalisation) of the kept directions, decreasing.
  const Eigen::VectorXd& eigenvalues() const { return eigenvalues_; }
  double regulariser() const { return regulariser_; }  // absolute value added to eigenvalues
  const PcaWhiteningOptions& options() const { return options_; }
  int training_rows() const { return training_rows_; }   // rows actually used (after the cap)
  const std::string& solver() const { return solver_; }  // "gram" or "covariance"

  // One WriteMatrixFile file: row 0 = mean, rows 1..dim = projection(). `provenance` is kept and
  // gets a "pca_whitening" object (options, eigenvalues, regulariser, sizes, solver).
  void Write(const std::filesystem::path& path, const nlohmann::json& provenance) const;
  // Validates magic, shape and metadata; every Error names the file. `provenance` (optional)
  // receives the file's provenance as written (the caller's fields plus "pca_whitening").
  static PcaWhitening Read(const std::filesystem::path& path, nlohmann::json* provenance = nullptr);

 private:
  Eigen::VectorXf mean_;
  RowMatrixXf projection_;
  Eigen::VectorXd eigenvalues_;
  double regulariser_ = 0;
  PcaWhiteningOptions options_;
  int training_rows_ = 0;
  std::string solver_;
};

}  // namespace underloc
