#include "underloc/report/plot.h"

#include <cairo-svg.h>
#include <cairo.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <memory>

#include "underloc/core/error.h"
#include "underloc/core/fs.h"

namespace underloc::report {
namespace fs = std::filesystem;

Color PaletteColor(std::size_t i) {
  static const Color kPalette[] = {{0.000, 0.447, 0.698, 1}, {0.835, 0.369, 0.000, 1},
                                   {0.000, 0.620, 0.451, 1}, {0.800, 0.475, 0.655, 1},
                                   {0.337, 0.706, 0.914, 1}, {0.902, 0.624, 0.000, 1},
                                   {0.000, 0.000, 0.000, 1}, {0.941, 0.894, 0.259, 1}};
  return kPalette[i % (sizeof(kPalette) / sizeof(kPalette[0]))];
}

void PlotOptions::Check() const {
  if (width_px < 200 || width_px > 8000 || height_px < 150 || height_px > 8000) {
    throw OptionError("plot: width_px must be in [200, 8000] and height_px in [150, 8000]");
  }
  if (x_min && x_max && !(*x_min < *x_max)) throw OptionError("plot: x_min must be < x_max");
  if (y_min && y_max && !(*y_min < *y_max)) throw OptionError("plot: y_min must be < y_max");
  if (log_x && x_min && *x_min <= 0) throw OptionError("plot: log_x needs x_min > 0");
  if (!(x_scale != 0.0) || !(y_scale != 0.0)) throw OptionError("plot: scales must be non-zero");
}

std::vector<double> NiceTicks(double lo, double hi, int target) {
  std::vector<double> ticks;
  if (!std::isfinite(lo) || !std::isfinite(hi) || hi <= lo || target < 2) return ticks;
  const double raw = (hi - lo) / (target - 1);
  const double mag = std::pow(10.0, std::floor(std::log10(raw)));
  const double f = raw / mag;
  const double step = (f <= 1.0   ? 1.0
                       : f <= 2.0 ? 2.0
                       : f <= 2.5 ? 2.5
                       : f <= 5.0 ? 5.0
                                  : 10.0) *
                      mag;
  const double start = std::ceil(lo / step - 1e-9) * step;
  for (double t = start; t <= hi + step * 1e-9; t += step) {
    ticks.push_back(std::abs(t) < step * 1e-9 ? 0.0 : t);
    if (ticks.size() > 100) break;
  }
  return ticks;
}

namespace {

std::string FormatTick(double v) {
  char buf[64];
  const double a = std::abs(v);
  if (a >= 1e6 && a < 1e13 && std::abs(v - std::round(v)) < 1e-6) {
    std::snprintf(buf, sizeof buf, "%.0f", v);
  } else if (a != 0.0 && (a >= 1e6 || a < 1e-3)) {
    std::snprintf(buf, sizeof buf, "%.3g", v);
  } else {
    std::snprintf(buf, sizeof buf, "%.6g", v);
  }
  return buf;
}

struct Frame {
  double left, top, right, bottom;  // plot area in px
  double x0, x1, y0, y1;            // data limits
  bool log_x;
  double X(double x) const {
    const double a = log_x ? std::log10(x) : x, lo = log_x ? std::log10(x0) : x0,
                 hi = log_x ? std::log10(x1) : x1;
    return left + (a - lo) / (hi - lo) * (right - left);
  }
  double Y(double y) const { return bottom - (y - y0) / (y1 - y0) * (bottom - top); }
};

void SetColor(cairo_t* cr, const Color& c) { cairo_set_source_rgba(cr, c.r, c.g, c.b, c.a); }

void Text(cairo_t* cr, const std::string& s, double x, double y, double ax, double ay, double size,
          bool bold = false, double angle = 0.0) {
  cairo_select_font_face(cr, "DejaVu Sans", CAIRO_FONT_SLANT_NORMAL,
                         bold ? CAIRO_FONT_WEIGHT_BOLD : CAIRO_FONT_WEIGHT_NORMAL);
  cairo_set_font_size(cr, size);
  cairo_text_extents_t e;
  cairo_text_extents(cr, s.c_str(), &e);
  cairo_save(cr);
  cairo_translate(cr, x, y);
  cairo_rotate(cr, angle);
  cairo_move_to(cr, -e.x_bearing - e.width * ax, -e.y_bearing - e.height * ay);
  cairo_show_text(cr, s.c_str());
  cairo_restore(cr);
}

double TextWidth(cairo_t* cr, const std::string& s, double size) {
  cairo_select_font_face(cr, "DejaVu Sans", CAIRO_FONT_SLANT_NORMAL, CAIRO_FONT_WEIGHT_NORMAL);
  cairo_set_font_size(cr, size);
  cairo_text_extents_t e;
  cairo_text_extents(cr, s.c_str(), &e);
  return e.x_advance;
}

void DrawMarker(cairo_t* cr, Marker m, double x, double y, double r) {
  switch (m) {
    case Marker::kCircle:
      cairo_new_sub_path(cr);
      cairo_arc(cr, x, y, r, 0, 2 * M_PI);
      cairo_fill(cr);
      break;
    case Marker::kDot:
      cairo_rectangle(cr, x - r, y - r, 2 * r, 2 * r);
      cairo_fill(cr);
      break;
    case Marker::kSquare:
      cairo_rectangle(cr, x - r, y - r, 2 * r, 2 * r);
      cairo_fill(cr);
      break;
    case Marker::kCross:
      cairo_move_to(cr, x - r, y - r);
      cairo_line_to(cr, x + r, y + r);
      cairo_move_to(cr, x - r, y + r);
      cairo_line_to(cr, x + r, y - r);
      cairo_stroke(cr);
      break;
  }
}

void CheckSeries(const std::vector<Series>& series) {
  for (std::size_t i = 0; i < series.size(); ++i) {
    if (series[i].x.size() != series[i].y.size()) {
      throw Error("plot: series " + std::to_string(i) + " ('" + series[i].label + "') has " +
                  std::to_string(series[i].x.size()) + " x but " +
                  std::to_string(series[i].y.size()) + " y values");
    }
  }
}

void Draw(cairo_t* cr, const std::vector<Series>& series, const PlotOptions& o) {
  const double W = o.width_px, H = o.height_px;
  const double fs_tick = 12, fs_label = 14, fs_title = 16, fs_legend = 12;
  cairo_set_source_rgb(cr, 1, 1, 1);
  cairo_paint(cr);

  // Data limits.
  double x0 = std::numeric_limits<double>::infinity(), x1 = -x0, y0 = x0, y1 = -x0;
  for (const Series& s : series) {
    for (std::size_t i = 0; i < s.x.size(); ++i) {
      if (!std::isfinite(s.x[i]) || !std::isfinite(s.y[i]) || (o.log_x && s.x[i] <= 0)) continue;
      x0 = std::min(x0, s.x[i]), x1 = std::max(x1, s.x[i]);
      y0 = std::min(y0, s.y[i]), y1 = std::max(y1, s.y[i]);
    }
  }
  if (!std::isfinite(x0)) x0 = o.log_x ? 1 : 0, x1 = o.log_x ? 10 : 1, y0 = 0, y1 = 1;
  auto pad = [](double& lo, double& hi, bool log) {
    if (hi <= lo) {
      const double d = log ? lo : std::max(1.0, std::abs(lo) * 0.1);
      lo = log ? lo / 2 : lo - d;
      hi = log ? hi * 2 : hi + d;
    } else if (!log) {
      const double d = (hi - lo) * 0.04;
      lo -= d;
      hi += d;
    }
  };
  pad(x0, x1, o.log_x);
  pad(y0, y1, false);
  if (o.x_min) x0 = *o.x_min;
  if (o.x_max) x1 = *o.x_max;
  if (o.y_min) y0 = *o.y_min;
  if (o.y_max) y1 = *o.y_max;

  // Margins: room for tick labels, axis labels and title.
  std::vector<double> yt = NiceTicks(y0, y1, 7);
  double ytw = 0;
  for (double t : yt) ytw = std::max(ytw, TextWidth(cr, FormatTick(t * o.y_scale), fs_tick));
  Frame f;
  f.left = 20 + ytw + (o.y_label.empty() ? 0 : fs_label + 10);
  f.right = W - 20;
  f.top = o.title.empty() ? 20 : 20 + fs_title + 12;
  f.bottom = H - (30 + fs_tick + (o.x_label.empty() ? 0 : fs_label + 8));
  f.log_x = o.log_x;
  if (o.equal_aspect) {
    const double sx = (f.right - f.left) / (x1 - x0), sy = (f.bottom - f.top) / (y1 - y0);
    if (sx > sy) {
      const double half = (f.right - f.left) / sy / 2, c = (x0 + x1) / 2;
      x0 = c - half, x1 = c + half;
    } else {
      const double half = (f.bottom - f.top) / sx / 2, c = (y0 + y1) / 2;
      y0 = c - half, y1 = c + half;
    }
    yt = NiceTicks(y0, y1, 7);
  }
  f.x0 = x0, f.x1 = x1, f.y0 = y0, f.y1 = y1;

  std::vector<double> xt = o.x_ticks;
  if (xt.empty()) {
    if (o.log_x) {
      for (double d = std::pow(10, std::floor(std::log10(x0))); d <= x1 * 1.0001; d *= 10) {
        for (double m : {1.0, 2.0, 5.0}) {
          if (d * m >= x0 * 0.9999 && d * m <= x1 * 1.0001) xt.push_back(d * m);
        }
      }
    } else {
      xt = NiceTicks(x0, x1, 8);
    }
  }
  // Grid.
  cairo_set_line_width(cr, 1.0);
  if (o.grid) {
    cairo_set_source_rgb(cr, 0.88, 0.88, 0.88);
    for (double t : xt) {
      if (t < x0 || t > x1) continue;
      cairo_move_to(cr, f.X(t), f.top);
      cairo_line_to(cr, f.X(t), f.bottom);
    }
    for (double t : yt) {
      cairo_move_to(cr, f.left, f.Y(t));
      cairo_line_to(cr, f.right, f.Y(t));
    }
    cairo_stroke(cr);
  }
  // Series, clipped to the plot area.
  cairo_save(cr);
  cairo_rectangle(cr, f.left, f.top, f.right - f.left, f.bottom - f.top);
  cairo_clip(cr);
  cairo_set_line_join(cr, CAIRO_LINE_JOIN_ROUND);
  cairo_set_line_cap(cr, CAIRO_LINE_CAP_ROUND);
  for (std::size_t si = 0; si < series.size(); ++si) {
    const Series& s = series[si];
    SetColor(cr, s.color.value_or(PaletteColor(si)));
    cairo_set_line_width(cr, s.line_width);
    const double dash[] = {6.0, 4.0};
    cairo_set_dash(cr, dash, s.dashed ? 2 : 0, 0);
    auto ok = [&](std::size_t i) {
      return std::isfinite(s.x[i]) && std::isfinite(s.y[i]) && !(o.log_x && s.x[i] <= 0);
    };
    if (s.style == SeriesStyle::kSegments) {
      for (std::size_t i = 0; i + 1 < s.x.size(); i += 2) {
        if (!ok(i) || !ok(i + 1)) continue;
        cairo_move_to(cr, f.X(s.x[i]), f.Y(s.y[i]));
        cairo_line_to(cr, f.X(s.x[i + 1]), f.Y(s.y[i + 1]));
      }
      cairo_stroke(cr);
    } else if (s.style != SeriesStyle::kMarkers) {
      bool pen = false;
      double prev_x = 0;
      for (std::size_t i = 0; i < s.x.size(); ++i) {
        if (!ok(i)) {
          pen = false;
          continue;
        }
        if (!pen) {
          cairo_move_to(cr, f.X(s.x[i]), f.Y(s.y[i]));
          pen = true;
        } else {
          if (s.style == SeriesStyle::kStep) cairo_line_to(cr, f.X(prev_x), f.Y(s.y[i]));
          cairo_line_to(cr, f.X(s.x[i]), f.Y(s.y[i]));
        }
        prev_x = s.x[i];
      }
      cairo_stroke(cr);
    }
    cairo_set_dash(cr, nullptr, 0, 0);
    if (s.style == SeriesStyle::kMarkers || s.style == SeriesStyle::kLineMarkers) {
      cairo_set_line_width(cr, std::max(1.0, s.line_width * 0.75));
      for (std::size_t i = 0; i < s.x.size(); ++i) {
        if (ok(i)) DrawMarker(cr, s.marker, f.X(s.x[i]), f.Y(s.y[i]), s.marker_size);
      }
    }
  }
  cairo_restore(cr);
  // Frame, ticks, labels.
  cairo_set_source_rgb(cr, 0.15, 0.15, 0.15);
  cairo_set_line_width(cr, 1.2);
  cairo_rectangle(cr, f.left, f.top, f.right - f.left, f.bottom - f.top);
  cairo_stroke(cr);
  for (double t : xt) {
    if (t < x0 - 1e-12 || t > x1 + 1e-12) continue;
    cairo_move_to(cr, f.X(t), f.bottom);
    cairo_line_to(cr, f.X(t), f.bottom + 5);
    cairo_stroke(cr);
    Text(cr, FormatTick(t * o.x_scale), f.X(t), f.bottom + 8, 0.5, 0.0, fs_tick);
  }
  for (double t : yt) {
    cairo_move_to(cr, f.left - 5, f.Y(t));
    cairo_line_to(cr, f.left, f.Y(t));
    cairo_stroke(cr);
    Text(cr, FormatTick(t * o.y_scale), f.left - 8, f.Y(t), 1.0, 0.5, fs_tick);
  }
  if (!o.x_label.empty()) {
    Text(cr, o.x_label, (f.left + f.right) / 2, H - 10, 0.5, 1.0, fs_label);
  }
  if (!o.y_label.empty()) {
    // Rotated by −90°: the text's x runs upwards.
    Text(cr, o.y_label, 12, (f.top + f.bottom) / 2, 0.5, 0.0, fs_label, false, -M_PI / 2);
  }
  if (!o.title.empty()) Text(cr, o.title, W / 2, 14, 0.5, 0.0, fs_title, true);
  // Legend.
  std::vector<std::size_t> items;
  for (std::size_t i = 0; i < series.size(); ++i) {
    if (!series[i].label.empty()) items.push_back(i);
  }
  if (o.legend != LegendPosition::kNone && !items.empty()) {
    double tw = 0;
    for (std::size_t i : items) tw = std::max(tw, TextWidth(cr, series[i].label, fs_legend));
    const double row = fs_legend + 8, bw = tw + 48, bh = row * items.size() + 10;
    const bool right =
        o.legend == LegendPosition::kTopRight || o.legend == LegendPosition::kBottomRight;
    const bool top = o.legend == LegendPosition::kTopRight || o.legend == LegendPosition::kTopLeft;
    const double bx = right ? f.right - bw - 10 : f.left + 10;
    const double by = top ? f.top + 10 : f.bottom - bh - 10;
    cairo_set_source_rgba(cr, 1, 1, 1, 0.88);
    cairo_rectangle(cr, bx, by, bw, bh);
    cairo_fill_preserve(cr);
    cairo_set_source_rgb(cr, 0.6, 0.6, 0.6);
    cairo_set_line_width(cr, 1.0);
    cairo_stroke(cr);
    for (std::size_t k = 0; k < items.size(); ++k) {
      const Series& s = series[items[k]];
      const double cy = by + 5 + row * (k + 0.5);
      SetColor(cr, s.color.value_or(PaletteColor(items[k])));
      cairo_set_line_width(cr, s.line_width);
      if (s.style != SeriesStyle::kMarkers) {
        const double dash[] = {6.0, 4.0};
        cairo_set_dash(cr, dash, s.dashed ? 2 : 0, 0);
        cairo_move_to(cr, bx + 8, cy);
        cairo_line_to(cr, bx + 36, cy);
        cairo_stroke(cr);
        cairo_set_dash(cr, nullptr, 0, 0);
      }
      if (s.style == SeriesStyle::kMarkers || s.style == SeriesStyle::kLineMarkers) {
        cairo_set_line_width(cr, std::max(1.0, s.line_width * 0.75));
        DrawMarker(cr, s.marker, bx + 22, cy, std::max(3.0, s.marker_size));
      }
      cairo_set_source_rgb(cr, 0.1, 0.1, 0.1);
      Text(cr, s.label, bx + 42, cy, 0.0, 0.5, fs_legend);
    }
  }
}

cairo_status_t AppendToString(void* closure, const unsigned char* data, unsigned int length) {
  static_cast<std::string*>(closure)->append(reinterpret_cast<const char*>(data), length);
  return CAIRO_STATUS_SUCCESS;
}

struct SurfaceDeleter {
  void operator()(cairo_surface_t* s) const { cairo_surface_destroy(s); }
};
struct ContextDeleter {
  void operator()(cairo_t* c) const { cairo_destroy(c); }
};

}  // namespace

std::string RenderPlotPng(const std::vector<Series>& series, const PlotOptions& options) {
  options.Check();
  CheckSeries(series);
  std::unique_ptr<cairo_surface_t, SurfaceDeleter> surface(
      cairo_image_surface_create(CAIRO_FORMAT_ARGB32, options.width_px, options.height_px));
  {
    std::unique_ptr<cairo_t, ContextDeleter> cr(cairo_create(surface.get()));
    Draw(cr.get(), series, options);
    if (cairo_status(cr.get()) != CAIRO_STATUS_SUCCESS) {
      throw Error(std::string("plot: cairo failed: ") +
                  cairo_status_to_string(cairo_status(cr.get())));
    }
  }
  std::string png;
  if (cairo_surface_write_to_png_stream(surface.get(), AppendToString, &png) !=
      CAIRO_STATUS_SUCCESS) {
    throw Error("plot: PNG encoding failed");
  }
  return png;
}

std::string RenderPlotSvg(const std::vector<Series>& series, const PlotOptions& options) {
  options.Check();
  CheckSeries(series);
  std::string svg;
  {
    std::unique_ptr<cairo_surface_t, SurfaceDeleter> surface(cairo_svg_surface_create_for_stream(
        AppendToString, &svg, options.width_px, options.height_px));
    std::unique_ptr<cairo_t, ContextDeleter> cr(cairo_create(surface.get()));
    Draw(cr.get(), series, options);
    if (cairo_status(cr.get()) != CAIRO_STATUS_SUCCESS) {
      throw Error(std::string("plot: cairo failed: ") +
                  cairo_status_to_string(cairo_status(cr.get())));
    }
    cr.reset();
    cairo_surface_finish(surface.get());
  }
  return svg;
}

std::vector<fs::path> WritePlot(const fs::path& stem, const std::vector<Series>& series,
                                const PlotOptions& options) {
  fs::path png = stem, svg = stem;
  png += ".png";
  svg += ".svg";
  WriteFileAtomic(png, RenderPlotPng(series, options));
  WriteFileAtomic(svg, RenderPlotSvg(series, options));
  return {png, svg};
}

std::vector<fs::path> WriteRecallAtKPlot(const fs::path& stem, const std::vector<Curve>& curves,
                                         const std::string& title) {
  std::vector<Series> series;
  std::vector<double> ks;
  for (const Curve& c : curves) {
    Series s{c.label, c.x, c.y, SeriesStyle::kLineMarkers};
    series.push_back(s);
    ks.insert(ks.end(), c.x.begin(), c.x.end());
  }
  std::sort(ks.begin(), ks.end());
  ks.erase(std::unique(ks.begin(), ks.end()), ks.end());
  PlotOptions o;
  o.title = title;
  o.x_label = "K (number of retrieved database images)";
  o.y_label = "Recall@K (%)";
  o.y_scale = 100;
  o.y_min = 0;
  o.y_max = 1;
  o.x_ticks = ks.size() <= 12 ? ks : std::vector<double>{};
  if (!ks.empty()) {
    // A wide K range (1 … |D|) reads better on a log axis.
    o.log_x = ks.front() > 0 && ks.back() / ks.front() >= 50;
    o.x_min = o.log_x ? ks.front() / 1.15 : ks.front() - 0.5;
    o.x_max = o.log_x ? ks.back() * 1.15 : ks.back() + 0.5;
  }
  o.y_max = 1.02;  // keep a 100 % curve off the frame
  o.legend = LegendPosition::kBottomRight;
  return WritePlot(stem, series, o);
}

std::vector<fs::path> WritePrPlot(const fs::path& stem, const std::vector<Curve>& curves,
                                  const std::string& title) {
  std::vector<Series> series;
  for (const Curve& c : curves) {
    Series s{c.label, c.x, c.y, SeriesStyle::kStep};
    if (!s.x.empty() && s.x.front() > 0.0) {  // start at recall 0 with the first precision
      s.x.insert(s.x.begin(), 0.0);
      s.y.insert(s.y.begin(), s.y.front());
    }
    series.push_back(s);
  }
  PlotOptions o;
  o.title = title;
  o.x_label = "Recall (%)";
  o.y_label = "Precision (%)";
  o.x_scale = o.y_scale = 100;
  o.x_min = o.y_min = 0;
  o.x_max = o.y_max = 1.02;  // keep 100 % lines off the frame
  o.legend = LegendPosition::kTopRight;
  return WritePlot(stem, series, o);
}

std::vector<fs::path> WriteTrajectoryMap(const fs::path& stem, const std::vector<MapPoint>& db,
                                         const std::vector<MapPoint>& queries,
                                         const std::vector<MapMatch>& matches,
                                         const std::string& title) {
  // Large (UTM) coordinates are shown relative to a round origin so tick labels stay short.
  double ox = 0.0, oy = 0.0;
  if (!db.empty() || !queries.empty()) {
    double mx = std::numeric_limits<double>::infinity(), my = mx;
    for (const auto* v : {&db, &queries}) {
      for (const auto& p : *v) mx = std::min(mx, p.x_m), my = std::min(my, p.y_m);
    }
    if (std::isfinite(mx) && std::abs(mx) > 1e4) ox = std::floor(mx / 100.0) * 100.0;
    if (std::isfinite(my) && std::abs(my) > 1e4) oy = std::floor(my / 100.0) * 100.0;
  }
  Series sdb{"database", {}, {}, SeriesStyle::kMarkers, Color{0.55, 0.55, 0.55, 0.8}};
  sdb.marker = Marker::kDot;
  sdb.marker_size = 1.5;
  for (const auto& p : db) sdb.x.push_back(p.x_m - ox), sdb.y.push_back(p.y_m - oy);
  Series lt{"", {}, {}, SeriesStyle::kSegments, kTrueGreen, 1.2};
  Series lf{"", {}, {}, SeriesStyle::kSegments, kFalseRed, 1.2};
  lt.color->a = lf.color->a = 0.6;
  Series qt{"query, best match true", {}, {}, SeriesStyle::kMarkers, kTrueGreen, 1.5,
            Marker::kCross,           3.5};
  Series qf{"query, best match false",
            {},
            {},
            SeriesStyle::kMarkers,
            kFalseRed,
            1.5,
            Marker::kCross,
            3.5};
  Series qn{"query, no match", {}, {}, SeriesStyle::kMarkers, Color{0.3, 0.5, 0.9, 1}, 1.5,
            Marker::kCross,    3.5};
  std::vector<char> drawn(queries.size(), 0);
  for (const MapMatch& m : matches) {
    if (m.query >= queries.size()) {
      throw Error("trajectory map: match for query " + std::to_string(m.query) + " of " +
                  std::to_string(queries.size()));
    }
    if (m.db >= static_cast<int>(db.size())) {
      throw Error("trajectory map: database index " + std::to_string(m.db) + " of " +
                  std::to_string(db.size()));
    }
    const MapPoint q{queries[m.query].x_m - ox, queries[m.query].y_m - oy};
    drawn[m.query] = 1;
    if (m.db < 0) {
      qn.x.push_back(q.x_m), qn.y.push_back(q.y_m);
      continue;
    }
    Series& line = m.is_true ? lt : lf;
    Series& mark = m.is_true ? qt : qf;
    line.x.insert(line.x.end(), {q.x_m, db[m.db].x_m - ox});
    line.y.insert(line.y.end(), {q.y_m, db[m.db].y_m - oy});
    mark.x.push_back(q.x_m), mark.y.push_back(q.y_m);
  }
  for (std::size_t i = 0; i < queries.size(); ++i) {
    if (!drawn[i]) qn.x.push_back(queries[i].x_m - ox), qn.y.push_back(queries[i].y_m - oy);
  }
  std::vector<Series> series = {sdb, lf, lt, qf, qt};
  if (!qn.x.empty()) series.push_back(qn);
  PlotOptions o;
  o.title = title;
  auto offset = [](const char* axis, double v) {
    char buf[96];
    if (v == 0.0) {
      std::snprintf(buf, sizeof buf, "%s (m)", axis);
    } else {
      std::snprintf(buf, sizeof buf, "%s \u2212 %.0f (m)", axis, v);
    }
    return std::string(buf);
  };
  o.x_label = offset("east", ox);
  o.y_label = offset("north", oy);
  o.width_px = 800;
  o.height_px = 800;
  o.equal_aspect = true;
  o.legend = LegendPosition::kTopRight;
  return WritePlot(stem, series, o);
}

}  // namespace underloc::report
