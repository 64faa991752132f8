#pragma once
// Generic 2-D plots rendered with cairo to PNG and SVG: series of (x, y) points with labels,
// readable axes with "nice" ticks, axis labels with units, a legend. Used by `bench` (Recall@K
// curves, PR curves, trajectory map) and by the demo; nothing here knows about benchmarks.
//
//   report::Series s{"MegaLoc", {1, 5, 10}, {0.34, 0.55, 0.65}, report::SeriesStyle::kLineMarkers};
//   report::PlotOptions o;
//   o.x_label = "K";  o.y_label = "Recall@K (%)";  o.y_scale = 100;
//   report::WritePlot(out / "recall_at_k", {s}, o);   // writes recall_at_k.png and .svg
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

namespace underloc::report {

struct Color {
  double r = 0.0, g = 0.0, b = 0.0, a = 1.0;  // each in [0, 1]
};
// Colour i of a colour-blind-safe palette (Okabe–Ito), cycling.
Color PaletteColor(std::size_t i);
inline constexpr Color kTrueGreen{0.0, 0.62, 0.20, 1.0};
inline constexpr Color kFalseRed{0.85, 0.10, 0.10, 1.0};

enum class SeriesStyle {
  kLine,         // polyline through the points
  kLineMarkers,  // polyline plus a marker at every point
  kMarkers,      // markers only
  kSegments,     // independent segments (x[2i], y[2i]) – (x[2i+1], y[2i+1])
  kStep,         // steps: y[i] over (x[i−1], x[i]] (vertical, then horizontal; PR curves)
};
enum class Marker { kCircle, kCross, kSquare, kDot };

struct Series {
  std::string label;         // legend text; empty = not in the legend
  std::vector<double> x, y;  // same length; non-finite points are skipped
  SeriesStyle style = SeriesStyle::kLine;
  std::optional<Color> color = std::nullopt;  // default: PaletteColor(index of the series)
  double line_width = 2.0;                    // px
  Marker marker = Marker::kCircle;
  double marker_size = 4.0;  // radius, px
  bool dashed = false;
};

enum class LegendPosition { kTopRight, kTopLeft, kBottomRight, kBottomLeft, kNone };

struct PlotOptions {
  std::string title;
  std::string x_label;  // with units, e.g. "east (m)"
  std::string y_label;
  int width_px = 800;  // canvas size (SVG user units = px)
  int height_px = 560;
  std::optional<double> x_min, x_max, y_min, y_max;  // axis limits (default: data range)
  double x_scale = 1.0;  // tick labels show value·scale (e.g. 100 for percentages)
  double y_scale = 1.0;
  bool log_x = false;         // logarithmic x axis (all x must be > 0)
  bool equal_aspect = false;  // same metres per pixel on both axes (maps)
  bool grid = true;
  std::vector<double> x_ticks;  // explicit x ticks (e.g. the K values); empty = automatic
  LegendPosition legend = LegendPosition::kBottomRight;
  void Check() const;  // throws OptionError
};

// Encoded images. Throw underloc::Error on mismatched x/y sizes or bad options.
std::string RenderPlotPng(const std::vector<Series>& series, const PlotOptions& options);
std::string RenderPlotSvg(const std::vector<Series>& series, const PlotOptions& options);
// Writes <stem>.png and <stem>.svg atomically and returns both paths.
std::vector<std::filesystem::path> WritePlot(const std::filesystem::path& stem,
                                             const std::vector<Series>& series,
                                             const PlotOptions& options);

// "Nice" tick positions covering [lo, hi] with about `target` ticks (1, 2, 5 × 10^n steps).
std::vector<double> NiceTicks(double lo, double hi, int target = 6);

// Convenience plots over plain data.
struct Curve {
  std::string label;
  std::vector<double> x, y;
};
// Recall@K curves: x = K, y = recall in [0, 1] (shown in %); ticks at the K values.
std::vector<std::filesystem::path> WriteRecallAtKPlot(const std::filesystem::path& stem,
                                                      const std::vector<Curve>& curves,
                                                      const std::string& title);
// PR curves: x = recall, y = precision, both in [0, 1] (shown in %), drawn as steps so the area
// under each curve is the step-wise average precision (the curve starts at recall 0).
std::vector<std::filesystem::path> WritePrPlot(const std::filesystem::path& stem,
                                               const std::vector<Curve>& curves,
                                               const std::string& title);

struct MapPoint {
  double x_m = 0.0, y_m = 0.0;
};
struct MapMatch {
  std::size_t query = 0;  // index into the query positions
  int db = -1;            // matched database index; −1 = no match (query drawn grey)
  bool is_true = false;   // green when true, red when false
};
// Trajectory map (paper Fig. 3 bottom): database positions (grey dots), query positions as
// crosses, and each query's best match as a line to the matched database position, green true /
// red false. Equal aspect, metres on both axes.
std::vector<std::filesystem::path> WriteTrajectoryMap(const std::filesystem::path& stem,
                                                      const std::vector<MapPoint>& db,
                                                      const std::vector<MapPoint>& queries,
                                                      const std::vector<MapMatch>& matches,
                                                      const std::string& title);

}  // namespace underloc::report
