find_package(PkgConfig REQUIRED)
pkg_check_modules(CAIRO REQUIRED IMPORTED_TARGET cairo)
underloc_add_library(report
  SOURCES plot.cc markdown.cc bench_report.cc html.cc
  PUBLIC_DEPS underloc_core underloc_eval ${OpenCV_LIBS}
  PRIVATE_DEPS PkgConfig::CAIRO)
underloc_add_test(report/plot_test SOURCES plot_test.cc DEPS underloc_report ${OpenCV_LIBS})
underloc_add_test(report/bench_report_test SOURCES bench_report_test.cc DEPS underloc_report)
underloc_add_test(report/html_test SOURCES html_test.cc DEPS underloc_report ${OpenCV_LIBS})
