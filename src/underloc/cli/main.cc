// The `underloc` command line: a thin layer over the stage libraries. See cli/command.h.
#include <spdlog/spdlog.h>

#include <algorithm>
#include <iostream>

#include "underloc/cli/command.h"
#include "underloc/core/allocator.h"
#include "underloc/core/error.h"
#include "underloc/core/version.h"
#ifdef UNDERLOC_HAVE_ONNX
#include "underloc/onnx/register.h"
#endif

namespace underloc::cli {
std::vector<CommandSpec>& CommandRegistry() {
  static std::vector<CommandSpec> registry;
  return registry;
}
}  // namespace underloc::cli

int main(int argc, char** argv) {
  using namespace underloc;
  KeepLargeAllocationsInHeap();
#ifdef UNDERLOC_HAVE_ONNX
  RegisterOnnxModels();  // learned extractors/matchers join the registries (--features xfeat ...)
#endif
  CLI::App app{
      "UnderLoc: find the same patch of seafloor again across image surveys, register the two "
      "images and measure what changed."};
  app.set_version_flag("--version", Version() + " (git " + GitRevision() + ")");
  app.require_subcommand(1);
  bool verbose = false;
  app.add_flag("-v,--verbose", verbose, "Verbose logging");
#ifdef UNDERLOC_HAVE_ONNX
  onnx::SessionOptions onnx_session;
  app.add_option(
         "--onnx-threads", onnx_session.threads,
         "Intra-op threads per ONNX Runtime session (lower it when queries run in parallel)")
      ->default_val(onnx_session.threads);
  app.add_option("--onnx-provider", onnx_session.provider,
                 "ONNX Runtime execution provider: cpu | cuda (when built with CUDA)")
      ->default_val(onnx_session.provider);
#endif

  auto& registry = cli::CommandRegistry();
  std::sort(registry.begin(), registry.end(),
            [](const auto& a, const auto& b) { return a.name < b.name; });
  std::vector<std::pair<CLI::App*, cli::RunFn>> runs;
  for (auto& spec : registry) {
    CLI::App* sub = app.add_subcommand(spec.name, spec.description);
    runs.emplace_back(sub, spec.setup(*sub));
  }
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  }
  spdlog::set_level(verbose ? spdlog::level::debug : spdlog::level::info);
#ifdef UNDERLOC_HAVE_ONNX
  try {
    onnx_session.Check();
  } catch (const Error& e) {
    std::cerr << "error: " << e.what() << "\n";
    return 2;
  }
  onnx::SetDefaultSessionOptions(onnx_session);
#endif
  spdlog::set_pattern("[%l] %v");
  try {
    for (auto& [sub, run] : runs) {
      if (sub->parsed()) return run();
    }
  } catch (const Error& e) {
    std::cerr << "error: " << e.what() << "\n";
    return 2;
  } catch (const std::exception& e) {
    std::cerr << "error (unexpected): " << e.what() << "\n";
    return 3;
  }
  return 1;
}
