#pragma once
// Subcommand registry of the `underloc` binary. Each subcommand lives in its own cli/cmd_<name>.cc
// and registers itself with a static CommandRegistrar, so adding a command touches no shared file:
//
//   namespace {
//   underloc::cli::CommandRegistrar reg("simulate", "Write a synthetic survey", [](CLI::App& app) {
//     auto opts = std::make_shared<Options>();
//     app.add_option("--out", opts->out, "Output folder")->required();
//     return [opts]() -> int { ...; return 0; };   // exit code
//   });
//   }
//
// The setup function adds flags to the subcommand's CLI::App and returns the function run when the
// subcommand is chosen. Errors thrown as underloc::Error are printed as "error: <message>", exit 2.
#include <CLI/CLI.hpp>
#include <functional>
#include <string>
#include <vector>

namespace underloc::cli {

using RunFn = std::function<int()>;
using SetupFn = std::function<RunFn(CLI::App&)>;

struct CommandSpec {
  std::string name;
  std::string description;
  SetupFn setup;
};

std::vector<CommandSpec>& CommandRegistry();

struct CommandRegistrar {
  CommandRegistrar(std::string name, std::string description, SetupFn setup) {
    CommandRegistry().push_back({std::move(name), std::move(description), std::move(setup)});
  }
};

}  // namespace underloc::cli
