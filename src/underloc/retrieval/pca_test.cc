#include "underloc/retrieval/pca.h"

#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <cmath>
#include <fstream>
#include <random>

#include "underloc/core/error.h"
#include "underloc/core/expect_error.h"
#include "underloc/retrieval/search.h"

using underloc::testing::ExpectJsonError;
using underloc::testing::ExpectOptionError;

namespace underloc {
namespace {

std::filesystem::path TmpFile(const std::string& name) {
  const auto dir = std::filesystem::path(UNDERLOC_TEST_TMP) / "retrieval" / "pca";
  std::filesystem::create_directories(dir);
  return dir / name;
}

// Runs `f`, expects an underloc::Error whose message contains `needle` (a file name).
template <class F>
void ExpectErrorContaining(F&& f, const std::string& needle) {
  try {
    f();
    ADD_FAILURE() << "expected an Error mentioning " << needle;
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
  }
}

PcaWhiteningOptions Opts(int dim, double eps = 0.0, bool whiten = true) {
  PcaWhiteningOptions o;
  o.dim = dim;
  o.eps = eps;
  o.whiten = whiten;
  return o;
}

// Sample covariance (1/(n-1)) of the rows, in double.
Eigen::MatrixXd SampleCov(const RowMatrixXf& x) {
  const Eigen::MatrixXd d = x.cast<double>();
  const Eigen::MatrixXd c = d.rowwise() - d.colwise().mean();
  return c.transpose() * c / static_cast<double>(x.rows() - 1);
}

// Gaussian rows with independent coordinates of decreasing standard deviation (distinct
// population eigenvalues), plus an offset so the mean matters.
RowMatrixXf DecreasingSpread(int n, int d, uint32_t seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<float> g(0.f, 1.f);
  RowMatrixXf x(n, d);
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < d; ++j) x(i, j) = 0.5f + 0.1f * j + (1.f + 0.4f * (d - j)) * g(rng);
  return x;
}

TEST(PcaWhitening, RecoversEmbeddedAnisotropicGaussian) {
  // 2-D Gaussian (std 3 and 1) in the plane spanned by the orthonormal b1, b2 inside 10-D,
  // offset by c. The sampled plane coordinates are centred and decorrelated (Gram-Schmidt), so the
  // exact answer is known: mean c, directions b1 and b2, eigenvalues the sample variances of z1 and
  // z2 (1/(n-1)).
  constexpr int kN = 60, kD = 10;
  Eigen::VectorXd b1 = Eigen::VectorXd::Zero(kD), b2 = Eigen::VectorXd::Zero(kD);
  b1.head(4).setConstant(0.5);                  // (1,1,1,1,0,...)/2
  b2 << 0.5, -0.5, 0, 0, 0.5, 0.5, 0, 0, 0, 0;  // (1,-1,0,0,1,1,0,...)/2, orthogonal to b1
  Eigen::VectorXd c(kD);
  for (int j = 0; j < kD; ++j) c[j] = 0.1 * j - 0.3;
  std::mt19937 rng(7);
  std::normal_distribution<double> g(0.0, 1.0);
  Eigen::MatrixXd z(kN, 2);
  for (int i = 0; i < kN; ++i) z.row(i) << 3.0 * g(rng), 1.0 * g(rng);
  z.rowwise() -= z.colwise().mean();
  z.col(1) -= z.col(1).dot(z.col(0)) / z.col(0).squaredNorm() * z.col(0);
  const double var1 = z.col(0).squaredNorm() / (kN - 1), var2 = z.col(1).squaredNorm() / (kN - 1);
  ASSERT_GT(var1, 4 * var2);
  RowMatrixXf x(kN, kD);
  for (int i = 0; i < kN; ++i)
    x.row(i) = (c + z(i, 0) * b1 + z(i, 1) * b2).transpose().cast<float>();

  for (PcaSolver solver : {PcaSolver::kAuto, PcaSolver::kGram, PcaSolver::kCovariance}) {
    SCOPED_TRACE(static_cast<int>(solver));
    const auto p = PcaWhitening::Train(x, Opts(2), solver);
    EXPECT_EQ(p.solver(), solver == PcaSolver::kGram ? "gram" : "covariance");  // auto: N > D
    ASSERT_EQ(p.dim(), 2);
    ASSERT_EQ(p.input_dim(), kD);
    EXPECT_NEAR(p.eigenvalues()[0], var1, 1e-5 * var1);
    EXPECT_NEAR(p.eigenvalues()[1], var2, 1e-5 * var2);
    const RowMatrixXf v = p.directions();
    EXPECT_GT(std::abs(v.row(0).cast<double>().dot(b1)), 0.999);
    EXPECT_GT(std::abs(v.row(1).cast<double>().dot(b2)), 0.999);
    EXPECT_GT(std::abs(v.row(0).cast<double>().dot(b1)), 1 - 1e-6);  // exact up to rounding
    EXPECT_GT(std::abs(v.row(1).cast<double>().dot(b2)), 1 - 1e-6);
    EXPECT_LT((p.mean().cast<double>() - c).norm(), 1e-5);
    // Whitened (before L2 normalisation), the training rows have identity covariance.
    const Eigen::MatrixXd cw = SampleCov(p.ApplyRowsUnnormalised(x));
    EXPECT_LT((cw - Eigen::Matrix2d::Identity()).cwiseAbs().maxCoeff(), 1e-4) << cw;
    // Plain PCA keeps the variances instead, and unit directions.
    const auto q = PcaWhitening::Train(x, Opts(2, 0.0, false), solver);
    EXPECT_NEAR(q.projection().row(0).norm(), 1.f, 1e-6);
    const Eigen::MatrixXd cp = SampleCov(q.ApplyRowsUnnormalised(x));
    EXPECT_NEAR(cp(0, 0), var1, 1e-4 * var1);
    EXPECT_NEAR(cp(1, 1), var2, 1e-4 * var2);
    EXPECT_NEAR(cp(0, 1), 0.0, 1e-4);
  }
}

TEST(PcaWhitening, GramAndCovariancePathsAgree) {
  for (const auto& [n, d] : {std::pair{40, 25}, std::pair{25, 40}}) {
    SCOPED_TRACE(std::to_string(n) + "x" + std::to_string(d));
    const RowMatrixXf x = DecreasingSpread(n, d, 11);
    const auto o = Opts(10, 0.05);
    const auto g = PcaWhitening::Train(x, o, PcaSolver::kGram);
    const auto c = PcaWhitening::Train(x, o, PcaSolver::kCovariance);
    const auto a = PcaWhitening::Train(x, o);
    EXPECT_EQ(a.solver(), n <= d ? "gram" : "covariance");
    EXPECT_EQ(g.solver(), "gram");
    EXPECT_EQ(c.solver(), "covariance");
    EXPECT_LT((g.mean() - c.mean()).cwiseAbs().maxCoeff(), 1e-5);
    for (int k = 0; k < 10; ++k)
      EXPECT_NEAR(g.eigenvalues()[k], c.eigenvalues()[k], 1e-4 * c.eigenvalues()[k]) << k;
    EXPECT_NEAR(g.regulariser(), c.regulariser(), 1e-4 * c.regulariser());
    // Sign rule: the largest-magnitude component of every direction is positive.
    for (const auto* m : {&g, &c}) {
      const RowMatrixXf v = m->directions();
      for (int k = 0; k < 10; ++k) {
        Eigen::Index j = 0;
        v.row(k).cwiseAbs().maxCoeff(&j);
        EXPECT_GT(v(k, j), 0.f) << k;
      }
    }
    // Same signs in both paths, so the matrices agree entry by entry.
    EXPECT_LT((g.projection() - c.projection()).cwiseAbs().maxCoeff(), 1e-4);
    EXPECT_LT((g.ApplyRows(x) - c.ApplyRows(x)).cwiseAbs().maxCoeff(), 1e-4);
  }
}

TEST(PcaWhitening, ThreePointsByHand) {
  // (-1,0), (1,0), (0,3): mean (0,1); centred (-1,-1), (1,-1), (0,2); covariance (1/2) diag(2, 6)
  // = diag(1, 3). PC1 = (0,1) with eigenvalue 3, PC2 = (1,0) with eigenvalue 1.
  RowMatrixXf x(3, 2);
  x << -1, 0, 1, 0, 0, 3;
  for (PcaSolver solver : {PcaSolver::kGram, PcaSolver::kCovariance}) {
    SCOPED_TRACE(static_cast<int>(solver));
    const auto p = PcaWhitening::Train(x, Opts(2), solver);
    EXPECT_NEAR(p.mean()[0], 0.f, 1e-6);
    EXPECT_NEAR(p.mean()[1], 1.f, 1e-6);
    EXPECT_NEAR(p.eigenvalues()[0], 3.0, 1e-9);
    EXPECT_NEAR(p.eigenvalues()[1], 1.0, 1e-9);
    EXPECT_EQ(p.regulariser(), 0.0);
    // Rows (0, 1/sqrt3) and (1, 0); largest component positive.
    EXPECT_NEAR(p.projection()(0, 0), 0.f, 1e-6);
    EXPECT_NEAR(p.projection()(0, 1), 1.f / std::sqrt(3.f), 1e-6);
    EXPECT_NEAR(p.projection()(1, 0), 1.f, 1e-6);
    EXPECT_NEAR(p.projection()(1, 1), 0.f, 1e-6);
    // (0,3): centred (0,2) -> (2/sqrt3, 0) -> (1, 0).
    const Eigen::VectorXf y0 = p.Apply(Eigen::Vector2f(0, 3));
    EXPECT_NEAR(y0[0], 1.f, 1e-6);
    EXPECT_NEAR(y0[1], 0.f, 1e-6);
    // (-1,0): centred (-1,-1) -> (-1/sqrt3, -1), norm 2/sqrt3 -> (-1/2, -sqrt3/2).
    const Eigen::VectorXf y1 = p.Apply(Eigen::Vector2f(-1, 0));
    EXPECT_NEAR(y1[0], -0.5f, 1e-6);
    EXPECT_NEAR(y1[1], -std::sqrt(3.f) / 2, 1e-6);
    // Unnormalised training rows: (-1/sqrt3, -1), (-1/sqrt3, 1), (2/sqrt3, 0).
    const RowMatrixXf u = p.ApplyRowsUnnormalised(x);
    const float s3 = std::sqrt(3.f);
    EXPECT_NEAR(u(0, 0), -1 / s3, 1e-6);
    EXPECT_NEAR(u(0, 1), -1, 1e-6);
    EXPECT_NEAR(u(1, 0), -1 / s3, 1e-6);
    EXPECT_NEAR(u(1, 1), 1, 1e-6);
    EXPECT_NEAR(u(2, 0), 2 / s3, 1e-6);
    EXPECT_NEAR(u(2, 1), 0, 1e-6);
    // Plain PCA to 1-D: (-1,0) -> -1 -> -1 after normalisation; (1,0) too (its PC1 coord is -1).
    const auto q = PcaWhitening::Train(x, Opts(1, 0.0, false), solver);
    EXPECT_NEAR(q.projection()(0, 1), 1.f, 1e-6);
    EXPECT_NEAR(q.Apply(Eigen::Vector2f(1, 0))[0], -1.f, 1e-6);
    EXPECT_NEAR(q.Apply(Eigen::Vector2f(5, 7))[0], 1.f, 1e-6);
    // eps = 0.5 relative to the mean retained eigenvalue (3+1)/2 = 2 -> regulariser 1:
    // scales 1/sqrt(4) and 1/sqrt(2).
    const auto r = PcaWhitening::Train(x, Opts(2, 0.5), solver);
    EXPECT_NEAR(r.regulariser(), 1.0, 1e-9);
    EXPECT_NEAR(r.projection()(0, 1), 0.5f, 1e-6);
    EXPECT_NEAR(r.projection()(1, 0), 1.f / std::sqrt(2.f), 1e-6);
  }
}

TEST(PcaWhitening, DeterministicAndRoundTrip) {
  const RowMatrixXf x = DecreasingSpread(30, 50, 5);
  const auto o = Opts(12, 0.1);
  const auto a = PcaWhitening::Train(x, o);
  const auto b = PcaWhitening::Train(x, o);
  EXPECT_EQ(a.mean(), b.mean());
  EXPECT_EQ(a.projection(), b.projection());
  EXPECT_EQ(a.eigenvalues(), b.eigenvalues());
  EXPECT_EQ(a.ApplyRows(x), b.ApplyRows(x));

  const auto path = TmpFile("model.ulmat");
  a.Write(path, {{"source", "unit test"}, {"vlad", "vlad64"}});
  const auto r = PcaWhitening::Read(path);
  EXPECT_EQ(r.mean(), a.mean());
  EXPECT_EQ(r.projection(), a.projection());
  EXPECT_EQ(r.eigenvalues(), a.eigenvalues());
  EXPECT_EQ(r.regulariser(), a.regulariser());
  EXPECT_EQ(r.options().dim, 12);
  EXPECT_EQ(r.options().eps, 0.1);
  EXPECT_TRUE(r.options().whiten);
  EXPECT_EQ(r.options().max_training_rows, o.max_training_rows);
  EXPECT_EQ(r.training_rows(), 30);
  EXPECT_EQ(r.solver(), "gram");
  EXPECT_EQ(r.ApplyRows(x), a.ApplyRows(x));

  // Layout: one matrix file, row 0 = mean, rows 1..dim = projection; caller provenance kept.
  std::vector<std::string> names;
  nlohmann::json prov;
  const RowMatrixXf m = ReadMatrixFile(path, &names, &prov);
  ASSERT_EQ(m.rows(), 13);
  EXPECT_EQ(m.row(0), a.mean().transpose());
  EXPECT_EQ(m.bottomRows(12), a.projection());
  EXPECT_EQ(names[0], "mean");
  EXPECT_EQ(names[12], "pc12");
  EXPECT_EQ(prov["source"], "unit test");
  EXPECT_EQ(prov["pca_whitening"]["eigenvalues"].size(), 12u);
  EXPECT_EQ(prov["pca_whitening"]["options"]["tag"], "pcaw12");

  // Truncated file.
  const auto trunc = TmpFile("truncated.ulmat");
  {
    std::ifstream in(path, std::ios::binary);
    std::string s((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    std::ofstream out(trunc, std::ios::binary);
    out.write(s.data(), static_cast<std::streamsize>(s.size() - 7));
  }
  ExpectErrorContaining([&] { PcaWhitening::Read(trunc); }, trunc.string());
  // A matrix file that is not a PCA model (no pca_whitening metadata).
  const auto plain = TmpFile("plain.ulmat");
  WriteMatrixFile(plain, m, {}, {{"x", 1}});
  ExpectErrorContaining([&] { PcaWhitening::Read(plain); }, plain.string());
  // Metadata says dim 12 but the matrix lost a row.
  const auto shape = TmpFile("shape.ulmat");
  WriteMatrixFile(shape, m.topRows(12), {}, prov);
  ExpectErrorContaining([&] { PcaWhitening::Read(shape); }, shape.string());
  // Eigenvalue list of the wrong length.
  auto prov2 = prov;
  prov2["pca_whitening"]["eigenvalues"] = {1.0, 2.0};
  const auto eig = TmpFile("eig.ulmat");
  WriteMatrixFile(eig, m, {}, prov2);
  ExpectErrorContaining([&] { PcaWhitening::Read(eig); }, eig.string());
  // Missing metadata field (json exception turned into an Error naming the file).
  auto prov3 = prov;
  prov3["pca_whitening"].erase("regulariser");
  const auto field = TmpFile("field.ulmat");
  WriteMatrixFile(field, m, {}, prov3);
  ExpectErrorContaining([&] { PcaWhitening::Read(field); }, field.string());
  const auto missing = TmpFile("does_not_exist.ulmat");
  ExpectErrorContaining([&] { PcaWhitening::Read(missing); }, missing.string());
}

TEST(PcaWhitening, OptionsValidationAndTag) {
  PcaWhiteningOptions o;
  EXPECT_NO_THROW(o.Check());
  EXPECT_EQ(o.Tag(), "");
  o.dim = 256;
  EXPECT_EQ(o.Tag(), "pcaw256");
  o.eps = 0.01;
  EXPECT_EQ(o.Tag(), "pcaw256,eps0.01");
  o.whiten = false;
  EXPECT_EQ(o.Tag(), "pca256");
  EXPECT_EQ(o.ToJson()["tag"], "pca256");
  EXPECT_EQ(o.ToJson()["dim"], 256);
  EXPECT_EQ(o.ToJson()["whiten"], false);
  auto bad = [](auto mutate) {
    PcaWhiteningOptions b;
    mutate(b);
    EXPECT_THROW(b.Check(), OptionError);
  };
  bad([](auto& b) { b.dim = -1; });
  bad([](auto& b) { b.eps = -0.1; });
  bad([](auto& b) { b.eps = std::nan(""); });
  bad([](auto& b) { b.eps = INFINITY; });
  bad([](auto& b) { b.max_training_rows = 1; });
  bad([](auto& b) {
    b.dim = 100;
    b.max_training_rows = 100;
  });
  try {
    PcaWhiteningOptions b;
    b.dim = -3;
    b.Check();
    FAIL() << "dim -3 accepted";
  } catch (const OptionError& e) {
    EXPECT_NE(std::string(e.what()).find("pca.dim"), std::string::npos) << e.what();
  }
}

TEST(PcaWhitening, TrainErrors) {
  const RowMatrixXf x = DecreasingSpread(6, 4, 3);
  ExpectErrorContaining([&] { PcaWhitening::Train(x, Opts(0)); }, "dim is 0");
  ExpectErrorContaining([&] { PcaWhitening::Train(RowMatrixXf(0, 4), Opts(2)); }, "empty");
  ExpectErrorContaining([&] { PcaWhitening::Train(RowMatrixXf(5, 0), Opts(2)); }, "empty");
  ExpectErrorContaining([&] { PcaWhitening::Train(x, Opts(5)); }, "input dimension 4");
  const RowMatrixXf wide = DecreasingSpread(4, 10, 3);
  ExpectErrorContaining([&] { PcaWhitening::Train(wide, Opts(4)); }, "at most 3");  // N - 1
  EXPECT_NO_THROW(PcaWhitening::Train(wide, Opts(3)));
  // The row cap bounds the rank too: dim must stay below max_training_rows.
  auto capped = Opts(4);
  capped.max_training_rows = 4;
  EXPECT_THROW(PcaWhitening::Train(DecreasingSpread(20, 10, 3), capped), OptionError);
  RowMatrixXf nan = x;
  nan(3, 2) = std::nanf("");
  ExpectErrorContaining([&] { PcaWhitening::Train(nan, Opts(2)); }, "row 3");
  nan(3, 2) = INFINITY;
  ExpectErrorContaining([&] { PcaWhitening::Train(nan, Opts(2)); }, "row 3");
  // Six rows but only two distinct ones: numerical rank 1.
  RowMatrixXf dup(6, 4);
  for (int i = 0; i < 6; ++i) dup.row(i) = x.row(i % 2);
  for (PcaSolver s : {PcaSolver::kGram, PcaSolver::kCovariance}) {
    ExpectErrorContaining([&] { PcaWhitening::Train(dup, Opts(2), s); }, "numerical rank 1");
    EXPECT_NO_THROW(PcaWhitening::Train(dup, Opts(1), s));
  }
  RowMatrixXf same(5, 4);
  same.rowwise() = x.row(0);
  ExpectErrorContaining([&] { PcaWhitening::Train(same, Opts(1)); }, "numerical rank 0");
}

TEST(PcaWhitening, TrainingRowCapIsEvenlySpaced) {
  const RowMatrixXf x = DecreasingSpread(10, 6, 9);
  auto o = Opts(3);
  o.max_training_rows = 5;
  const auto p = PcaWhitening::Train(x, o);
  EXPECT_EQ(p.training_rows(), 5);
  RowMatrixXf sub(5, 6);
  for (int i = 0; i < 5; ++i) sub.row(i) = x.row(2 * i);  // rows 0, 2, 4, 6, 8
  const auto q = PcaWhitening::Train(sub, Opts(3));
  EXPECT_LT((p.mean() - q.mean()).cwiseAbs().maxCoeff(), 1e-6);
  EXPECT_LT((p.projection() - q.projection()).cwiseAbs().maxCoeff(), 1e-5);
}

TEST(PcaWhitening, ApplyEdgeCases) {
  const RowMatrixXf x = DecreasingSpread(20, 8, 4);
  const auto p = PcaWhitening::Train(x, Opts(5, 0.1));
  ExpectErrorContaining([&] { p.Apply(Eigen::VectorXf::Zero(7)); }, "7-d");
  ExpectErrorContaining([&] { p.ApplyRows(RowMatrixXf::Zero(2, 9)); }, "9-d");
  ExpectErrorContaining([&] { PcaWhitening().Apply(Eigen::VectorXf::Zero(8)); }, "not trained");
  // x == mean: zero vector, no NaN (alone and inside a batch).
  const Eigen::VectorXf z = p.Apply(p.mean());
  ASSERT_EQ(z.size(), 5);
  EXPECT_TRUE(z.allFinite());
  EXPECT_EQ(z.norm(), 0.f);
  RowMatrixXf batch = x.topRows(3);
  batch.row(1) = p.mean().transpose();
  batch(2, 0) = std::nanf("");
  const RowMatrixXf yb = p.ApplyRows(batch);
  EXPECT_EQ(yb.row(1).norm(), 0.f);
  EXPECT_TRUE(yb.row(1).allFinite());
  // Non-finite input: all-NaN output, which ExactTopK skips.
  EXPECT_TRUE(yb.row(2).array().isNaN().all());
  EXPECT_TRUE(p.Apply(batch.row(2).transpose()).array().isNaN().all());
  EXPECT_TRUE(ExactTopK(p.ApplyRows(x), yb.bottomRows(1), 3)[0].empty());
  // Unit norm, batch equals single.
  const RowMatrixXf y = p.ApplyRows(x);
  EXPECT_EQ(y.rows(), 20);
  EXPECT_EQ(y.cols(), 5);
  for (int i = 0; i < 20; ++i) {
    EXPECT_NEAR(y.row(i).norm(), 1.f, 1e-5);
    EXPECT_LT((p.Apply(x.row(i).transpose()).transpose() - y.row(i)).cwiseAbs().maxCoeff(), 1e-6);
  }
  EXPECT_EQ(p.ApplyRows(RowMatrixXf(0, 8)).rows(), 0);
}

// Clustered "places" plus a strong shared nuisance (a lighting direction with a random per-image
// amplitude), L2-normalised like VLAD. Raw cosine NN is dominated by the nuisance; whitening
// learned on the database removes it.
TEST(PcaWhitening, ImprovesNearestNeighbourUnderNuisance) {
  constexpr int kD = 64, kPlaces = 20, kDbPer = 4, kQPer = 2;
  std::mt19937 rng(2024);
  std::normal_distribution<float> g(0.f, 1.f);
  auto gaussian = [&] {
    Eigen::VectorXf v(kD);
    for (int j = 0; j < kD; ++j) v[j] = g(rng);
    return v;
  };
  std::vector<Eigen::VectorXf> place(kPlaces);
  for (auto& p : place) p = gaussian();
  Eigen::VectorXf light = gaussian(), light2 = gaussian();
  light.normalize();
  light2.normalize();
  auto image = [&](int c) {
    Eigen::VectorXf v =
        place[c] + 0.5f * gaussian() + 25.f * g(rng) * light + 10.f * g(rng) * light2;
    return Eigen::VectorXf(v.normalized());
  };
  RowMatrixXf db(kPlaces * kDbPer, kD), q(kPlaces * kQPer, kD);
  std::vector<int> db_place, q_place;
  for (int c = 0; c < kPlaces; ++c) {
    for (int i = 0; i < kDbPer; ++i) {
      db.row(static_cast<int>(db_place.size())) = image(c).transpose();
      db_place.push_back(c);
    }
    for (int i = 0; i < kQPer; ++i) {
      q.row(static_cast<int>(q_place.size())) = image(c).transpose();
      q_place.push_back(c);
    }
  }
  auto accuracy = [&](const RowMatrixXf& dbx, const RowMatrixXf& qx) {
    const auto nn = ExactTopK(dbx, qx, 1);
    int ok = 0;
    for (size_t i = 0; i < nn.size(); ++i)
      ok += !nn[i].empty() && db_place[nn[i][0].index] == q_place[i];
    return static_cast<double>(ok) / static_cast<double>(nn.size());
  };
  const double raw = accuracy(db, q);
  PcaWhiteningOptions o;  // default eps
  o.dim = 32;
  const auto w = PcaWhitening::Train(db, o);
  const double white = accuracy(w.ApplyRows(db), w.ApplyRows(q));
  const auto w0 = PcaWhitening::Train(db, Opts(32, 0.0));
  const double white0 = accuracy(w0.ApplyRows(db), w0.ApplyRows(q));
  const auto pl = PcaWhitening::Train(db, Opts(32, 0.0, false));
  const double plain = accuracy(pl.ApplyRows(db), pl.ApplyRows(q));
  std::printf(
      "NN accuracy: raw %.3f, plain PCA %.3f, PCA-whitened (eps 0) %.3f, (default eps) "
      "%.3f\n",
      raw, plain, white0, white);
  EXPECT_LT(raw, 0.6);
  EXPECT_GT(white, 0.9);
  EXPECT_GT(white0, 0.9);
  EXPECT_GE(white, raw + 0.3);
  EXPECT_GE(white, plain + 0.2);  // it is the whitening, not the projection, that helps
}

// ---- options <-> JSON -------------------------------------------------------------------------

PcaWhiteningOptions NonDefaultPca() {
  PcaWhiteningOptions o;
  o.dim = 256;
  o.eps = 0.0125;
  o.whiten = false;
  o.max_training_rows = 1000;
  return o;
}

TEST(PcaJson, RoundTripsEveryField) {
  const PcaWhiteningOptions o = NonDefaultPca();
  const PcaWhiteningOptions d;
  EXPECT_NE(o.dim, d.dim);
  EXPECT_NE(o.eps, d.eps);
  EXPECT_NE(o.whiten, d.whiten);
  EXPECT_NE(o.max_training_rows, d.max_training_rows);
  const nlohmann::json j = o.ToJson();
  for (const nlohmann::json& in : {j, nlohmann::json::parse(j.dump())}) {
    const PcaWhiteningOptions r = PcaWhiteningOptions::FromJson(in);
    EXPECT_EQ(r, o);
    EXPECT_EQ(r.Tag(), o.Tag());
  }
  PcaWhiteningOptions w = o;  // the tag of a whitening model with a non-default eps
  w.whiten = true;
  EXPECT_EQ(PcaWhiteningOptions::FromJson(w.ToJson()).Tag(), "pcaw256,eps0.0125");
}

TEST(PcaJson, MissingKeysKeepDefaultsUnknownAndTagIgnored) {
  EXPECT_EQ(PcaWhiteningOptions::FromJson(nlohmann::json::object()), PcaWhiteningOptions{});
  PcaWhiteningOptions want;
  want.dim = 64;
  EXPECT_EQ(PcaWhiteningOptions::FromJson({{"dim", 64}, {"tag", "pca1"}, {"solver", "gram"}}),
            want);
}

TEST(PcaJson, WrongTypesNameTheField) {
  ExpectJsonError(
      [] {
        PcaWhiteningOptions::FromJson({{"dim", "256"}});
      },
      {"pca.dim", "expected an integer"});
  ExpectJsonError(
      [] {
        PcaWhiteningOptions::FromJson({{"eps", nullptr}});
      },
      {"pca.eps", "expected a number, got null"});
  ExpectJsonError(
      [] {
        PcaWhiteningOptions::FromJson({{"whiten", 0}});
      },
      {"pca.whiten", "expected a boolean"});
  ExpectJsonError(
      [] {
        PcaWhiteningOptions::FromJson({{"max_training_rows", 2000.5}});
      },
      {"pca.max_training_rows", "expected an integer"});
  ExpectOptionError([] { PcaWhiteningOptions::FromJson({{"eps", -1}}); }, "pca.eps must be");
}

}  // namespace
}  // namespace underloc
