// femrad::io — helpers shared by the JSON readers (private to the io layer).
#pragma once

#include <nlohmann/json.hpp>

#include <optional>
#include <string>

namespace femrad::io::detail {

using Pointer = nlohmann::json::json_pointer;

// The whole file, or InputError(context, "", "cannot read <path>: <why>").
std::string read_text_file(const std::string& path, const std::string& context);

// The JSON pointer to the second occurrence of the first key that appears twice in
// one object of a JSON text (RFC 8259 §4: names should be unique; a parser that keeps
// the last one would read {"degree": 9, "degree": 1} as 1). nullopt when every key is
// unique, or when the text does not parse (the parser says why).
std::optional<std::string> duplicate_key(const std::string& text);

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
