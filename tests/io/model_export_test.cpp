// The exported model read back by a reader written here from the glTF 2.0 and PLY
// specifications (not the writer's code): for every degree, the vertex count, the
// triangles tiling the mesh with its own orientation, and the colours being the nodal
// radiosity (luminance to 1e-6).
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <optional>
#include <string>
#include <type_traits>
#include <vector>

#include <gtest/gtest.h>
#include <glm/geometric.hpp>
#include <nlohmann/json.hpp>

#include "femrad/io/model_export.hpp"
#include "femrad/job.hpp"
#include "femrad/metrics.hpp"
#include "femrad/radiosity.hpp"

namespace femrad::io {
namespace {

using nlohmann::json;

std::uint32_t u32(const std::string& s, std::size_t at) {
    std::uint32_t v = 0;
    std::memcpy(&v, s.data() + at, 4);
    return v;
}

struct Glb {
    json doc;
    std::string bin;
};

Glb read_glb(const std::string& file) {
    Glb g;
    EXPECT_EQ(file.substr(0, 4), "glTF");
    EXPECT_EQ(u32(file, 4), 2u);
    EXPECT_EQ(u32(file, 8), file.size());
    const std::uint32_t json_length = u32(file, 12);
    EXPECT_EQ(file.substr(16, 4), "JSON");
    EXPECT_EQ(json_length % 4, 0u);
    g.doc = json::parse(file.substr(20, json_length));
    const std::size_t bin_at = 20 + json_length;
    const std::uint32_t bin_length = u32(file, bin_at);
    EXPECT_EQ(file.substr(bin_at + 4, 4), std::string("BIN\0", 4));
    g.bin = file.substr(bin_at + 8, bin_length);
    return g;
}

// Accessor `a` as floats or uint32s (the component types used here).
template <typename T>
std::vector<T> accessor(const Glb& g, int a) {
    const json& acc = g.doc["accessors"][a];
    const json& view = g.doc["bufferViews"][acc["bufferView"].get<int>()];
    const int components = acc["type"] == "VEC3" ? 3 : 1;
    const int expected_type = std::is_same_v<T, float> ? 5126 : 5125;
    EXPECT_EQ(acc["componentType"].get<int>(), expected_type);
    const std::size_t count = acc["count"].get<std::size_t>() * components;
    EXPECT_EQ(view["byteLength"].get<std::size_t>(), count * sizeof(T));
    std::vector<T> out(count);
    std::memcpy(out.data(), g.bin.data() + view["byteOffset"].get<std::size_t>(),
                count * sizeof(T));
    return out;
}

Result solved(int degree) {
    JobSpec job;
    job.scene = builtin_scene("fig1");
    job.degree = degree;
    job.target_elements = 60;
    job.form_factors.resolution = 24;
    ProgressSink sink;
    CancelToken cancel;
    return solve(job, sink, cancel);
}

double mesh_area(const Mesh& m) {
    double a = 0.0;
    for (const Element& e : m.elements)
        a += 0.5 * glm::length(glm::cross(e.vertices[1] - e.vertices[0],
                                          e.vertices[2] - e.vertices[0]));
    return a;
}

TEST(ModelExport, GlbReadBackGivesTheMeshAndTheRadiosity) {
    for (int p = 0; p <= 3; ++p) {
        const Result r = solved(p);
        const Glb g = read_glb(result_to_glb(r));
        EXPECT_EQ(g.doc["asset"]["version"], "2.0");
        const json& prim = g.doc["meshes"][0]["primitives"][0];
        EXPECT_EQ(prim["mode"], 4);
        const auto pos = accessor<float>(g, prim["attributes"]["POSITION"].get<int>());
        const auto col = accessor<float>(g, prim["attributes"]["_RADIOSITY"].get<int>());
        const auto shown = accessor<float>(g, prim["attributes"]["COLOR_0"].get<int>());
        const float scale = g.doc["asset"]["extras"]["radiosity_scale"].get<float>();
        ASSERT_EQ(shown.size(), col.size());
        for (std::size_t k = 0; k < col.size(); ++k) {
            EXPECT_GE(shown[k], 0.0f);
            EXPECT_LE(shown[k], 1.0f);
            // Clamped at 0 where B̃ of degree ≥ 2 overshoots below zero.
            EXPECT_NEAR(static_cast<double>(shown[k] * scale),
                        std::max(0.0, static_cast<double>(col[k])),
                        1e-6 * static_cast<double>(scale));
        }
        const auto idx = accessor<std::uint32_t>(g, prim["indices"].get<int>());
        const std::size_t elements = r.mesh.elements.size();
        const std::size_t vertices = pos.size() / 3;
        const auto k = static_cast<std::size_t>(export_subdivision(p));
        EXPECT_EQ(k, p <= 1 ? 1u : 2u * static_cast<std::size_t>(p));
        EXPECT_EQ(vertices, p == 0   ? 3 * elements
                            : p == 1 ? r.nodes.size()
                                     : elements * (k + 1) * (k + 2) / 2)
            << "p=" << p;
        EXPECT_EQ(idx.size(), 3 * elements * k * k) << "p=" << p;
        // Bounds as the specification requires them on POSITION.
        const json& acc = g.doc["accessors"][prim["attributes"]["POSITION"].get<int>()];
        for (std::size_t v = 0; v < vertices; ++v)
            for (int c = 0; c < 3; ++c) {
                EXPECT_GE(pos[3 * v + c], acc["min"][c].get<float>());
                EXPECT_LE(pos[3 * v + c], acc["max"][c].get<float>());
            }
        // The triangles tile the mesh, each facing its surface's way.
        double area = 0.0;
        int backwards = 0;
        for (std::size_t t = 0; t < idx.size(); t += 3) {
            ASSERT_LT(idx[t + 2], vertices);
            auto at = [&](std::size_t k) {
                return Vec3(pos[3 * idx[t + k]], pos[3 * idx[t + k] + 1],
                            pos[3 * idx[t + k] + 2]);
            };
            const Vec3 n = glm::cross(at(1) - at(0), at(2) - at(0));
            area += 0.5 * glm::length(n);
            // The element of the triangle: they are written in element order.
            const std::size_t e = t / (3 * k * k);
            const int surface = r.mesh.elements[e].surface;
            backwards +=
                glm::dot(n, r.mesh.surface_normals[static_cast<std::size_t>(surface)]) <=
                0.0;
        }
        EXPECT_NEAR(area, mesh_area(r.mesh), 1e-5 * mesh_area(r.mesh)) << "p=" << p;
        EXPECT_EQ(backwards, 0) << "p=" << p;
        // Colours: the nodal radiosity where the vertex is a node, else the
        // reconstruction B̃ at the vertex (its barycentric coordinates in its element,
        // from its written position); luminance to 1e-6.
        double worst = 0.0, peak = 0.0;
        for (const NodeResult& node : r.nodes)
            peak = std::max(peak, luminance(node.radiosity));
        for (std::size_t v = 0; v < vertices; ++v) {
            const Rgb got{col[3 * v], col[3 * v + 1], col[3 * v + 2]};
            Rgb want{};
            if (p == 0) {
                const auto node = r.mesh.element_nodes(static_cast<int>(v / 3))[0];
                want = r.nodes[static_cast<std::size_t>(node)].radiosity;
            } else if (p == 1) {
                want = r.nodes[v].radiosity;
            } else {
                const std::size_t e = v / ((k + 1) * (k + 2) / 2);
                const auto& tri = r.mesh.elements[e].vertices;
                const Vec3 x(pos[3 * v], pos[3 * v + 1], pos[3 * v + 2]);
                const Vec3 n = glm::cross(tri[1] - tri[0], tri[2] - tri[0]);
                const double a = glm::dot(n, n);
                const double l0 = glm::dot(glm::cross(tri[1] - x, tri[2] - x), n) / a;
                const double l1 = glm::dot(glm::cross(tri[2] - x, tri[0] - x), n) / a;
                ASSERT_GT(l0, -1e-5);
                ASSERT_GT(l1, -1e-5);
                ASSERT_LT(l0 + l1, 1 + 1e-5);
                want = reconstruct(r.mesh, r.nodes, static_cast<int>(e),
                                   {l0, l1, 1 - l0 - l1});
            }
            // Relative to the value, or to 1e-3 of the brightest node where B̃ is near
            // zero (a float's rounding is relative to the values it is made of).
            const double l = luminance(want);
            worst = std::max(
                worst, std::abs(luminance(got) - l) / std::max(std::abs(l), 1e-3 * peak));
        }
        EXPECT_LT(worst, 1e-6) << "p=" << p;
    }
}

TEST(ModelExport, PlyReadBackGivesTheSameMesh) {
    const Result r = solved(2);
    const std::string ply = result_to_ply(r);
    const std::size_t end = ply.find("end_header\n");
    ASSERT_NE(end, std::string::npos);
    const std::string header = ply.substr(0, end);
    EXPECT_EQ(header.rfind("ply\nformat binary_little_endian 1.0\n", 0), 0u);
    const ExportMesh m = export_mesh(r);
    const std::size_t n = m.positions.size() / 3, faces = m.indices.size() / 3;
    EXPECT_NE(header.find("element vertex " + std::to_string(n) + "\n"),
              std::string::npos);
    EXPECT_NE(header.find("element face " + std::to_string(faces) + "\n"),
              std::string::npos);
    const std::size_t body = end + std::strlen("end_header\n");
    EXPECT_EQ(ply.size() - body, n * 24 + faces * 13);
    for (std::size_t v = 0; v < n; v += 97) {
        float rgb[3];
        std::memcpy(rgb, ply.data() + body + v * 24 + 12, 12);
        for (int c = 0; c < 3; ++c)
            EXPECT_EQ(rgb[c], m.radiosity[3 * v + static_cast<std::size_t>(c)]);
    }
    std::uint8_t count = 0;
    std::uint32_t first[3];
    std::memcpy(&count, ply.data() + body + n * 24, 1);
    std::memcpy(first, ply.data() + body + n * 24 + 1, 12);
    EXPECT_EQ(count, 3);
    EXPECT_EQ(first[0], m.indices[0]);
    EXPECT_EQ(first[2], m.indices[2]);
}

}  // namespace
}  // namespace femrad::io
