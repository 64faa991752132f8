#pragma once
// Error handling convention for UnderLoc:
//  - Contract violations and bad user input throw underloc::Error with a message that names the
//    offending item (file, row, model, option key).
//  - Expected per-item failures inside long runs (one unreadable image among 10 000) are caught by
//    the pipeline, recorded in the run summary, and skipped unless strict mode is on.
#include <stdexcept>
#include <string>

namespace underloc {

class Error : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// Thrown when an option struct fails its Check(); the message names the field and allowed range.
class OptionError : public Error {
 public:
  using Error::Error;
};

}  // namespace underloc
