#include "underloc/report/html.h"

#include <algorithm>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>

#include "underloc/core/error.h"
#include "underloc/core/fs.h"

namespace underloc::report {
namespace fs = std::filesystem;

namespace {

// Concatenation by appending (GCC 12 warns falsely on chains of std::string operator+).
template <class... Parts>
std::string Cat(const Parts&... parts) {
  std::string out;
  (out.append(std::string_view(parts)), ...);
  return out;
}

const char* kStyle = R"CSS(
body { font-family: system-ui, -apple-system, "Segoe UI", Roboto, sans-serif; margin: 1.5em auto;
       max-width: 1200px; padding: 0 1em; color: #1d2a33; background: #fbfcfd; }
h1 { font-size: 1.6em; border-bottom: 2px solid #2a6f97; padding-bottom: .2em; }
h2 { font-size: 1.25em; margin-top: 1.6em; color: #2a6f97; }
h3 { font-size: 1.05em; }
table { border-collapse: collapse; margin: .6em 0; font-size: .92em; }
th, td { border: 1px solid #c9d3da; padding: .25em .6em; }
th { background: #e8eff4; }
td.num { text-align: right; font-variant-numeric: tabular-nums; }
figure { display: inline-block; margin: .4em .6em .4em 0; vertical-align: top; }
figure img { max-width: 100%; border: 1px solid #c9d3da; }
figcaption { font-size: .85em; color: #4b5d6b; }
.pair { border: 1px solid #c9d3da; border-radius: 6px; padding: .6em 1em; margin: 1em 0;
        background: #fff; }
.overlay { position: relative; display: inline-block; }
.overlay img { display: block; max-width: 100%; }
.overlay img.top { position: absolute; left: 0; top: 0; }
.slider { width: 220px; vertical-align: middle; }
code { background: #eef2f5; padding: 0 .25em; border-radius: 3px; }
#report-status { font-size: .75em; color: #8a99a6; }
)CSS";

// Opacity sliders and the status mark. Any error is reported in #report-status.
const char* kScript = R"JS(
(function () {
  var status = document.getElementById('report-status');
  var failed = false;
  function fail(msg) {
    failed = true;
    document.body.setAttribute('data-report-status', 'error');
    if (status) status.textContent = 'error: ' + msg;
  }
  window.addEventListener('error', function (e) { fail(e.message || 'a resource failed'); }, true);
  var sliders = document.querySelectorAll('input.slider');
  try {
    for (var i = 0; i < sliders.length; ++i) {
      (function (s) {
        var top = document.getElementById(s.getAttribute('data-target'));
        if (!top) throw new Error('slider without overlay: ' + s.getAttribute('data-target'));
        var update = function () { top.style.opacity = s.value / 100; };
        s.addEventListener('input', update);
        update();
      })(sliders[i]);
    }
  } catch (e) { fail(e.message); }
  window.addEventListener('load', function () {
    if (failed) return;
    var images = document.images, broken = 0;
    for (var k = 0; k < images.length; ++k)
      if (!images[k].complete || images[k].naturalWidth === 0) ++broken;
    if (broken) { fail(broken + ' image(s) did not decode'); return; }
    document.body.setAttribute('data-report-status', 'ok');
    if (status) status.textContent = 'ok: ' + images.length + ' images, ' + sliders.length +
                                     ' sliders';
  });
})();
)JS";

std::string DataUri(const cv::Mat& image, bool png, int max_side) {
  cv::Mat img = image;
  const int side = std::max(img.cols, img.rows);
  if (max_side > 0 && side > max_side) {
    const double s = static_cast<double>(max_side) / side;
    cv::resize(image, img, cv::Size(), s, s, cv::INTER_AREA);
  }
  if (img.depth() != CV_8U) img.convertTo(img, CV_8U);
  std::vector<uchar> buf;
  std::vector<int> params;
  if (!png) params = {cv::IMWRITE_JPEG_QUALITY, 88};
  if (!cv::imencode(png ? ".png" : ".jpg", img, buf, params))
    throw Error("html report: cannot encode an image");
  return Cat(png ? "data:image/png;base64," : "data:image/jpeg;base64,",
             Base64(std::string_view(reinterpret_cast<const char*>(buf.data()), buf.size())));
}

std::string Figure(const std::string& caption, const std::string& uri) {
  std::string s = "<figure><img src=\"";
  s += uri;
  s += "\" alt=\"";
  s += HtmlEscape(caption);
  s += "\"><figcaption>";
  s += HtmlEscape(caption);
  s += "</figcaption></figure>\n";
  return s;
}

// Inline Markdown of one line: `code`, **bold**, escaped text.
std::string Inline(std::string_view text) {
  std::string out;
  std::size_t i = 0;
  while (i < text.size()) {
    if (text[i] == '`') {
      const std::size_t j = text.find('`', i + 1);
      if (j != std::string_view::npos) {
        out += "<code>";
        out += HtmlEscape(text.substr(i + 1, j - i - 1));
        out += "</code>";
        i = j + 1;
        continue;
      }
    }
    if (text.substr(i, 2) == "**") {
      const std::size_t j = text.find("**", i + 2);
      if (j != std::string_view::npos) {
        out += "<b>";
        out += Inline(text.substr(i + 2, j - i - 2));
        out += "</b>";
        i = j + 2;
        continue;
      }
    }
    out += HtmlEscape(text.substr(i, 1));
    ++i;
  }
  return out;
}

std::vector<std::string> SplitRow(std::string_view line) {
  // "| a | b |" -> {"a", "b"}; "\|" is a literal bar.
  std::vector<std::string> cells;
  std::string cur;
  std::size_t start = line.find('|');
  if (start == std::string_view::npos) return cells;
  for (std::size_t i = start + 1; i < line.size(); ++i) {
    if (line[i] == '\\' && i + 1 < line.size() && line[i + 1] == '|') {
      cur += '|';
      ++i;
    } else if (line[i] == '|') {
      const auto b = cur.find_first_not_of(' '), e = cur.find_last_not_of(' ');
      cells.push_back(b == std::string::npos ? "" : cur.substr(b, e - b + 1));
      cur.clear();
    } else {
      cur += line[i];
    }
  }
  return cells;
}

bool IsSeparatorRow(const std::vector<std::string>& cells) {
  if (cells.empty()) return false;
  for (const auto& c : cells)
    if (c.empty() || c.find_first_not_of(":-") != std::string::npos) return false;
  return true;
}

}  // namespace

std::string HtmlEscape(std::string_view text) {
  std::string out;
  out.reserve(text.size());
  for (char c : text) {
    switch (c) {
      case '&':
        out += "&amp;";
        break;
      case '<':
        out += "&lt;";
        break;
      case '>':
        out += "&gt;";
        break;
      case '"':
        out += "&quot;";
        break;
      case '\'':
        out += "&#39;";
        break;
      default:
        out += c;
    }
  }
  return out;
}

std::string Base64(std::string_view bytes) {
  static const char* kAlphabet = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out;
  out.reserve((bytes.size() + 2) / 3 * 4);
  std::size_t i = 0;
  for (; i + 2 < bytes.size(); i += 3) {
    const unsigned v = (static_cast<unsigned char>(bytes[i]) << 16) |
                       (static_cast<unsigned char>(bytes[i + 1]) << 8) |
                       static_cast<unsigned char>(bytes[i + 2]);
    out += kAlphabet[(v >> 18) & 63];
    out += kAlphabet[(v >> 12) & 63];
    out += kAlphabet[(v >> 6) & 63];
    out += kAlphabet[v & 63];
  }
  if (i < bytes.size()) {
    unsigned v = static_cast<unsigned char>(bytes[i]) << 16;
    if (i + 1 < bytes.size()) v |= static_cast<unsigned char>(bytes[i + 1]) << 8;
    out += kAlphabet[(v >> 18) & 63];
    out += kAlphabet[(v >> 12) & 63];
    out += i + 1 < bytes.size() ? kAlphabet[(v >> 6) & 63] : '=';
    out += '=';
  }
  return out;
}

HtmlReport::HtmlReport(std::string title) : title_(std::move(title)) {}

void HtmlReport::Heading(const std::string& text, int level) {
  level = std::clamp(level, 1, 4);
  const std::string tag = Cat("h", std::to_string(level));
  body_ += Cat("<", tag, ">", Inline(text), "</", tag, ">\n");
}

void HtmlReport::Paragraph(const std::string& text) { body_ += Cat("<p>", Inline(text), "</p>\n"); }

void HtmlReport::Table(const std::vector<std::string>& header,
                       const std::vector<std::vector<std::string>>& rows) {
  std::string s = "<table><thead><tr>";
  for (const auto& h : header) s += Cat("<th>", Inline(h), "</th>");
  s += "</tr></thead><tbody>\n";
  for (const auto& row : rows) {
    s += "<tr>";
    for (std::size_t c = 0; c < row.size(); ++c) {
      // Cells that start like a number are right-aligned.
      const bool num = c > 0 && !row[c].empty() &&
                       (std::isdigit(static_cast<unsigned char>(row[c][0])) ||
                        (row[c][0] == '-' && row[c].size() > 1));
      s += num ? "<td class=\"num\">" : "<td>";
      s += Inline(row[c]);
      s += "</td>";
    }
    s += "</tr>\n";
  }
  s += "</tbody></table>\n";
  body_ += s;
}

void HtmlReport::Image(const std::string& caption, const cv::Mat& image, bool png, int max_side) {
  if (image.empty()) return;
  body_ += Figure(caption, DataUri(image, png, max_side));
}

void HtmlReport::ImageFile(const std::string& caption, const fs::path& file) {
  std::string ext = file.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(),
                 [](unsigned char c) { return std::tolower(c); });
  const char* mime = ext == ".png"                     ? "image/png"
                     : ext == ".svg"                   ? "image/svg+xml"
                     : ext == ".jpg" || ext == ".jpeg" ? "image/jpeg"
                                                       : nullptr;
  if (!mime || !fs::is_regular_file(file)) {
    body_ += Cat("<p><i>", HtmlEscape(caption), ": ", HtmlEscape(file.filename().string()),
                 mime ? " is missing" : " is not an image the report embeds", "</i></p>\n");
    return;
  }
  std::string uri = "data:";
  uri += mime;
  uri += ";base64,";
  uri += Base64(ReadFileToString(file));
  body_ += Figure(caption, uri);
}

void HtmlReport::Markdown(std::string_view md, const fs::path& base_dir) {
  std::vector<std::string> lines;
  {
    std::string cur;
    for (char c : md) {
      if (c == '\n') {
        lines.push_back(cur);
        cur.clear();
      } else if (c != '\r') {
        cur += c;
      }
    }
    if (!cur.empty()) lines.push_back(cur);
  }
  std::string para;
  auto flush = [&] {
    if (!para.empty()) body_ += Cat("<p>", Inline(para), "</p>\n");
    para.clear();
  };
  for (std::size_t i = 0; i < lines.size(); ++i) {
    const std::string& line = lines[i];
    if (line.empty()) {
      flush();
      continue;
    }
    if (line[0] == '#') {
      flush();
      const std::size_t level = line.find_first_not_of('#');
      if (level != std::string::npos)
        Heading(line.substr(line.find_first_not_of(' ', level)), static_cast<int>(level));
      continue;
    }
    if (line.rfind("![", 0) == 0) {
      flush();
      const std::size_t close = line.find("](");
      const std::size_t end = line.rfind(')');
      if (close != std::string::npos && end != std::string::npos && end > close)
        ImageFile(line.substr(2, close - 2), base_dir / line.substr(close + 2, end - close - 2));
      continue;
    }
    if (line[0] == '|') {
      flush();
      std::vector<std::string> header = SplitRow(line);
      std::vector<std::vector<std::string>> rows;
      std::size_t j = i + 1;
      if (j < lines.size() && IsSeparatorRow(SplitRow(lines[j]))) ++j;
      for (; j < lines.size() && !lines[j].empty() && lines[j][0] == '|'; ++j)
        rows.push_back(SplitRow(lines[j]));
      Table(header, rows);
      i = j - 1;
      continue;
    }
    if (line.rfind("- ", 0) == 0) {
      flush();
      body_ += "<ul>";
      std::size_t j = i;
      for (; j < lines.size() && lines[j].rfind("- ", 0) == 0; ++j)
        body_ += Cat("<li>", Inline(std::string_view(lines[j]).substr(2)), "</li>");
      body_ += "</ul>\n";
      i = j - 1;
      continue;
    }
    if (!para.empty()) para += ' ';
    para += line;
  }
  flush();
}

void HtmlReport::Pair(const HtmlPair& p) {
  body_ += "<div class=\"pair\">\n";
  if (!p.title.empty()) body_ += Cat("<h3>", HtmlEscape(p.title), "</h3>\n");
  if (!p.query.empty()) body_ += Figure("query", DataUri(p.query, false, 480));
  if (!p.db.empty()) body_ += Figure("database image", DataUri(p.db, false, 480));
  if (!p.db.empty() && !p.query_warped.empty()) {
    const std::string id = Cat("overlay-", std::to_string(++sliders_));
    body_ += Cat("<figure><div class=\"overlay\"><img src=\"", DataUri(p.db, false, 640),
                 "\" alt=\"database image\"><img class=\"top\" id=\"", id, "\" src=\"",
                 DataUri(p.query_warped, false, 640),
                 "\" alt=\"query warped into the database image\"></div><figcaption>query "
                 "warped into the database image; opacity <input class=\"slider\" "
                 "type=\"range\" min=\"0\" max=\"100\" value=\"50\" data-target=\"",
                 id, "\"></figcaption></figure>\n");
  }
  if (!p.change_map.empty()) body_ += Figure("change map", DataUri(p.change_map, true, 640));
  if (!p.region_labels.empty())
    body_ += Figure("region labels", DataUri(p.region_labels, true, 640));
  for (const auto& [caption, img] : p.extra)
    if (!img.empty()) body_ += Figure(caption, DataUri(img, true, 640));
  if (!p.legend.empty()) body_ += Cat("<p><small>", Inline(p.legend), "</small></p>\n");
  if (!p.facts.empty()) {
    std::vector<std::vector<std::string>> rows;
    for (const auto& [k, v] : p.facts) rows.push_back({k, v});
    Table({"measure", "value"}, rows);
  }
  body_ += "</div>\n";
}

std::string HtmlReport::Render() const {
  std::string s = "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">\n<title>";
  s += HtmlEscape(title_);
  s +=
      "</title>\n<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n<style>";
  s += kStyle;
  s += "</style></head>\n<body data-report-status=\"loading\">\n<h1>";
  s += HtmlEscape(title_);
  s += "</h1>\n";
  s += body_;
  s += "<p id=\"report-status\">script did not run</p>\n<script>";
  s += kScript;
  s += "</script>\n</body></html>\n";
  return s;
}

void HtmlReport::Write(const fs::path& path) const { WriteFileAtomic(path, Render()); }

}  // namespace underloc::report
