// femrad::io — Wavefront OBJ + MTL import through tinyobjloader. Faces stay whole
// polygons (no triangulation on load): the mesher meshes each surface itself.
#include "femrad/io/obj_import.hpp"

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <map>
#include <memory>
#include <numeric>
#include <optional>
#include <sstream>
#include <string_view>
#include <system_error>
#include <utility>

#include <tiny_obj_loader.h>
#include <glm/geometric.hpp>

#include "femrad/error.hpp"
#include "femrad/mesher.hpp"

#include "json_util.hpp"

namespace femrad::io {
namespace {

// Reflectance of a face without a material (no usemtl, or its MTL is missing): a
// mid grey, so an untextured model still shows interreflection.
constexpr double kDefaultReflectance = 0.5;
constexpr double kPi = 3.14159265358979323846;

// ---- The pre-pass -------------------------------------------------------------------
// tinyobjloader reads numbers leniently: a coordinate it cannot parse ("nan", "inf",
// "abc") or that is missing becomes 0, a number is read up to its first stray character,
// and indices go through atoi, so one past the range of int wraps (2^32 + 2 is vertex 2,
// 2^63 is -1, the last vertex). Before it sees the text, every vertex and face statement
// is checked here, exactly as tinyobjloader will split it into lines, statements and
// words, so the numbers it then reads are the numbers written.

bool is_blank(char c) {
    return c == ' ' || c == '\t';
}
bool is_digit(char c) {
    return c >= '0' && c <= '9';
}

// Calls f(number, line) for every line as tinyobjloader 2.0rc10 reads them: "\n", "\r\n"
// and a lone "\r" each end a line, and a line stops at a NUL (it parses C strings).
template <class F>
void for_each_line(std::string_view text, F&& f) {
    std::size_t number = 0;
    std::size_t start = 0;
    while (start < text.size()) {
        std::size_t end = text.find_first_of("\r\n", start);
        if (end == std::string_view::npos)
            end = text.size();
        const std::string_view line = text.substr(start, end - start);
        f(++number, line.substr(0, line.find('\0')));
        start = end;
        if (start < text.size())
            start +=
                text[start] == '\r' && start + 1 < text.size() && text[start + 1] == '\n'
                    ? 2
                    : 1;
    }
}

// The words of s, split at runs of spaces and tabs (tinyobjloader's separators), into
// *out.
void split_words(std::string_view s, std::vector<std::string_view>* out) {
    out->clear();
    std::size_t i = 0;
    for (;;) {
        while (i < s.size() && is_blank(s[i]))
            ++i;
        if (i == s.size())
            return;
        const std::size_t begin = i;
        while (i < s.size() && !is_blank(s[i]))
            ++i;
        out->push_back(s.substr(begin, i - begin));
    }
}

// The keyword of a statement that matters here ('v', 'f', 'o' or 'g'; 0 for any other
// line) and in *rest what follows the keyword and its blank. tinyobjloader needs a space
// or tab after the keyword; a bare "v" or "f" is taken here too, so that a vertex
// without coordinates is refused rather than skipped.
char statement(std::string_view line, std::string_view* rest) {
    std::size_t i = 0;
    while (i < line.size() && is_blank(line[i]))
        ++i;
    if (i == line.size())
        return 0;
    const char keyword = line[i];
    if (keyword != 'v' && keyword != 'f' && keyword != 'o' && keyword != 'g')
        return 0;
    if (i + 1 < line.size() && is_blank(line[i + 1])) {
        *rest = line.substr(i + 2);
        return keyword;
    }
    if (i + 1 == line.size() && (keyword == 'v' || keyword == 'f')) {
        *rest = {};
        return keyword;
    }
    return 0;
}

// A word as it goes into a message: quoted, cut after 40 bytes, and with every byte
// outside printable ASCII written as \xNN, so that the message stays valid UTF-8.
std::string quoted(std::string_view word) {
    constexpr std::size_t kShown = 40;
    std::string s = "\"";
    for (const char c : word.substr(0, kShown)) {
        const auto byte = static_cast<unsigned char>(c);
        if (byte >= 0x20 && byte < 0x7f) {
            s += c;
        } else {
            char hex[5];
            std::snprintf(hex, sizeof hex, "\\x%02x", byte);
            s += hex;
        }
    }
    if (word.size() > kShown)
        s += "...";
    return s + "\"";
}

enum class Number { ok, not_finite, not_a_number, out_of_range };

// Whether a whole word is a decimal number of the form tinyobjloader reads —
// [sign] digits [. [digits]] or [sign] . digits, then optionally e [sign] digits — and
// within the range of a double. A number too small for a double is fine: it reads as 0
// or a subnormal, as it would anywhere.
Number check_number(std::string_view w) {
    std::size_t i = 0;
    if (i < w.size() && (w[i] == '+' || w[i] == '-'))
        ++i;
    const std::size_t int_begin = i;
    while (i < w.size() && is_digit(w[i]))
        ++i;
    const std::size_t int_end = i;
    std::size_t frac_begin = i;
    std::size_t frac_end = i;
    if (i < w.size() && w[i] == '.') {
        frac_begin = ++i;
        while (i < w.size() && is_digit(w[i]))
            ++i;
        frac_end = i;
    }
    bool ok = int_end > int_begin || frac_end > frac_begin;
    constexpr long long kExponentCap = 1'000'000'000'000LL;
    long long exponent = 0;  // saturates at kExponentCap
    if (ok && i < w.size() && (w[i] == 'e' || w[i] == 'E')) {
        ++i;
        bool negative = false;
        if (i < w.size() && (w[i] == '+' || w[i] == '-'))
            negative = w[i++] == '-';
        const std::size_t exp_begin = i;
        for (; i < w.size() && is_digit(w[i]); ++i)
            if (exponent < kExponentCap)
                exponent = 10 * exponent + (w[i] - '0');
        ok = i > exp_begin;
        if (negative)
            exponent = -exponent;
    }
    if (!ok || i != w.size()) {
        std::string body(w.substr(int_begin, 3));
        for (char& c : body)
            c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
        return body == "nan" || body == "inf" ? Number::not_finite : Number::not_a_number;
    }
    // from_chars takes no '+'.
    const std::string_view digits = w[0] == '+' ? w.substr(1) : w;
    double value = 0;
    const auto [end, ec] =
        std::from_chars(digits.data(), digits.data() + digits.size(), value);
    if (ec == std::errc::result_out_of_range) {
        // Overflow and underflow look alike here; the decimal magnitude of the first
        // significant digit tells them apart (the value is >= 1 iff it is positive).
        long long magnitude = 0;
        std::size_t k = int_begin;
        while (k < int_end && w[k] == '0')
            ++k;
        if (k < int_end) {
            magnitude = static_cast<long long>(int_end - k);
        } else {
            k = frac_begin;
            while (k < frac_end && w[k] == '0')
                ++k;
            magnitude = -static_cast<long long>(k - frac_begin);
        }
        return magnitude + exponent > 0 ? Number::out_of_range : Number::ok;
    }
    if (ec != std::errc() || end != digits.data() + digits.size())
        return Number::not_a_number;
    return Number::ok;
}

// A vertex statement (the words after "v"): x y z, optionally followed by w, or by an
// r g b colour (tinyobjloader's extension); every value a finite number. Returns what is
// wrong, or "".
std::string check_vertex(const std::vector<std::string_view>& words) {
    const std::size_t n = words.size();
    for (std::size_t i = 0; i < n; ++i) {
        const Number number = check_number(words[i]);
        if (number == Number::ok)
            continue;
        std::string what;
        if (i < 3)
            what = std::string("coordinate ") + "xyz"[i];
        else if (n == 4)
            what = "w";
        else if (n == 6)
            what = std::string("colour ") + "rgb"[i - 3];
        else
            what = "number " + std::to_string(i + 1);
        what += " " + quoted(words[i]);
        switch (number) {
            case Number::not_finite:
                return what + " is not a finite number";
            case Number::out_of_range:
                return what + " is out of the range of a double";
            default:
                return what + " is not a number";
        }
    }
    if (n != 3 && n != 4 && n != 6)
        return "it has " + std::to_string(n) + (n == 1 ? " number" : " numbers") +
               "; a vertex is x y z, optionally followed by w or by an r g b colour";
    return "";
}

// An integer written as [sign] digits, in full. Its magnitude saturates at kIndexCap,
// which is above any index a file can use.
struct Integer {
    bool negative = false;
    std::uint64_t magnitude = 0;
};
constexpr std::uint64_t kIndexCap = std::uint64_t{1} << 62;

bool parse_integer(std::string_view w, Integer* out) {
    std::size_t i = 0;
    out->negative = false;
    out->magnitude = 0;
    if (i < w.size() && (w[i] == '+' || w[i] == '-'))
        out->negative = w[i++] == '-';
    if (i == w.size())
        return false;
    for (; i < w.size(); ++i) {
        if (!is_digit(w[i]))
            return false;
        if (out->magnitude < kIndexCap)
            out->magnitude = 10 * out->magnitude + static_cast<std::uint64_t>(w[i] - '0');
    }
    return true;
}

// A face statement's vertex references (the words after "f"): v, v/vt, v//vn or
// v/vt/vn, each an integer. A vertex index is 1 to the file's vertex count
// (tinyobjloader resolves an index to a vertex further down the file), or -1 back to
// minus the number of vertices above the face. Texture coordinate and normal indices
// are not used; they must still be integers that tinyobjloader reads as written
// (non-zero, within int). Returns what is wrong, or "".
std::string check_face(const std::vector<std::string_view>& words,
                       std::size_t vertices_above, std::size_t vertex_total) {
    constexpr std::uint64_t kIntMax = 2147483647;
    for (const std::string_view word : words) {
        const std::size_t slash = word.find('/');
        const std::string_view v = word.substr(0, slash);
        std::string_view vt, vn;
        bool shape_ok = true;
        if (slash != std::string_view::npos) {
            const std::string_view rest = word.substr(slash + 1);
            const std::size_t second = rest.find('/');
            vt = rest.substr(0, second);
            if (second != std::string_view::npos)
                vn = rest.substr(second + 1);
            shape_ok = second == std::string_view::npos ? !vt.empty() : !vn.empty();
        }
        Integer index, uv, normal;
        if (!shape_ok || !parse_integer(v, &index) ||
            (!vt.empty() && !parse_integer(vt, &uv)) ||
            (!vn.empty() && !parse_integer(vn, &normal)))
            return quoted(word) +
                   " is not a vertex reference (v, v/vt, v//vn or v/vt/vn with integer "
                   "indices)";
        const std::string written(v);
        if (index.magnitude == 0)
            return "vertex index " + written +
                   " is not valid: indices count from 1, or back from -1";
        if (!index.negative && index.magnitude > vertex_total)
            return "vertex index " + written + " is not in [1, " +
                   std::to_string(vertex_total) + "]";
        if (index.negative && index.magnitude > vertices_above)
            return "relative vertex index " + written +
                   (vertices_above == 0
                        ? " has no vertex above this line to refer to"
                        : " is not in [-" + std::to_string(vertices_above) +
                              ", -1], the vertices above this line");
        if (!vt.empty() && (uv.magnitude == 0 || uv.magnitude > kIntMax))
            return quoted(word) + ": texture coordinate index " + std::string(vt) +
                   " is not valid";
        if (!vn.empty() && (normal.magnitude == 0 || normal.magnitude > kIntMax))
            return quoted(word) + ": normal index " + std::string(vn) + " is not valid";
    }
    return "";
}

// What the pre-pass returns: the 1-based line numbers of the faces tinyobjloader keeps
// (an "f" with at least 3 vertex references) in file order, which is the order of its
// shapes' faces, and the number of vertices.
struct PrePass {
    std::vector<std::size_t> face_lines;
    std::size_t vertex_count = 0;
};

// Checks every vertex and face statement of the text (see above). Errors name the file,
// the line and the object: the "o"/"g" name as tinyobjloader gives it, or "default".
PrePass check_statements(const std::string& path, std::string_view text) {
    PrePass result;
    std::string_view rest;
    for_each_line(text, [&](std::size_t, std::string_view line) {
        if (statement(line, &rest) == 'v')
            ++result.vertex_count;
    });

    std::vector<std::string_view> words;
    std::string object;            // the current shape's name
    std::size_t vertices = 0;      // vertex statements so far
    std::size_t object_faces = 0;  // kept faces so far in the current shape
    for_each_line(text, [&](std::size_t number, std::string_view line) {
        const char keyword = statement(line, &rest);
        if (keyword == 0)
            return;
        if (keyword == 'o') {  // the rest of the line, verbatim
            object = std::string(rest);
            object_faces = 0;
            return;
        }
        if (keyword == 'g') {  // the names, joined by a space
            split_words(rest, &words);
            object.clear();
            for (const std::string_view w : words)
                object += (object.empty() ? "" : " ") + std::string(w);
            object_faces = 0;
            return;
        }
        // Where a problem lies, for the message: only built for one.
        const auto refuse = [&](const std::string& what, const std::string& reason) {
            throw InputError(
                "scene", "",
                path + ":" + std::to_string(number) + ": " + what + " object \"" +
                    (object.empty() ? std::string("default") : object) + "\": " + reason);
        };
        if (keyword == 'v') {
            ++vertices;
            // A "#" starts a comment: tinyobjloader reads no number from it.
            split_words(rest.substr(0, rest.find('#')), &words);
            if (std::string reason = check_vertex(words); !reason.empty())
                refuse("vertex " + std::to_string(vertices) + " in", reason);
            return;
        }
        split_words(rest, &words);  // 'f'
        const bool kept = words.size() >= 3;
        if (std::string reason = check_face(words, vertices, result.vertex_count);
            !reason.empty())
            refuse(kept ? "face " + std::to_string(object_faces) + " of"
                        : "face with fewer than 3 vertices in",
                   reason);
        if (kept) {
            result.face_lines.push_back(number);
            ++object_faces;
        }
    });
    return result;
}

// Where surface i came from, for error messages.
struct FaceOrigin {
    std::size_t line = 0;  // 0 when unknown
    std::string object;
    std::size_t face = 0;  // index within the object
    std::string material;  // "" for the default material
};

std::string describe(const std::string& path, const FaceOrigin& o) {
    std::string s = path;
    if (o.line > 0)
        s += ":" + std::to_string(o.line);
    s += ": face " + std::to_string(o.face) + " of object \"" + o.object + "\"";
    if (!o.material.empty())
        s += " with material \"" + o.material + "\"";
    return s;
}

void add_warnings(const std::string& path, const std::string& text,
                  std::vector<SceneWarning>* warnings) {
    if (!warnings)
        return;
    std::istringstream in(text);
    std::string line;
    while (std::getline(in, line))
        if (!line.empty() && line != ".")
            warnings->push_back({"", path + ": " + line});
}

// The MTL files of a model: on disk relative to the OBJ's folder, or given as texts (an
// upload). A `mtllib` path that does not exist is also looked for by its file name
// beside the OBJ (or among the texts), as other importers do, with a warning.
class MaterialLibrary : public tinyobj::MaterialReader {
  public:
    MaterialLibrary(std::string obj_name, std::string dir,
                    const std::map<std::string, std::string>* texts,
                    std::vector<SceneWarning>* warnings)
        : m_obj(std::move(obj_name)),
          m_dir(std::move(dir)),
          m_texts(texts),
          m_warnings(warnings) {}

