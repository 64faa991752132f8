#pragma once
// Self-contained HTML reports: one file, every image embedded as a data URI, no network, a small
// inline script (opacity sliders of the warped overlays). Opens in any browser, offline.
//
//   HtmlReport r("UnderLoc demo");
//   r.Markdown(ReadFileToString("OUT/report/report.md"), "OUT/report");  // tables, plots
//   r.Pair(pair);                        // query, database image, overlay slider, change map
//   r.Write("OUT/report.html");          // atomic
//
// The page's script marks itself done in <body data-report-status="ok"> and in the element
// #report-status; an error in it is written there instead ("error: ..."), so a headless browser
// can tell a page that rendered from one that did not (tested with Chromium).
#include <filesystem>
#include <opencv2/core.hpp>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace underloc::report {

std::string HtmlEscape(std::string_view text);
std::string Base64(std::string_view bytes);

// One registered pair as a report shows it. Images are 8-bit BGR (or grey); empty ones are left
// out. query_warped is the query warped into the database image (same size as db).
struct HtmlPair {
  std::string title;
  cv::Mat query, db, query_warped, change_map, region_labels;
  std::vector<std::pair<std::string, cv::Mat>> extra;      // more maps (caption, image), PNG
  std::vector<std::pair<std::string, std::string>> facts;  // label, value rows under the images
  std::string legend;  // a line explaining the colours of change_map / region_labels
};

class HtmlReport {
 public:
  explicit HtmlReport(std::string title);

  void Heading(const std::string& text, int level = 2);
  void Paragraph(const std::string& text);  // escaped
  void Table(const std::vector<std::string>& header,
             const std::vector<std::vector<std::string>>& rows);
  // An image; JPEG (quality 88) for photographs, PNG for maps and plots (`png`). Images longer
  // than `max_side` px are downscaled for the page (the files on disk keep full size).
  void Image(const std::string& caption, const cv::Mat& image, bool png = false,
             int max_side = 900);
  // An image file embedded as is (.png, .jpg/.jpeg, .svg); a missing file is a visible note.
  void ImageFile(const std::string& caption, const std::filesystem::path& file);
  // The subset of Markdown UnderLoc's own reports use: # headings, pipe tables, paragraphs,
  // "- " lists, `code`, **bold** and ![alt](file) images (embedded from `base_dir`).
  void Markdown(std::string_view markdown, const std::filesystem::path& base_dir);
  // Query, database image, the warped query over the database image with an opacity slider, the
  // change map and the region labels, then the facts table.
  void Pair(const HtmlPair& pair);

  std::string Render() const;
  void Write(const std::filesystem::path& path) const;  // atomic

 private:
  std::string title_;
  std::string body_;
  int sliders_ = 0;
};

}  // namespace underloc::report
