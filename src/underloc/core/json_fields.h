#pragma once
// Reading option structs back from the JSON their ToJson() writes.
//
// Rules shared by every `X::FromJson`: a missing key keeps the struct's in-class default (so
// artefacts written with fewer fields still load), a key of the wrong type throws Error naming
// "<struct>.<field>" and the type found, unknown keys are ignored. Usage:
//
//   const JsonFields f(j, "preprocess");
//   PreprocessOptions o;
//   f.Get("max_long_side", o.max_long_side);
#include <cstdint>
#include <limits>
#include <nlohmann/json.hpp>
#include <string>
#include <type_traits>
#include <utility>

#include "underloc/core/error.h"

namespace underloc {

class JsonFields {
 public:
  // `owner` names the struct in messages ("preprocess", "preprocess.calibration"). Throws Error
  // "<owner>: expected a JSON object, got <type>" unless `j` is an object. `j` must outlive this.
  JsonFields(const nlohmann::json& j, std::string owner) : j_(j), owner_(std::move(owner)) {
    if (!j_.is_object()) throw Error(owner_ + ": expected a JSON object, got " + Describe(j_));
  }
  JsonFields(nlohmann::json&&, std::string) = delete;  // would keep a reference to a temporary

  // Sets `field` from j[key] when the key is present; leaves it unchanged when missing. T is
  // bool, an integer type, a floating-point type or std::string. Integers must be JSON integers
  // within T's range; floating-point fields accept any JSON number; null is of no type here.
  template <class T>
  void Get(const std::string& key, T& field) const {
    const nlohmann::json* v = Find(key);
    if (!v) return;
    if constexpr (std::is_same_v<T, bool>) {
      if (!v->is_boolean()) Fail(key, "a boolean", *v);
      field = v->get<bool>();
    } else if constexpr (std::is_integral_v<T>) {
      if (!v->is_number_integer()) Fail(key, "an integer", *v);
      bool fits = false;
      if (v->is_number_unsigned()) {
        const auto u = v->get<std::uint64_t>();
        fits = std::in_range<T>(u);
        if (fits) field = static_cast<T>(u);
      } else {
        const auto s = v->get<std::int64_t>();
        fits = std::in_range<T>(s);
        if (fits) field = static_cast<T>(s);
      }
      if (!fits)
        Fail(key,
             std::string("an integer in [") + std::to_string(std::numeric_limits<T>::min()) + ", " +
                 std::to_string(std::numeric_limits<T>::max()) + "]",
             *v);
    } else if constexpr (std::is_floating_point_v<T>) {
      if (!v->is_number()) Fail(key, "a number", *v);
      field = v->get<T>();
    } else if constexpr (std::is_same_v<T, std::string>) {
      if (!v->is_string()) Fail(key, "a string", *v);
      field = v->get<std::string>();
    } else {
      static_assert(sizeof(T) == 0, "JsonFields::Get: unsupported field type");
    }
  }

  // Sets an enum `field` from the name at j[key] through `parse` (name -> enum, throwing
  // OptionError for an unknown name, e.g. ParseThresholdMethod); leaves it unchanged when the key
  // is missing. Errors name "<owner>.<key>".
  template <class E, class Parse>
  void GetEnum(const std::string& key, E& field, Parse parse) const {
    if (!Find(key)) return;
    std::string name;
    Get(key, name);
    try {
      field = parse(name);
    } catch (const OptionError& e) {
      throw Error(Name(key) + ": " + e.what());
    }
  }

  // The value at `key`, or nullptr when the key is missing (for nested and optional fields).
  const nlohmann::json* Find(const std::string& key) const {
    const auto it = j_.find(key);
    return it == j_.end() ? nullptr : &*it;
  }

  // "<owner>.<key>", the name used in messages (and as the owner of a nested object).
  std::string Name(const std::string& key) const { return owner_ + "." + key; }

  // Throws Error "<owner>.<key>: expected <what>, got <type> <value>".
  [[noreturn]] void Fail(const std::string& key, const std::string& what,
                         const nlohmann::json& got) const {
    throw Error(Name(key) + ": expected " + what + ", got " + Describe(got));
  }

 private:
  // Type name and (shortened) value, e.g. `string "640"`.
  static std::string Describe(const nlohmann::json& v) {
    if (v.is_null() || v.is_object() || v.is_array()) return v.type_name();
    std::string text = v.dump();
    if (text.size() > 40) text = text.substr(0, 37) + "...";
    return std::string(v.type_name()) + " " + text;
  }

  const nlohmann::json& j_;
  std::string owner_;
};

}  // namespace underloc
