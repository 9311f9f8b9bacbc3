// femrad::io — helpers shared by the JSON readers.
#include "json_util.hpp"

#include <femrad/error.hpp>

#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <memory>

namespace femrad::io::detail {

std::string read_text_file(const std::string& path, const std::string& context) {
    const auto fail_read = [&](int err) {
        throw InputError(context, "", "cannot read " + path + ": " + std::strerror(err));
    };
    std::unique_ptr<std::FILE, int (*)(std::FILE*)> f(std::fopen(path.c_str(), "rb"),
                                                      &std::fclose);
    if (!f)
        fail_read(errno);
    std::string text;
    char buf[1 << 16];
    std::size_t n;
    while ((n = std::fread(buf, 1, sizeof buf, f.get())) > 0)
        text.append(buf, n);
    if (std::ferror(f.get()))
        fail_read(errno);
    return text;
}

std::string json_kind(const nlohmann::json& j) {
    if (j.is_array())
        return "array of " + std::to_string(j.size());
    return j.type_name();
}

void JsonReader::fail(const Pointer& p, const std::string& reason) const {
    throw InputError(m_context, p.to_string(), reason);
}

void JsonReader::require_object(const nlohmann::json& j, const Pointer& p) const {
    if (!j.is_object())
        fail(p, "expected an object, got " + json_kind(j));
}

std::string JsonReader::read_string(const nlohmann::json& j, const Pointer& p) const {
    if (!j.is_string())
        fail(p, "expected a string, got " + json_kind(j));
    return j.get<std::string>();
}

double JsonReader::read_number(const nlohmann::json& j, const Pointer& p) const {
    if (!j.is_number())
        fail(p, "expected a number, got " + json_kind(j));
    const double x = j.get<double>();
    if (!std::isfinite(x))
        fail(p, "expected a finite number");
    return x;
}

}  // namespace femrad::io::detail
