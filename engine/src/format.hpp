// femrad — how input values appear in messages (private header).
#pragma once

#include <charconv>
#include <string>

namespace femrad::detail {

// An input value in the shortest decimal form that reads back to the same double
// ("1.2", "0.99999999999", "nan"): the user sees exactly the number they gave.
inline std::string shortest(double x) {
    char buf[32];
    const auto res = std::to_chars(buf, buf + sizeof buf, x);
    return std::string(buf, res.ptr);
}

}  // namespace femrad::detail
