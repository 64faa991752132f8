#include "underloc/retrieval/vlad.h"

#include <fcntl.h>
#include <omp.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <limits>
#include <numeric>
#include <random>
#include <sstream>

#include "underloc/core/error.h"
#include "underloc/core/fs.h"
#include "underloc/core/json_fields.h"

namespace underloc {

void KMeansOptions::Check() const {
  if (num_clusters < 1) throw OptionError("kmeans.num_clusters must be >= 1");
  if (max_iterations < 1) throw OptionError("kmeans.max_iterations must be >= 1");
}

std::vector<int> AssignNearest(const RowMatrixXf& data, const RowMatrixXf& centers) {
  std::vector<int> out(data.rows(), 0);
  const Eigen::VectorXf cn = centers.rowwise().squaredNorm();
  constexpr Eigen::Index kBlock = 4096;
  for (Eigen::Index s = 0; s < data.rows(); s += kBlock) {
    const Eigen::Index n = std::min(kBlock, data.rows() - s);
    const RowMatrixXf dots = data.middleRows(s, n) * centers.transpose();
    // Rows are independent: the same answer on any number of threads.
#pragma omp parallel for schedule(static) if (n >= 1024 && !omp_in_parallel())
    for (Eigen::Index i = 0; i < n; ++i) {
      float best = std::numeric_limits<float>::max();
      int bi = 0;
      for (Eigen::Index c = 0; c < centers.rows(); ++c) {
        const float d = cn[c] - 2.f * dots(i, c);  // |x|^2 is common to all centres
        if (d < best) {
          best = d;
          bi = static_cast<int>(c);
        }
      }
      out[s + i] = bi;
    }
  }
  return out;
}

RowMatrixXf KMeans(const RowMatrixXf& data, const KMeansOptions& opt) {
  opt.Check();
  const Eigen::Index n = data.rows(), d = data.cols(), k = opt.num_clusters;
  if (n < k)
    throw Error("k-means: " + std::to_string(n) + " points are fewer than " + std::to_string(k) +
                " clusters (index more images or lower --vlad-clusters)");
  std::mt19937_64 rng(opt.seed);
  RowMatrixXf centers(k, d);
  // k-means++ seeding.
  std::vector<double> dist(n, std::numeric_limits<double>::max());
  Eigen::Index first = std::uniform_int_distribution<Eigen::Index>(0, n - 1)(rng);
  centers.row(0) = data.row(first);
  for (Eigen::Index c = 1; c < k; ++c) {
    // Distances in parallel (element-wise), their total in order: thread-count independent.
#pragma omp parallel for schedule(static) if (n >= 4096 && !omp_in_parallel())
    for (Eigen::Index i = 0; i < n; ++i)
      dist[i] =
          std::min(dist[i], static_cast<double>((data.row(i) - centers.row(c - 1)).squaredNorm()));
    double total = 0;
    for (Eigen::Index i = 0; i < n; ++i) total += dist[i];
    Eigen::Index pick = 0;
    if (total > 0) {
      double r = std::uniform_real_distribution<double>(0, total)(rng);
      for (Eigen::Index i = 0; i < n; ++i) {
        r -= dist[i];
        if (r <= 0) {
          pick = i;
          break;
        }
        pick = i;
      }
    } else {
      pick = std::uniform_int_distribution<Eigen::Index>(0, n - 1)(rng);
    }
    centers.row(c) = data.row(pick);
  }
  std::vector<int> assign;
  for (int it = 0; it < opt.max_iterations; ++it) {
    auto next = AssignNearest(data, centers);
    const bool converged = next == assign;
    assign = std::move(next);
    if (converged) break;
    RowMatrixXf sums = RowMatrixXf::Zero(k, d);
    std::vector<int> counts(k, 0);
    for (Eigen::Index i = 0; i < n; ++i) {
      sums.row(assign[i]) += data.row(i);
      ++counts[assign[i]];
    }
    for (Eigen::Index c = 0; c < k; ++c) {
      if (counts[c] > 0) {
        centers.row(c) = sums.row(c) / static_cast<float>(counts[c]);
      } else {
        // Empty cluster: re-seed at the point farthest from its centre (deterministic).
        Eigen::Index far = 0;
        float fd = -1;
        for (Eigen::Index i = 0; i < n; ++i) {
          const float dd = (data.row(i) - centers.row(assign[i])).squaredNorm();
          if (dd > fd) {
            fd = dd;
            far = i;
          }
        }
        centers.row(c) = data.row(far);
      }
    }
  }
  return centers;
}

void VladOptions::Check() const {
  if (num_clusters < 1 || num_clusters > 4096)
    throw OptionError("vlad.num_clusters must be in [1, 4096], got " +
                      std::to_string(num_clusters));
  if (max_training_descriptors < num_clusters)
    throw OptionError("vlad.max_training_descriptors must be >= num_clusters");
  if (kmeans_iterations < 1) throw OptionError("vlad.kmeans_iterations must be >= 1");
}

std::string VladOptions::Tag() const {
  std::ostringstream s;
  s << "vlad" << num_clusters << (power_norm ? ",ssr" : "") << (intra_norm ? ",intra" : "")
    << ",seed" << seed;
  return s.str();
}

nlohmann::json VladOptions::ToJson() const {
  return {{"num_clusters", num_clusters},
          {"power_norm", power_norm},
          {"intra_norm", intra_norm},
          {"max_training_descriptors", max_training_descriptors},
          {"kmeans_iterations", kmeans_iterations},
          {"seed", seed},
          {"tag", Tag()}};
}

VladOptions VladOptions::FromJson(const nlohmann::json& j) {
  const JsonFields f(j, "vlad");
  VladOptions o;
  f.Get("num_clusters", o.num_clusters);
  f.Get("power_norm", o.power_norm);
  f.Get("intra_norm", o.intra_norm);
  f.Get("max_training_descriptors", o.max_training_descriptors);
  f.Get("kmeans_iterations", o.kmeans_iterations);
  f.Get("seed", o.seed);
  o.Check();
  return o;
}

VladVocabulary VladVocabulary::Train(const RowMatrixXf& desc, const VladOptions& opt) {
  opt.Check();
  RowMatrixXf sample;
  if (desc.rows() > opt.max_training_descriptors) {
    std::vector<Eigen::Index> idx(desc.rows());
    std::iota(idx.begin(), idx.end(), 0);
    std::mt19937_64 rng(opt.seed ^ 0x9E3779B97F4A7C15ULL);
    // Partial Fisher-Yates: the first m entries are a uniform sample.
    const Eigen::Index m = opt.max_training_descriptors;
    for (Eigen::Index i = 0; i < m; ++i) {
      std::uniform_int_distribution<Eigen::Index> u(i, desc.rows() - 1);
      std::swap(idx[i], idx[u(rng)]);
    }
    idx.resize(m);
    std::sort(idx.begin(), idx.end());
    sample.resize(m, desc.cols());
    for (Eigen::Index i = 0; i < m; ++i) sample.row(i) = desc.row(idx[i]);
  } else {
    sample = desc;
  }
  KMeansOptions ko;
  ko.num_clusters = opt.num_clusters;
  ko.max_iterations = opt.kmeans_iterations;
  ko.seed = opt.seed;
  return VladVocabulary(KMeans(sample, ko), opt);
}

Eigen::VectorXf VladVocabulary::Encode(const cv::Mat& descriptors) const {
  const Eigen::Index k = centers_.rows(), d = centers_.cols();
  Eigen::VectorXf v = Eigen::VectorXf::Zero(k * d);
  if (descriptors.rows == 0) return v;
  if (descriptors.type() != CV_32F || descriptors.cols != d)
    throw Error("VLAD: descriptors are " + std::to_string(descriptors.cols) + "-d (type " +
                std::to_string(descriptors.type()) + "), vocabulary is " + std::to_string(d) +
                "-d float");
  cv::Mat c = descriptors.isContinuous() ? descriptors : descriptors.clone();
  Eigen::Map<const RowMatrixXf> X(c.ptr<float>(), c.rows, c.cols);
  const RowMatrixXf Xm = X;
  const auto assign = AssignNearest(Xm, centers_);
  for (Eigen::Index i = 0; i < Xm.rows(); ++i) {
    if (!Xm.row(i).allFinite()) continue;  // a NaN descriptor contributes nothing
    v.segment(assign[i] * d, d) += (Xm.row(i) - centers_.row(assign[i])).transpose();
  }
  if (options_.power_norm)
    for (Eigen::Index i = 0; i < v.size(); ++i)
      v[i] = std::copysign(std::sqrt(std::abs(v[i])), v[i]);
  if (options_.intra_norm) {
    for (Eigen::Index c2 = 0; c2 < k; ++c2) {
      const float nrm = v.segment(c2 * d, d).norm();
      if (nrm > 0) v.segment(c2 * d, d) /= nrm;
    }
  }
  const float nrm = v.norm();
  if (nrm > 0) v /= nrm;
  return v;
}

namespace {
constexpr char kMatMagic[8] = {'U', 'L', 'M', 'A', 'T', '\0', '\0', '\0'};
// Largest rows or cols a matrix file header may claim; reading refuses more, naming the file.
constexpr int64_t kMaxMatrixFileDimension = int64_t{1} << 31;
// WriteMatrixFile starts the data at a multiple of this many bytes.
constexpr std::size_t kMatDataAlignment = 64;

// The header length stored after the magic in the first 16 bytes of a file of `file_size` bytes.
uint64_t MatrixHeaderLength(const char* first16, std::size_t file_size,
                            const std::filesystem::path& path) {
  if (file_size < 16 || std::memcmp(first16, kMatMagic, 8) != 0)
    throw Error("not an UnderLoc matrix file: " + path.string());
  uint64_t hl;
  std::memcpy(&hl, first16 + 8, 8);
  if (hl > file_size - 16) throw Error("corrupt matrix file (header): " + path.string());
  return hl;
}

struct MatrixHeader {
  Eigen::Index rows = 0, cols = 0;
  std::vector<std::string> names;
  nlohmann::json provenance;
};

// Parses the JSON header and checks the file size against its dimensions, so a corrupt header
// cannot ask for more memory than the file holds.
MatrixHeader ParseMatrixHeader(const std::string& json, std::size_t file_size, bool want_names,
                               const std::filesystem::path& path) {
  const auto h = nlohmann::json::parse(json, nullptr, false);
  if (h.is_discarded() || !h.is_object())
    throw Error("corrupt matrix file (header JSON): " + path.string());
  const auto dimension = [&](const char* key) {
    const auto it = h.find(key);
    const int64_t x = it != h.end() && it->is_number_integer() ? it->get<int64_t>() : int64_t{-1};
    if (x < 0 || x > kMaxMatrixFileDimension)
      throw Error("corrupt matrix file (" + std::string(key) + " is not an integer in [0, " +
                  std::to_string(kMaxMatrixFileDimension) + "]): " + path.string());
    return static_cast<Eigen::Index>(x);
  };
  MatrixHeader m;
  m.rows = dimension("rows");
  m.cols = dimension("cols");
  const std::size_t data = file_size - 16 - json.size();
  if (data / sizeof(float) != static_cast<std::size_t>(m.rows * m.cols) ||
      data % sizeof(float) != 0)
    throw Error("corrupt matrix file (size " + std::to_string(file_size) +
                " bytes, the header says " + std::to_string(m.rows) + " x " +
                std::to_string(m.cols) + " floats after " + std::to_string(16 + json.size()) +
                "): " + path.string());
  if (want_names) {
    const auto it = h.find("row_names");
    if (it == h.end() || !it->is_array())
      throw Error("corrupt matrix file (row_names): " + path.string());
    for (const auto& name : *it) {
      if (!name.is_string()) throw Error("corrupt matrix file (row_names): " + path.string());
      m.names.push_back(name.get<std::string>());
    }
  }
  m.provenance = h.value("provenance", nlohmann::json::object());
  return m;
}
}  // namespace

MatrixFileWriter::MatrixFileWriter(const std::filesystem::path& path, Eigen::Index rows,
                                   Eigen::Index cols, const std::vector<std::string>& row_names,
                                   const nlohmann::json& provenance)
    : file_(path), rows_(rows), cols_(cols), set_(static_cast<std::size_t>(rows), 0) {
  if (rows < 0 || cols < 0)
    throw Error("MatrixFileWriter: negative dimensions for " + path.string());
  if (!row_names.empty() && static_cast<Eigen::Index>(row_names.size()) != rows)
    throw Error("WriteMatrixFile: row names do not match rows for " + path.string());
  std::string header = nlohmann::json{
      {"rows", rows},
      {"cols", cols},
      {"row_names", row_names},
      {"provenance",
       provenance}}.dump();
  // JSON allows trailing white space: pad so the data starts aligned.
  header.append((kMatDataAlignment - (16 + header.size()) % kMatDataAlignment) % kMatDataAlignment,
                ' ');
  std::string out(kMatMagic, 8);
  const uint64_t hl = header.size();
  out.append(reinterpret_cast<const char*>(&hl), 8);
  out += header;
  file_.WriteAt(0, out);
  data_offset_ = out.size();
}

void MatrixFileWriter::SetRows(Eigen::Index first, Eigen::Index count, const float* values) {
  if (first < 0 || count < 0 || first + count > rows_)
    throw Error("MatrixFileWriter: rows " + std::to_string(first) + ".." +
                std::to_string(first + count) + " outside 0.." + std::to_string(rows_) + " of " +
                file_.path().string());
  const std::size_t row_bytes = static_cast<std::size_t>(cols_) * sizeof(float);
  file_.WriteAt(data_offset_ + static_cast<uint64_t>(first) * row_bytes,
                std::string_view(reinterpret_cast<const char*>(values),
                                 static_cast<std::size_t>(count) * row_bytes));
  std::fill_n(set_.begin() + first, count, 1);
}

void MatrixFileWriter::Commit() {
  for (std::size_t i = 0; i < set_.size(); ++i)
    if (!set_[i])
      throw Error("MatrixFileWriter: row " + std::to_string(i) + " of " + file_.path().string() +
                  " was never written");
  file_.Commit();
}

void WriteMatrixFile(const std::filesystem::path& path, const RowMatrixXf& m,
                     const std::vector<std::string>& row_names, const nlohmann::json& provenance) {
  MatrixFileWriter out(path, m.rows(), m.cols(), row_names, provenance);
  out.SetRows(0, m.rows(), m.data());  // one write: the matrix is contiguous
  out.Commit();
}

RowMatrixXf ReadMatrixFile(const std::filesystem::path& path, std::vector<std::string>* row_names,
                           nlohmann::json* provenance) {
  const std::string s = ReadFileToString(path);
  const uint64_t hl = MatrixHeaderLength(s.data(), s.size(), path);
  MatrixHeader h = ParseMatrixHeader(s.substr(16, hl), s.size(), row_names != nullptr, path);
  RowMatrixXf m(h.rows, h.cols);
  if (m.size() > 0) std::memcpy(m.data(), s.data() + 16 + hl, m.size() * sizeof(float));
  if (row_names) *row_names = std::move(h.names);
  if (provenance) *provenance = std::move(h.provenance);
  return m;
}

MappedMatrixFile MappedMatrixFile::Open(const std::filesystem::path& path,
                                        std::vector<std::string>* row_names,
                                        nlohmann::json* provenance) {
  const auto sys = [&](const char* what) {
    return Error(std::string("cannot ") + what + " " + path.string() + ": " + std::strerror(errno));
  };
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) throw sys("open");
  struct CloseOnExit {
    int fd;
    ~CloseOnExit() { ::close(fd); }
  } const close_on_exit{fd};
  struct stat st {};
  if (::fstat(fd, &st) != 0) throw sys("stat");
  const auto size = static_cast<std::size_t>(st.st_size);
  // Reads exactly `n` bytes at `offset` (the size is known to cover them).
  const auto read_at = [&](std::string& out, std::size_t n, std::size_t offset) {
    out.resize(n);
    std::size_t done = 0;
    while (done < n) {
      const ssize_t r = ::pread(fd, out.data() + done, n - done, static_cast<off_t>(offset + done));
      if (r < 0 && errno == EINTR) continue;
      if (r <= 0)
        throw r < 0 ? sys("read") : Error("matrix file shrank while read: " + path.string());
      done += static_cast<std::size_t>(r);
    }
  };
  std::string first(16, '\0');
  if (size >= 16) read_at(first, 16, 0);
  const uint64_t hl = MatrixHeaderLength(first.data(), size, path);
  std::string json;
  read_at(json, hl, 16);
  MatrixHeader h = ParseMatrixHeader(json, size, row_names != nullptr, path);
  MappedMatrixFile m;
  m.rows_ = h.rows;
  m.cols_ = h.cols;
  const std::size_t offset = 16 + hl, bytes = size - offset;
  if (bytes == 0) {
    // Nothing to map (mmap of 0 bytes fails).
  } else if (offset % alignof(float) == 0) {
    void* p = ::mmap(nullptr, size, PROT_READ, MAP_SHARED, fd, 0);
    if (p == MAP_FAILED) throw sys("mmap");
    m.storage_ = std::shared_ptr<const void>(
        p, [size](const void* q) { ::munmap(const_cast<void*>(q), size); });
    m.data_ = reinterpret_cast<const float*>(static_cast<const char*>(p) + offset);
    m.mapped_ = true;
  } else {
    auto copy = std::make_shared<std::vector<float>>(bytes / sizeof(float));
    std::string raw;
    read_at(raw, bytes, offset);
    std::memcpy(copy->data(), raw.data(), bytes);
    m.data_ = copy->data();
    m.storage_ = std::move(copy);
  }
  if (row_names) *row_names = std::move(h.names);
  if (provenance) *provenance = std::move(h.provenance);
  return m;
}

}  // namespace underloc