    bool operator()(const std::string& id, std::vector<tinyobj::material_t>* materials,
                    std::map<std::string, int>* names, std::string* warn,
                    std::string* err) override {
        const std::string base = std::filesystem::path(id).filename().string();
        for (const std::string& candidate : {id, base}) {
            std::string text;
            if (!find(candidate, &text))
                continue;
            if (candidate != id)
                note(m_obj + ": mtllib \"" + id + "\" does not exist; read \"" +
                     candidate +
                     (m_texts ? "\", its file name, instead"
                              : "\" beside the OBJ instead"));
            std::istringstream in(text);
            tinyobj::LoadMtl(names, materials, &in, warn, err);
            return true;
        }
        note(m_obj + ": mtllib \"" + id + "\" was not found" +
             (m_texts ? " among the uploaded MTL files" : " beside the OBJ") +
             "; its faces get the default material");
        return false;
    }

  private:
    bool find(const std::string& name, std::string* text) const {
        if (m_texts) {
            const auto it = m_texts->find(name);
            if (it == m_texts->end())
                return false;
            *text = it->second;
            return true;
        }
        const std::filesystem::path path = std::filesystem::path(m_dir) / name;
        std::error_code ec;
        if (!std::filesystem::is_regular_file(path, ec))
            return false;
        *text = detail::read_text_file(path.string(), "scene");
        return true;
    }
    void note(std::string message) const {
        if (m_warnings)
            m_warnings->push_back({"", std::move(message)});
    }

