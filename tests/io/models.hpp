// The real models of the shared data folder (FEMRAD_OBJ_MODELS, default
// FEMRAD_OBJ_MODELS_DIR beside the checkout), for the io tests that read them as they
// are.
#pragma once

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>

namespace femrad::io::test {

inline std::filesystem::path models_dir() {
    const char* env = std::getenv("FEMRAD_OBJ_MODELS");
    return env && *env ? std::filesystem::path(env)
                       : std::filesystem::path(FEMRAD_OBJ_MODELS_DIR);
}

inline std::string text_of(const std::filesystem::path& path) {
    std::ifstream in(path, std::ios::binary);
    return std::string(std::istreambuf_iterator<char>(in), {});
}

}  // namespace femrad::io::test
