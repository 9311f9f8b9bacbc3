// femrad::io — helpers shared by the JSON readers.
#include "json_util.hpp"

#include <femrad/error.hpp>

#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <memory>
#include <set>
#include <vector>

namespace femrad::io::detail {

namespace {

// A SAX pass that keeps, for every open object, the keys seen so far, and for every
// open array, the index of the next element.
class DuplicateKeys : public nlohmann::json_sax<nlohmann::json> {
  public:
    std::optional<std::string> found;

    bool null() override { return value(); }
    bool boolean(bool) override { return value(); }
    bool number_integer(number_integer_t) override { return value(); }
    bool number_unsigned(number_unsigned_t) override { return value(); }
    bool number_float(number_float_t, const string_t&) override { return value(); }
    bool string(string_t&) override { return value(); }
    bool binary(binary_t&) override { return value(); }
    bool start_object(std::size_t) override {
        m_stack.push_back({false, {}, "", 0});
        return true;
    }
    bool key(string_t& k) override {
        Frame& f = m_stack.back();
        f.key = k;
        if (!f.keys.insert(k).second) {
            found = pointer();
            return false;  // stop at the first one
        }
        return true;
    }
    bool end_object() override {
        m_stack.pop_back();
        return value();
    }
    bool start_array(std::size_t) override {
        m_stack.push_back({true, {}, "", 0});
        return true;
    }
    bool end_array() override {
        m_stack.pop_back();
        return value();
    }
    bool parse_error(std::size_t, const std::string&,
                     const nlohmann::detail::exception&) override {
        return false;
    }

  private:
    struct Frame {
        bool array;
        std::set<std::string> keys;
        std::string key;
        std::size_t index;
    };
    bool value() {
        if (!m_stack.empty() && m_stack.back().array)
            ++m_stack.back().index;
        return true;
    }
    std::string pointer() const {
        std::string p;
        for (const Frame& f : m_stack) {
            p += '/';
            if (f.array) {
                p += std::to_string(f.index);
                continue;
            }
            for (const char c : f.key)
                p += c == '~' ? "~0" : c == '/' ? "~1" : std::string(1, c);
        }
        return p;
    }
    std::vector<Frame> m_stack;
};

}  // namespace

std::optional<std::string> duplicate_key(const std::string& text) {
    DuplicateKeys sax;
    nlohmann::json::sax_parse(text, &sax);
    return sax.found;
}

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