    std::string m_obj, m_dir;
    const std::map<std::string, std::string>* m_texts;
    std::vector<SceneWarning>* m_warnings;
};

// What a material gives a surface under the options, and the warnings it is worth (once
// per material, at its first surface).
struct MaterialUse {
    Rgb reflectance{}, emission{};
    std::vector<std::string> notes;
};

MaterialUse use_material(const tinyobj::material_t& m, const ObjImportOptions& options) {
    MaterialUse u;
    // E = π L for a Lambertian emitter of radiance L [TM93, EQ 2 with B = πL].
    const double emission_scale =
        options.emission == ObjImportOptions::Emission::kRadiance ? kPi : 1.0;
    bool clamped = false;
    double ambient_max = 0.0, emission_max = 0.0;
    for (int c = 0; c < 3; ++c) {
        double rho = static_cast<double>(m.diffuse[c]);
        if (rho > kMaxImportedReflectance) {
            rho = kMaxImportedReflectance;
            clamped = true;
        }
        u.reflectance[c] = rho;
        u.emission[c] = emission_scale * static_cast<double>(m.emission[c]);
        ambient_max = std::max(ambient_max, static_cast<double>(m.ambient[c]));
        emission_max = std::max(emission_max, static_cast<double>(m.emission[c]));
    }
    if (clamped) {
        std::ostringstream os;
        os << "material \"" << m.name << "\": Kd " << m.diffuse[0] << " " << m.diffuse[1]
           << " " << m.diffuse[2]
           << " has a component of 1 or more, which reflects all the light of that "
              "colour (no surface does, and a closed scene's system would have no "
              "solution); clamped to "
           << kMaxImportedReflectance;
        u.notes.push_back(os.str());
    }
    // Ka is ambient reflectance in MTL, not emission; above 1 it cannot be a reflectance,
    // so it was meant as a light.
    if (emission_max == 0.0 && ambient_max > 1.0) {
        std::ostringstream os;
        os << "material \"" << m.name << "\": Ka " << m.ambient[0] << " " << m.ambient[1]
           << " " << m.ambient[2] << " and no Ke: ";
        if (options.ambient_as_emission) {
            for (int c = 0; c < 3; ++c)
                u.emission[c] = emission_scale * static_cast<double>(m.ambient[c]);
            os << "Ka is taken as its emission (import.ambient_as_emission)";
        } else {
            os << "MTL's Ka is ambient reflectance, so the surface does not emit; set "
                  "import.ambient_as_emission to take Ka as its emission";
        }
        u.notes.push_back(os.str());
    }
    return u;
}

// A surface's corners as the file's vertex indices, and its material (−1: none).
struct Piece {
    std::vector<int> ids;
    int material = -1;
};

// Whether two surfaces lie in one plane, facing the same way: normals within 1e-9 and
// every vertex of b within 1e-6 of the larger diameter of a's plane (validation accepts
// 1e-5, so the merged polygon is still planar).
bool coplanar(const PolygonFrame& a, const PolygonFrame& b, const Surface& sb) {
    if (glm::dot(a.normal, b.normal) < 1.0 - 1e-9)
        return false;
    const double tol = 1e-6 * std::max(a.diameter, b.diameter);
    for (const Vec3& x : sb.vertices)
        if (std::abs(glm::dot(x - a.centroid, a.normal)) > tol)
            return false;
    return true;
}

// The boundary of faces that tile a region: the directed edges no other face of the
// group runs the other way, chained into loops. Returns the one loop's vertex indices
// (counter-clockwise, as the faces are), or nothing when the boundary is not a single
// simple loop (a hole, or faces meeting at a vertex only).
std::optional<std::vector<int>> single_boundary(const std::vector<const Piece*>& group) {
    std::map<std::pair<int, int>, int> directed;  // (a, b) → how many times a → b
    for (const Piece* p : group)
        for (std::size_t k = 0; k < p->ids.size(); ++k)
            ++directed[{p->ids[k], p->ids[(k + 1) % p->ids.size()]}];
    std::map<int, int> next;
    std::size_t boundary = 0;
    for (const auto& [edge, count] : directed) {
        const auto back = directed.find({edge.second, edge.first});
        const int reverse = back == directed.end() ? 0 : back->second;
        if (count == reverse)
            continue;  // interior
        if (count != 1 || reverse != 0 || next.count(edge.first))
            return std::nullopt;
        next[edge.first] = edge.second;
        ++boundary;
    }
    if (next.empty())
        return std::nullopt;
    std::vector<int> loop{next.begin()->first};
    while (loop.size() <= boundary) {
        const auto it = next.find(loop.back());
        if (it == next.end())
            return std::nullopt;
        if (it->second == loop.front())
            break;
        loop.push_back(it->second);
    }
    if (loop.size() != boundary)
        return std::nullopt;
    return loop;
}

// Adjacent coplanar faces with the same material (and so the same reflectance and
// emission) become one surface: faces sharing an edge (the same two vertex indices,
// run in opposite directions) are grouped, and a group whose boundary is one simple
// loop becomes the polygon of that loop, without the vertices that lie on a straight
// side. A group with a hole, or whose polygon would not validate, stays as its faces.
// The merged surface takes the name, origin and place of its first face, named
// "<first>+<n−1>". Returns every old surface's new index.
std::vector<std::size_t> merge_coplanar(Scene& scene, std::vector<FaceOrigin>& origins,
                                        const std::vector<Piece>& pieces) {
    const std::size_t n = scene.surfaces.size();
    std::vector<PolygonFrame> frames(n);
    for (std::size_t i = 0; i < n; ++i)
        frames[i] = polygon_frame(scene.surfaces[i].vertices);
    std::vector<std::size_t> parent(n);
    std::iota(parent.begin(), parent.end(), std::size_t{0});
    const auto find = [&](std::size_t i) {
        while (parent[i] != i)
            i = parent[i] = parent[parent[i]];
        return i;
    };
    std::map<std::pair<int, int>, std::vector<std::size_t>> users;
    for (std::size_t i = 0; i < n; ++i) {
        const std::vector<int>& ids = pieces[i].ids;
        for (std::size_t k = 0; k < ids.size(); ++k)
            users[std::minmax(ids[k], ids[(k + 1) % ids.size()])].push_back(i);
    }
    for (const auto& [edge, faces] : users) {
        if (faces.size() != 2)
            continue;  // a boundary, or an edge of three faces or more: left alone
        const std::size_t a = faces[0], b = faces[1];
        const Surface& sa = scene.surfaces[a];
        const Surface& sb = scene.surfaces[b];
        if (pieces[a].material == pieces[b].material &&
            sa.reflectance == sb.reflectance && sa.emission == sb.emission &&
            coplanar(frames[a], frames[b], sb))
            parent[find(a)] = find(b);
    }
    std::map<std::size_t, std::vector<std::size_t>> groups;  // root → members, in order
    for (std::size_t i = 0; i < n; ++i)
        groups[find(i)].push_back(i);

    std::vector<std::size_t> leader(n);  // the surface each one ends up in
    std::iota(leader.begin(), leader.end(), std::size_t{0});
    std::vector<Surface> merged(scene.surfaces);
    std::vector<bool> dropped(n, false);
    for (const auto& [root, members] : groups) {
        if (members.size() < 2)
            continue;
        std::vector<const Piece*> group;
        double area = 0.0;
        std::map<int, Vec3> position;
        for (std::size_t i : members) {
            group.push_back(&pieces[i]);
            area += frames[i].area;
            for (std::size_t k = 0; k < pieces[i].ids.size(); ++k)
                position[pieces[i].ids[k]] = scene.surfaces[i].vertices[k];
        }
        const std::optional<std::vector<int>> loop = single_boundary(group);
        if (!loop)
            continue;
        std::vector<Vec3> polygon;
        for (int id : *loop)
            polygon.push_back(position.at(id));
        // Vertices on a straight side add nothing (faces of a grid leave many).
        for (bool removed = true; removed && polygon.size() > 3;) {
            removed = false;
            for (std::size_t k = 0; k < polygon.size() && polygon.size() > 3; ++k) {
                const Vec3& prev = polygon[(k + polygon.size() - 1) % polygon.size()];
                const Vec3& next = polygon[(k + 1) % polygon.size()];
                const Vec3 d1 = polygon[k] - prev, d2 = next - polygon[k];
                if (glm::length(glm::cross(d1, d2)) <=
                        1e-12 * glm::length(d1) * glm::length(d2) &&
                    glm::dot(d1, d2) > 0.0) {
                    polygon.erase(polygon.begin() + static_cast<std::ptrdiff_t>(k));
                    removed = true;
                }
            }
        }
        Surface s = scene.surfaces[members.front()];
        s.name += "+" + std::to_string(members.size() - 1);
        s.vertices = std::move(polygon);
        // The faces must tile the polygon, and the polygon must be one validation
        // accepts; otherwise the faces stay.
        const PolygonFrame whole = polygon_frame(s.vertices);
        if (!(std::abs(whole.area - area) <= 1e-9 * area))
            continue;
        try {
            Scene alone;
            alone.surfaces.push_back(s);
            (void)validate(alone);
        } catch (const InputError&) {
            continue;
        }
        merged[members.front()] = std::move(s);
        for (std::size_t i : members) {
            leader[i] = members.front();
            dropped[i] = i != members.front();
        }
    }
    std::vector<std::size_t> index(n);
    Scene out;
    out.name = scene.name;
    out.camera = scene.camera;
    std::vector<FaceOrigin> kept;
    for (std::size_t i = 0; i < n; ++i) {
        if (dropped[i])
            continue;
        index[i] = out.surfaces.size();
        out.surfaces.push_back(std::move(merged[i]));
        kept.push_back(origins[i]);
    }
    for (std::size_t i = 0; i < n; ++i)
        index[i] = index[leader[i]];
    scene = std::move(out);
    origins = std::move(kept);
    return index;
}

Scene import(const std::string& path, const std::string& text, const std::string& mtl_dir,
             const std::map<std::string, std::string>* mtl_texts,
             const ObjImportOptions& options, std::vector<SceneWarning>* warnings) {
    if (!(options.planarity >= 0.0 && std::isfinite(options.planarity)))
        throw InputError("scene", "", "import.planarity must be a finite number ≥ 0");
    if (!(options.unit > 0.0 && std::isfinite(options.unit)))
        throw InputError("scene", "", "import.unit must be a positive finite number");
    PrePass checked = check_statements(path, text);

    tinyobj::attrib_t attrib;
    std::vector<tinyobj::shape_t> shapes;
    std::vector<tinyobj::material_t> materials;
    std::string warn, err;
    std::istringstream in(text);
    MaterialLibrary mtl_reader(path, mtl_dir, mtl_texts, warnings);
    const bool ok = tinyobj::LoadObj(&attrib, &shapes, &materials, &warn, &err, &in,
                                     &mtl_reader, /*triangulate=*/false,
                                     /*default_vcols_fallback=*/false);
    if (!ok || !err.empty()) {
        while (!err.empty() && (err.back() == '\n' || err.back() == '.'))
            err.pop_back();
        throw InputError("scene", "",
                         path + ": " + (err.empty() ? "not a readable OBJ file" : err));
    }
    add_warnings(path, warn, warnings);

    // Line numbers are only trusted when every face statement is accounted for.
    std::vector<std::size_t> lines = std::move(checked.face_lines);
    std::size_t face_count = 0;
    for (const tinyobj::shape_t& shape : shapes)
        face_count += shape.mesh.num_face_vertices.size();
    if (lines.size() != face_count)
        lines.clear();
    const std::size_t vertex_count = attrib.vertices.size() / 3;
    FEMRAD_CHECK_EQ(vertex_count, checked.vertex_count);
    Scene scene;
    scene.name = std::filesystem::path(path).stem().string();
    std::vector<FaceOrigin> origins;
    std::vector<MaterialUse> uses(materials.size());
    for (std::size_t m = 0; m < materials.size(); ++m)
        uses[m] = use_material(materials[m], options);
    std::vector<bool> noted(materials.size(), false);
    std::vector<Piece> pieces;  // parallel to scene.surfaces
    // Warnings about a surface, placed once the surfaces are final (merging renumbers).
    std::vector<std::pair<std::size_t, std::string>> notes;
    const ValidationTolerances engine_tolerance;
    for (const tinyobj::shape_t& shape : shapes) {
        const tinyobj::mesh_t& mesh = shape.mesh;
        const std::string object = shape.name.empty() ? "default" : shape.name;
        std::size_t first = 0;  // into mesh.indices
        for (std::size_t f = 0; f < mesh.num_face_vertices.size(); ++f) {
            const std::size_t global = origins.size();
            FaceOrigin origin;
            origin.line = global < lines.size() ? lines[global] : 0;
            origin.object = object;
            origin.face = f;
            const int material_id = mesh.material_ids[f];
            const bool has_material =
                material_id >= 0 &&
                static_cast<std::size_t>(material_id) < materials.size();
            const auto m = static_cast<std::size_t>(std::max(material_id, 0));
            if (has_material)
                origin.material = materials[m].name;

            Surface s;
            s.name = object + "/" + (has_material ? materials[m].name : "default") + "/" +
                     std::to_string(f);
            Piece piece_of_face;
            piece_of_face.material = has_material ? material_id : -1;
            const std::size_t n = mesh.num_face_vertices[f];
            for (std::size_t k = first; k < first + n; ++k) {
                const int vi = mesh.indices[k].vertex_index;
                if (vi < 0 || static_cast<std::size_t>(vi) >= vertex_count)
                    throw InputError("scene", "",
                                     describe(path, origin) + ": vertex index " +
                                         std::to_string(vi + 1) + " is not in [1, " +
                                         std::to_string(vertex_count) + "]");
                const auto v = static_cast<std::size_t>(vi);
                piece_of_face.ids.push_back(vi);
                s.vertices.push_back(
                    options.unit * Vec3(static_cast<double>(attrib.vertices[3 * v]),
                                        static_cast<double>(attrib.vertices[3 * v + 1]),
                                        static_cast<double>(attrib.vertices[3 * v + 2])));
            }
            first += n;
            if (has_material) {
                s.reflectance = uses[m].reflectance;
                s.emission = uses[m].emission;
                if (!noted[m])
                    for (const std::string& note : uses[m].notes)
                        notes.emplace_back(scene.surfaces.size(), path + ": " + note);
                noted[m] = true;
            } else {
                s.reflectance = {kDefaultReflectance, kDefaultReflectance,
                                 kDefaultReflectance};
            }

            // A face off its plane: flattened within the tolerance, else split into
            // triangles (each planar), unless the options refuse it (validate then
            // names the vertex).
            const PolygonFrame frame = polygon_frame(s.vertices);
            const double off = frame.max_plane_distance;
            const bool beyond_engine = off > engine_tolerance.planarity * frame.diameter;
            if (beyond_engine && !options.refuse_non_planar && frame.area > 0.0) {
                if (off <= options.planarity * frame.diameter) {
                    for (Vec3& x : s.vertices)
                        x -= glm::dot(x - frame.centroid, frame.normal) * frame.normal;
                } else {
                    const auto triangles = triangulate_polygon(s.vertices, frame.normal);
                    std::ostringstream os;
                    os.precision(6);
                    os << describe(path, origin) << ": a vertex lies " << off
                       << " off the face's plane, above the tolerance of "
                       << options.planarity << " x its diameter " << frame.diameter
                       << " (import.planarity); split into " << triangles.size()
                       << " triangles";
                    notes.emplace_back(scene.surfaces.size(), os.str());
                    for (std::size_t t = 0; t < triangles.size(); ++t) {
                        Surface piece = s;
                        piece.name = s.name + "." + std::to_string(t);
                        piece.vertices = {
                            s.vertices[static_cast<std::size_t>(triangles[t][0])],
                            s.vertices[static_cast<std::size_t>(triangles[t][1])],
                            s.vertices[static_cast<std::size_t>(triangles[t][2])]};
                        scene.surfaces.push_back(std::move(piece));
                        origins.push_back(origin);
                        Piece p;
                        p.material = piece_of_face.material;
                        for (int k : triangles[t])
                            p.ids.push_back(
                                piece_of_face.ids[static_cast<std::size_t>(k)]);
                        pieces.push_back(std::move(p));
                    }
                    continue;
                }
            }
            scene.surfaces.push_back(std::move(s));
            origins.push_back(std::move(origin));
            pieces.push_back(std::move(piece_of_face));
        }
        // tinyobjloader 2.0rc10 stores a face's vertex count in an unsigned char.
        if (first != mesh.indices.size())
            throw InputError("scene", "",
                             path + ": object \"" + object +
                                 "\" has a face with more than 255 vertices");
    }
    if (scene.surfaces.empty())
        throw InputError("scene", "", path + ": the file has no polygonal faces");
    std::vector<std::size_t> renumbered(scene.surfaces.size());
    std::iota(renumbered.begin(), renumbered.end(), std::size_t{0});
    if (options.merge_coplanar)
        renumbered = merge_coplanar(scene, origins, pieces);
    if (warnings && options.unit != 1.0) {
        std::ostringstream os;
        os.precision(6);
        os << path << ": coordinates multiplied by " << options.unit
           << " (import.unit); the scene's bounding-box diagonal is "
           << scene_diagonal(scene);
        warnings->push_back({"", os.str()});
    }
    if (warnings)
        for (const auto& [surface, message] : notes)
            warnings->push_back(
                {"/surfaces/" + std::to_string(renumbered[surface]), message});

    // Validate, naming the face (and for a colour, its material) a problem lies in.
    try {
        std::vector<SceneWarning> found = validate(scene);
        if (warnings)
            warnings->insert(warnings->end(), found.begin(), found.end());
    } catch (const InputError& e) {
        const std::string& p = e.pointer();
        const std::string prefix = "/surfaces/";
        if (p.rfind(prefix, 0) != 0)
            throw;
        const std::size_t i = std::stoul(p.substr(prefix.size()));
        std::string where = describe(path, origins.at(i));
        if (p.find("/reflectance/") != std::string::npos)
            where += " (MTL Kd)";
        else if (p.find("/emission/") != std::string::npos)
            where += " (MTL Ke)";
        throw InputError("scene", p, where + ": " + e.reason());
    }
    return scene;
}

}  // namespace

Scene import_obj(const std::string& path, const ObjImportOptions& options,
                 std::vector<SceneWarning>* warnings) {
    const std::string text = detail::read_text_file(path, "scene");
    std::string dir = std::filesystem::path(path).parent_path().string();
    if (dir.empty())
        dir = ".";
    return import(path, text, dir, nullptr, options, warnings);
}

Scene import_obj_text(const std::string& name, const std::string& text,
                      const std::map<std::string, std::string>& mtl,
                      const ObjImportOptions& options,
                      std::vector<SceneWarning>* warnings) {
    return import(name, text, "", &mtl, options, warnings);
}

}  // namespace femrad::io
