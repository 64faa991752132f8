#pragma once
// Test helpers (GoogleTest) for the project's two error kinds, shared by the options' JSON
// round-trip tests of every stage. Include only from *_test.cc files.
#include <gtest/gtest.h>

#include <initializer_list>
#include <string>

#include "underloc/core/error.h"

namespace underloc::testing {

// Runs `f`, expects an Error that is not an OptionError (a JSON field error) whose message
// contains every needle.
template <class F>
void ExpectJsonError(F&& f, std::initializer_list<std::string> needles) {
  try {
    f();
    ADD_FAILURE() << "expected an Error";
  } catch (const OptionError& e) {
    ADD_FAILURE() << "expected a JSON field error, got OptionError: " << e.what();
  } catch (const Error& e) {
    for (const auto& n : needles)
      EXPECT_NE(std::string(e.what()).find(n), std::string::npos) << e.what();
  }
}

// Runs `f`, expects an OptionError (Check() refusing a value) whose message contains `needle`.
template <class F>
void ExpectOptionError(F&& f, const std::string& needle) {
  try {
    f();
    ADD_FAILURE() << "expected an OptionError";
  } catch (const OptionError& e) {
    EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
  }
}

}  // namespace underloc::testing
