// femrad::io — helpers shared by the JSON readers (private to the io layer).
#pragma once

#include <nlohmann/json.hpp>

#include <string>

namespace femrad::io::detail {

using Pointer = nlohmann::json::json_pointer;

// The whole file, or InputError(context, "", "cannot read <path>: <why>").
std::string read_text_file(const std::string& path, const std::string& context);

// "string", "number", "array of 2", … for "expected …, got <what>".
std::string json_kind(const nlohmann::json& j);

// Reads typed values of one document, reporting InputError(context, pointer, reason).
class JsonReader {
  public:
    explicit JsonReader(std::string context) : m_context(std::move(context)) {}

    [[noreturn]] void fail(const Pointer& p, const std::string& reason) const;
    void require_object(const nlohmann::json& j, const Pointer& p) const;
    std::string read_string(const nlohmann::json& j, const Pointer& p) const;
    // Any finite number.
    double read_number(const nlohmann::json& j, const Pointer& p) const;

  private:
    std::string m_context;
};

}  // namespace femrad::io::detail
