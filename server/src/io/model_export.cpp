// femrad::io — glTF 2.0 binary and PLY export of a solved model (model_export.hpp).
// The glTF layout follows the glTF 2.0 specification (Khronos): a 12-byte header
// ("glTF", version 2, length), a JSON chunk padded with spaces to 4 bytes and a BIN
// chunk padded with zeros.
#include "femrad/io/model_export.hpp"

#include <algorithm>
#include <array>
#include <cstdint>
#include <limits>
#include <string>

#include <nlohmann/json.hpp>

#include "femrad/basis.hpp"
#include "femrad/error.hpp"

namespace femrad::io {
namespace {

void append(std::string& out, const void* data, std::size_t bytes) {
    out.append(static_cast<const char*>(data), bytes);
}

template <typename T>
void append_value(std::string& out, T value) {
    append(out, &value, sizeof value);
}

}  // namespace

int export_subdivision(int degree) {
    return degree <= 1 ? 1 : 2 * degree;
}

ExportMesh export_mesh(const Result& result) {
    const Mesh& mesh = result.mesh;
    FEMRAD_CHECK_EQ(result.nodes.size(), mesh.nodes.size());
    ExportMesh out;
    auto vertex = [&](const Vec3& x, const Rgb& b) {
        for (int c = 0; c < 3; ++c) {
            out.positions.push_back(static_cast<float>(x[c]));
            out.radiosity.push_back(static_cast<float>(b[c]));
        }
        return static_cast<std::uint32_t>(out.positions.size() / 3 - 1);
    };
    const int p = mesh.degree;
    if (p == 0) {
        for (int e = 0; e < static_cast<int>(mesh.elements.size()); ++e) {
            const Rgb& b =
                result.nodes[static_cast<std::size_t>(mesh.element_nodes(e)[0])]
                    .radiosity;
            for (const Vec3& x : mesh.elements[static_cast<std::size_t>(e)].vertices)
                out.indices.push_back(vertex(x, b));
        }
        return out;
    }
    // Degree 1: the nodes themselves, shared. Degree ≥ 2: per element, the points
    // (i, j)/k of a k-subdivision with the reconstruction B̃ = Σ N_l B_l there.
    const int k = export_subdivision(p);
    if (p == 1)
        for (const NodeResult& n : result.nodes)
            (void)vertex(n.position, n.radiosity);
    std::vector<double> N(static_cast<std::size_t>(nodes_per_element(p)));
    std::vector<std::uint32_t> at(static_cast<std::size_t>((k + 1) * (k + 1)));
    for (int e = 0; e < static_cast<int>(mesh.elements.size()); ++e) {
        const Element& el = mesh.elements[static_cast<std::size_t>(e)];
        const auto nodes = mesh.element_nodes(e);
        // Sub-vertex (i, j): barycentric (i/k, j/k, 1 − (i + j)/k) of the element's
        // vertices 0, 1, 2.
        for (int i = 0; i <= k; ++i)
            for (int j = 0; i + j <= k; ++j) {
                const std::array<double, 3> L{static_cast<double>(i) / k,
                                              static_cast<double>(j) / k,
                                              static_cast<double>(k - i - j) / k};
                std::uint32_t id = 0;
                if (p == 1) {
                    // A corner of the element: its node (the nodes are its vertices).
                    for (std::size_t l = 0; l < 3; ++l)
                        if (L[l] == 1.0)
                            id = static_cast<std::uint32_t>(nodes[l]);
                } else {
                    shape_functions(p, L, N);
                    Rgb b{};
                    for (std::size_t l = 0; l < N.size(); ++l)
                        for (int c = 0; c < 3; ++c)
                            b[c] +=
                                N[l] * result.nodes[static_cast<std::size_t>(nodes[l])]
                                           .radiosity[c];
                    id = vertex(L[0] * el.vertices[0] + L[1] * el.vertices[1] +
                                    L[2] * el.vertices[2],
                                b);
                }
                at[static_cast<std::size_t>(i * (k + 1) + j)] = id;
            }
        auto sub = [&](int i, int j) {
            return at[static_cast<std::size_t>(i * (k + 1) + j)];
        };
        // Counter-clockwise as the element: (1, 0, 0), (0, 1, 0), (0, 0, 1) is.
        for (int i = 0; i < k; ++i)
            for (int j = 0; i + j < k; ++j) {
                out.indices.insert(out.indices.end(),
                                   {sub(i + 1, j), sub(i, j + 1), sub(i, j)});
                if (i + j + 2 <= k)
                    out.indices.insert(out.indices.end(),
                                       {sub(i + 1, j), sub(i + 1, j + 1), sub(i, j + 1)});
            }
    }
    return out;
}

std::string result_to_glb(const Result& result) {
    const ExportMesh m = export_mesh(result);
    const std::size_t n = m.positions.size() / 3;
    std::array<float, 3> lo{}, hi{};
    lo.fill(std::numeric_limits<float>::max());
    hi.fill(std::numeric_limits<float>::lowest());
    for (std::size_t v = 0; v < n; ++v)
        for (int c = 0; c < 3; ++c) {
            lo[c] = std::min(lo[c], m.positions[3 * v + c]);
            hi[c] = std::max(hi[c], m.positions[3 * v + c]);
        }
    // glTF holds colours in [0, 1]: COLOR_0 is the radiosity divided by its largest
    // component (still linear; the scale is in the extras), and the radiosity itself is
    // the application attribute _RADIOSITY.
    float largest = 0.0f;
    for (float b : m.radiosity)
        largest = std::max(largest, b);
    const float scale = largest > 0.0f ? largest : 1.0f;
    std::vector<float> colour(m.radiosity.size());
    for (std::size_t k = 0; k < colour.size(); ++k)
        colour[k] = std::clamp(m.radiosity[k] / scale, 0.0f, 1.0f);
    std::string bin;
    append(bin, m.positions.data(), m.positions.size() * sizeof(float));
    const std::size_t colour_offset = bin.size();
    append(bin, colour.data(), colour.size() * sizeof(float));
    const std::size_t radiosity_offset = bin.size();
    append(bin, m.radiosity.data(), m.radiosity.size() * sizeof(float));
    const std::size_t index_offset = bin.size();
    append(bin, m.indices.data(), m.indices.size() * sizeof(std::uint32_t));
    while (bin.size() % 4 != 0)
        bin.push_back('\0');

    using nlohmann::json;
    const json doc = {
        {"asset",
         {{"version", "2.0"},
          {"generator", "femrad"},
          {"extras",
           {{"scene", result.scene_name},
            {"_RADIOSITY", "the radiosity B at the vertex, linear, in the scene's units"},
            {"COLOR_0", "_RADIOSITY / radiosity_scale: linear, in [0, 1]"},
            {"radiosity_scale", scale},
            {"degree", result.degree}}}}},
        {"scene", 0},
        {"scenes", json::array({{{"nodes", {0}}}})},
        {"nodes", json::array({{{"mesh", 0}, {"name", result.scene_name}}})},
        {"meshes",
         json::array(
             {{{"name", result.scene_name},
               {"primitives",
                json::array({{{"attributes",
                               {{"POSITION", 0}, {"COLOR_0", 1}, {"_RADIOSITY", 2}}},
                              {"indices", 3},
                              {"mode", 4}}})}}})},
        {"buffers", json::array({{{"byteLength", bin.size()}}})},
        {"bufferViews",
         json::array({{{"buffer", 0},
                       {"byteOffset", 0},
                       {"byteLength", colour_offset},
                       {"target", 34962}},
                      {{"buffer", 0},
                       {"byteOffset", colour_offset},
                       {"byteLength", radiosity_offset - colour_offset},
                       {"target", 34962}},
                      {{"buffer", 0},
                       {"byteOffset", radiosity_offset},
                       {"byteLength", index_offset - radiosity_offset},
                       {"target", 34962}},
                      {{"buffer", 0},
                       {"byteOffset", index_offset},
                       {"byteLength", m.indices.size() * sizeof(std::uint32_t)},
                       {"target", 34963}}})},
        {"accessors", json::array({{{"bufferView", 0},
                                    {"componentType", 5126},
                                    {"count", n},
                                    {"type", "VEC3"},
                                    {"min", lo},
                                    {"max", hi}},
                                   {{"bufferView", 1},
                                    {"componentType", 5126},
                                    {"count", n},
                                    {"type", "VEC3"}},
                                   {{"bufferView", 2},
                                    {"componentType", 5126},
                                    {"count", n},
                                    {"type", "VEC3"}},
                                   {{"bufferView", 3},
                                    {"componentType", 5125},
                                    {"count", m.indices.size()},
                                    {"type", "SCALAR"}}})},
    };
    std::string text = doc.dump();
    while (text.size() % 4 != 0)
        text.push_back(' ');

    std::string out;
    const auto total = static_cast<std::uint32_t>(12 + 8 + text.size() + 8 + bin.size());
    append(out, "glTF", 4);
    append_value<std::uint32_t>(out, 2);
    append_value<std::uint32_t>(out, total);
    append_value<std::uint32_t>(out, static_cast<std::uint32_t>(text.size()));
    append(out, "JSON", 4);
    out += text;
    append_value<std::uint32_t>(out, static_cast<std::uint32_t>(bin.size()));
    append(out, "BIN\0", 4);
    out += bin;
    return out;
}

std::string result_to_ply(const Result& result) {
    const ExportMesh m = export_mesh(result);
    const std::size_t n = m.positions.size() / 3;
    std::string out =
        "ply\nformat binary_little_endian 1.0\ncomment femrad: " + result.scene_name +
        "; red green blue are the linear radiosity B at the vertex, in the "
        "scene's units\nelement vertex " +
        std::to_string(n) +
        "\nproperty float x\nproperty float y\nproperty float z\n"
        "property float red\nproperty float green\nproperty float blue\n"
        "element face " +
        std::to_string(m.indices.size() / 3) +
        "\nproperty list uchar uint vertex_indices\nend_header\n";
    for (std::size_t v = 0; v < n; ++v) {
        append(out, &m.positions[3 * v], 3 * sizeof(float));
        append(out, &m.radiosity[3 * v], 3 * sizeof(float));
    }
    for (std::size_t t = 0; t < m.indices.size(); t += 3) {
        append_value<std::uint8_t>(out, 3);
        append(out, &m.indices[t], 3 * sizeof(std::uint32_t));
    }
    return out;
}

}  // namespace femrad::io
