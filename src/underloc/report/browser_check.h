#pragma once
// Test helper: renders an HTML file in headless Chromium (Debian package `chromium`, installed by
// scripts/setup.sh) and reports what the page did. Used by the tests of every HTML report.
//
//   const BrowserCheck c = RenderInChromium("OUT/report.html", "OUT/shot.png", {1280, 1600});
//   if (!c.available) GTEST_SKIP() << c.message;
//   EXPECT_EQ(c.status, "ok");              // <body data-report-status> after the load event
//   EXPECT_EQ(c.screenshot.size(), cv::Size(1280, 1600));
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <regex>
#include <string>

#include "underloc/core/fs.h"

namespace underloc::report {

struct BrowserCheck {
  bool available = false;   // a Chromium binary was found
  std::string message;      // why not, or the command's failure
  std::string status;       // data-report-status of <body> in the DOM after load ("ok", "error")
  std::string status_text;  // text of #report-status
  std::string console;      // console / JavaScript error lines Chromium logged
  cv::Mat screenshot;       // BGR, the window size
};

inline std::string FindChromium() {
  for (const char* p : {"/usr/bin/chromium", "/usr/bin/chromium-browser", "/usr/bin/google-chrome"})
    if (std::filesystem::exists(p)) return p;
  return "";
}

// `screenshot` names the PNG to write (and the stem of Chromium's scratch files); with
// `take_screenshot` false only the DOM is read (one browser start instead of two).
inline BrowserCheck RenderInChromium(const std::filesystem::path& html,
                                     const std::filesystem::path& screenshot, cv::Size window,
                                     bool take_screenshot = true) {
  namespace fs = std::filesystem;
  BrowserCheck c;
  const std::string chromium = FindChromium();
  if (chromium.empty()) {
    c.message = "Chromium not found (apt install chromium; scripts/setup.sh installs it)";
    return c;
  }
  c.available = true;
  const fs::path dir = screenshot.parent_path();
  const fs::path profile = dir / (screenshot.stem().string() + "-profile");
  const fs::path dom = dir / (screenshot.stem().string() + "-dom.html");
  const fs::path log = dir / (screenshot.stem().string() + "-chromium.log");
  // --no-sandbox: tests run as root in CI; a profile of its own per call: calls may run at once.
  const std::string common =
      chromium + " --headless --no-sandbox --disable-gpu --hide-scrollbars " +
      "--no-first-run --disable-extensions --enable-logging=stderr --v=0 " +
      "--user-data-dir=" + profile.string() + " --window-size=" + std::to_string(window.width) +
      "," + std::to_string(window.height) + " ";
  const std::string url = "file://" + fs::absolute(html).string();
  const std::string shot_cmd = common + "--screenshot=" + fs::absolute(screenshot).string() + " " +
                               url + " > /dev/null 2> " + log.string();
  const std::string dom_cmd =
      common + "--dump-dom " + url + " > " + dom.string() + " 2>> " + log.string();
  if ((take_screenshot && std::system(shot_cmd.c_str()) != 0) ||
      std::system(dom_cmd.c_str()) != 0) {
    c.message = "chromium failed: " + ReadFileToString(log);
    return c;
  }
  const std::string d = ReadFileToString(dom);
  std::smatch m;
  if (std::regex_search(d, m, std::regex("data-report-status=\"([a-z]+)\""))) c.status = m[1];
  if (std::regex_search(d, m, std::regex("id=\"report-status\">([^<]*)<"))) c.status_text = m[1];
  const std::string l = ReadFileToString(log);
  std::size_t pos = 0;
  while (pos < l.size()) {
    const std::size_t end = l.find('\n', pos);
    const std::string line =
        l.substr(pos, end == std::string::npos ? std::string::npos : end - pos);
    if (line.find("CONSOLE") != std::string::npos || line.find("Uncaught") != std::string::npos)
      c.console += line + "\n";
    if (end == std::string::npos) break;
    pos = end + 1;
  }
  if (take_screenshot) c.screenshot = cv::imread(screenshot.string(), cv::IMREAD_COLOR);
  fs::remove_all(profile);
  return c;
}

}  // namespace underloc::report
