// Job JSON reading and writing, result JSON, and the schema/examples/job-*.json
// documents. The written documents are also checked against schema/job.schema.json and
// schema/result.schema.json by a small validator for the keywords those schemas use.
#include "femrad/io/job_json.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>
#include <limits>
#include <map>
#include <memory>
#include <set>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "femrad/discontinuity.hpp"
#include "femrad/error.hpp"
#include "femrad/io/mesh_json.hpp"
#include "femrad/io/scene_json.hpp"
#include "femrad/mesher.hpp"
#include "femrad/montecarlo.hpp"
#include "femrad/names.hpp"

namespace femrad::io {
namespace {

using nlohmann::json;
namespace fs = std::filesystem;

const std::string kSchema = FEMRAD_SCHEMA_DIR;

json load_json(const fs::path& path) {
    std::ifstream in(path);
    EXPECT_TRUE(in.good()) << "cannot read " << path;
    return json::parse(in);
}

// A valid two-surface scene document; tests break one field of it at a time.
json lit_floor() {
    return json::parse(R"({
      "name": "lit floor",
      "surfaces": [
        {"name": "floor", "vertices": [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]],
         "reflectance": [0.5, 0.5, 0.5]},
        {"name": "lamp", "vertices": [[0, 0, 1], [0, 1, 1], [1, 1, 1], [1, 0, 1]],
         "emission": [1, 1, 1]}
      ]
    })");
}

json minimal_job() {
    return {{"scene", lit_floor()}};
}

// A job that sets every field to a value other than its default.
json full_job() {
    return {
        {"scene", lit_floor()},
        {"mesh", {{"type", "uniform"}, {"max_edge", 0.25}}},
        {"basis", {{"degree", 3}}},
        {"method", "galerkin"},
        {"hemicube", {{"resolution", 314}, {"rotation", "none"}, {"cells", "midpoint"}}},
        {"form_factors", "analytic"},
        {"precision", 7},
        {"solver", {{"kind", "bicgstab"}, {"tolerance", 1e-9}, {"max_iterations", 250}}},
        {"threads", 3},
        {"seed", 123456789}};
}

// Runs `f` and expects InputError("job", pointer, …) whose reason contains
// `reason_part`.
template <typename F>
void expect_error(F&& f, const std::string& pointer, const std::string& reason_part) {
    try {
        f();
        ADD_FAILURE() << "accepted; expected an error at \"" << pointer << "\"";
    } catch (const InputError& e) {
        EXPECT_EQ(e.context(), "job");
        EXPECT_EQ(io::job_pointer(e), pointer) << "reason: " << e.reason();
        EXPECT_NE(e.reason().find(reason_part), std::string::npos)
            << "reason: \"" << e.reason() << "\"\nexpected to contain: \"" << reason_part
            << "\"";
    }
}

// `j` with the value at `pointer` replaced by `value`.
json with(json j, const std::string& pointer, const json& value) {
    j[json::json_pointer(pointer)] = value;
    return j;
}

void expect_rejected(const json& j, const std::string& pointer,
                     const std::string& reason_part) {
    SCOPED_TRACE(j.dump());
    expect_error([&] { job_from_json(j); }, pointer, reason_part);
}

// ---- A validator for the JSON Schema 2020-12 keywords our schemas use -------------

class MiniValidator {
  public:
    explicit MiniValidator(const std::string& file) : m_root(load(file)) {}

    std::vector<std::string> errors(const json& doc) {
        std::vector<std::string> out;
        check(m_root, m_root, doc, "", out);
        return out;
    }

  private:
    const json& load(const std::string& file) {
        auto it = m_files.find(file);
        if (it == m_files.end())
            it = m_files.emplace(file, load_json(kSchema + "/" + file)).first;
        return it->second;
    }

    bool valid(const json& root, const json& s, const json& v) {
        std::vector<std::string> e;
        check(root, s, v, "", e);
        return e.empty();
    }

    static bool has_type(const json& v, const std::string& t) {
        if (t == "integer")
            return v.is_number_integer() ||
                   (v.is_number_float() &&
                    std::floor(v.get<double>()) == v.get<double>());
        if (t == "number")
            return v.is_number();
        if (t == "string")
            return v.is_string();
        if (t == "boolean")
            return v.is_boolean();
        if (t == "null")
            return v.is_null();
        if (t == "array")
            return v.is_array();
        if (t == "object")
            return v.is_object();
        ADD_FAILURE() << "validator: unknown type " << t;
        return false;
    }

    void check(const json& root, const json& s, const json& v, const std::string& at,
               std::vector<std::string>& out) {
        static const std::set<std::string> known = {"$schema",
                                                    "title",
                                                    "description",
                                                    "default",
                                                    "$defs",
                                                    "$ref",
                                                    "type",
                                                    "enum",
                                                    "const",
                                                    "properties",
                                                    "required",
                                                    "additionalProperties",
                                                    "items",
                                                    "minItems",
                                                    "maxItems",
                                                    "minimum",
                                                    "maximum",
                                                    "exclusiveMinimum",
                                                    "exclusiveMaximum",
                                                    "multipleOf",
                                                    "anyOf",
                                                    "not",
                                                    "if",
                                                    "then"};
        for (const auto& [key, value] : s.items())
            if (!known.count(key))
                ADD_FAILURE() << "validator: unsupported keyword " << key;
        const auto bad = [&](const std::string& why) { out.push_back(at + ": " + why); };
        if (s.contains("$ref")) {
            const std::string ref = s["$ref"];
            if (ref.rfind("#", 0) == 0) {
                check(root, root[json::json_pointer(ref.substr(1))], v, at, out);
            } else {
                const json& other = load(ref);
                check(other, other, v, at, out);
            }
        }
        if (s.contains("type")) {
            const json t = s["type"].is_array() ? s["type"] : json::array({s["type"]});
            if (std::none_of(t.begin(), t.end(), [&](const json& x) {
                    return has_type(v, x.get<std::string>());
                })) {
                bad("type " + std::string(v.type_name()) + " is not " + t.dump());
                return;
            }
        }
        if (s.contains("enum") &&
            std::find(s["enum"].begin(), s["enum"].end(), v) == s["enum"].end())
            bad(v.dump() + " not in enum");
        if (s.contains("const") && s["const"] != v)
            bad(v.dump() + " is not " + s["const"].dump());
        if (v.is_number()) {
            const double x = v.get<double>();
            if (s.contains("minimum") && x < s["minimum"].get<double>())
                bad("below minimum");
            if (s.contains("maximum") && x > s["maximum"].get<double>())
                bad("above maximum");
            if (s.contains("exclusiveMinimum") &&
                x <= s["exclusiveMinimum"].get<double>())
                bad("not above exclusiveMinimum");
            if (s.contains("exclusiveMaximum") &&
                x >= s["exclusiveMaximum"].get<double>())
                bad("not below exclusiveMaximum");
            if (s.contains("multipleOf") &&
                std::fmod(x, s["multipleOf"].get<double>()) != 0.0)
                bad("not a multiple");
        }
        if (v.is_array()) {
            if (s.contains("minItems") && v.size() < s["minItems"].get<std::size_t>())
                bad("too few items");
            if (s.contains("maxItems") && v.size() > s["maxItems"].get<std::size_t>())
                bad("too many items");
            if (s.contains("items"))
                for (std::size_t i = 0; i < v.size(); ++i)
                    check(root, s["items"], v[i], at + "/" + std::to_string(i), out);
        }
        if (v.is_object()) {
            if (s.contains("required"))
                for (const json& k : s["required"])
                    if (!v.contains(k.get<std::string>()))
                        bad("missing " + k.dump());
            for (const auto& [key, value] : v.items()) {
                if (s.contains("properties") && s["properties"].contains(key))
                    check(root, s["properties"][key], value, at + "/" + key, out);
                else if (s.contains("additionalProperties") &&
                         s["additionalProperties"] == false)
                    bad("unexpected " + key);
            }
        }
        if (s.contains("anyOf") &&
            std::none_of(s["anyOf"].begin(), s["anyOf"].end(),
                         [&](const json& sub) { return valid(root, sub, v); }))
            bad("matches none of anyOf");
        if (s.contains("not") && valid(root, s["not"], v))
            bad("matches \"not\"");
        if (s.contains("if") && valid(root, s["if"], v) && s.contains("then"))
            check(root, s["then"], v, at, out);
    }

    std::map<std::string, json> m_files;  // before m_root: load() fills it
    const json& m_root;
};

std::string joined(const std::vector<std::string>& lines) {
    std::string s;
    for (const std::string& l : lines)
        s += l + "\n";
    return s;
}

// ---- Reading ----------------------------------------------------------------------

TEST(JobJson, Defaults) {
    const JobSpec job = job_from_json(minimal_job());
    const JobSpec d;
    EXPECT_EQ(job.scene.name, "lit floor");
    EXPECT_EQ(job.scene.surfaces.size(), 2u);
    EXPECT_EQ(job.mesh_type, MeshType::kUniform);
    EXPECT_EQ(job.max_edge, 0.0) << "neither mesh size given: the mesher's default";
    EXPECT_EQ(job.target_elements, 0);
    EXPECT_EQ(job.degree, 1);
    EXPECT_EQ(job.method, Method::kCollocation);
    EXPECT_EQ(job.form_factors.kernel, FormFactorKernel::kHemicube);
    EXPECT_EQ(job.form_factors.resolution, 100);
    EXPECT_EQ(job.form_factors.rotation, HemicubeRotation::kRandom);
    EXPECT_EQ(job.form_factors.cells, CellFormFactors::kExact);
    EXPECT_EQ(job.form_factors.threads, 0);
    EXPECT_EQ(job.form_factors.seed, 1u);
    EXPECT_EQ(job.precision, 0);
    EXPECT_EQ(job.solver.kind, SolverKind::kAuto);
    EXPECT_EQ(job.solver.tolerance, 1e-6);
    EXPECT_EQ(job.solver.max_iterations, 10000);
    EXPECT_EQ(job.seed, 1u);
    // The engine's own defaults agree with the documented ones.
    EXPECT_EQ(d.degree, job.degree);
    EXPECT_EQ(d.form_factors.resolution, job.form_factors.resolution);
    EXPECT_EQ(d.solver.tolerance, job.solver.tolerance);
    EXPECT_EQ(d.solver.max_iterations, job.solver.max_iterations);
    EXPECT_EQ(d.seed, job.seed);

    // Empty blocks are the same as absent ones.
    json j = minimal_job();
    for (const char* block : {"mesh", "basis", "hemicube", "solver"})
        j[block] = json::object();
    const JobSpec e = job_from_json(j);
    EXPECT_EQ(e.degree, 1);
    EXPECT_EQ(e.form_factors.resolution, 100);
    EXPECT_EQ(e.solver.max_iterations, 10000);
}

TEST(JobJson, ReadsEveryField) {
    const JobSpec job = job_from_json(full_job());
    EXPECT_EQ(job.scene.name, "lit floor");
    EXPECT_EQ(job.max_edge, 0.25);
    EXPECT_EQ(job.target_elements, 0);
    EXPECT_EQ(job.degree, 3);
    EXPECT_EQ(job.method, Method::kGalerkin);
    EXPECT_EQ(job.form_factors.resolution, 314);
    EXPECT_EQ(job.form_factors.rotation, HemicubeRotation::kNone);
    EXPECT_EQ(job.form_factors.cells, CellFormFactors::kMidpoint);
    EXPECT_EQ(job.form_factors.kernel, FormFactorKernel::kAnalytic);
    EXPECT_EQ(job.precision, 7);
    EXPECT_EQ(job.solver.kind, SolverKind::kBiCGStab);
    EXPECT_EQ(job.solver.tolerance, 1e-9);
    EXPECT_EQ(job.solver.max_iterations, 250);
    EXPECT_EQ(job.form_factors.threads, 3);
    EXPECT_EQ(job.seed, 123456789u);
    EXPECT_EQ(job.form_factors.seed, 123456789u) << "one seed drives the rotations";

    const JobSpec t = job_from_json(with(minimal_job(), "/mesh/target_elements", 5000));
    EXPECT_EQ(t.target_elements, 5000);
    EXPECT_EQ(t.max_edge, 0.0);

    const std::map<std::string, SolverKind> kinds = {
        {"auto", SolverKind::kAuto},
        {"gauss-seidel", SolverKind::kGaussSeidel},
        {"mass-iteration", SolverKind::kMassIteration},
        {"bicgstab", SolverKind::kBiCGStab}};
    for (const auto& [name, kind] : kinds)
        EXPECT_EQ(job_from_json(with(minimal_job(), "/solver/kind", name)).solver.kind,
                  kind)
            << name;
    EXPECT_EQ(job_from_json(with(minimal_job(), "/form_factors", "hemicube"))
                  .form_factors.kernel,
              FormFactorKernel::kHemicube);
}

TEST(JobJson, AcceptsIntegralFloatsAndRangeEnds) {
    json j = minimal_job();
    j["basis"]["degree"] = 2.0;
    j["seed"] = 9007199254740991.0;  // 2^53 − 1
    j["hemicube"]["resolution"] = 2048;
    j["solver"]["max_iterations"] = 10000000;
    j["threads"] = 1024;
    const JobSpec job = job_from_json(j);
    EXPECT_EQ(job.degree, 2);
    EXPECT_EQ(job.seed, 9007199254740991u);
    EXPECT_EQ(job.form_factors.resolution, 2048);
    EXPECT_EQ(job.solver.max_iterations, 10000000);
    EXPECT_EQ(job.form_factors.threads, 1024);

    j = minimal_job();
    j["seed"] = 0;
    j["hemicube"]["resolution"] = 2;
    j["basis"]["degree"] = 0;
    j["solver"]["tolerance"] = 0.999;
    EXPECT_EQ(job_from_json(j).seed, 0u);
}

TEST(JobJson, RejectsOutOfRangeValues) {
    const json base = minimal_job();
    expect_rejected(with(base, "/basis/degree", 4), "/basis/degree",
                    "4 is not in [0, 3]");
    expect_rejected(with(base, "/basis/degree", -1), "/basis/degree",
                    "-1 is not in [0, 3]");
    expect_rejected(with(base, "/hemicube/resolution", 101), "/hemicube/resolution",
                    "101 is not an even number in [2, 2048]");
    expect_rejected(with(base, "/hemicube/resolution", 0), "/hemicube/resolution",
                    "0 is not an even number in [2, 2048]");
    expect_rejected(with(base, "/hemicube/resolution", 2050), "/hemicube/resolution",
                    "2050 is not an even number in [2, 2048]");
    expect_rejected(with(base, "/hemicube/rotation", "spin"), "/hemicube/rotation",
                    "\"spin\" is not one of \"random\", \"none\"");
    expect_rejected(with(base, "/hemicube/cells", "corner"), "/hemicube/cells",
                    "\"corner\" is not one of \"exact\", \"midpoint\"");
    expect_rejected(with(base, "/method", "monte-carlo"), "/method",
                    "\"monte-carlo\" is not one of \"collocation\", \"galerkin\"");
    expect_rejected(with(base, "/form_factors", "ray-traced"), "/form_factors",
                    "\"ray-traced\" is not one of \"hemicube\", \"analytic\"");
    expect_rejected(with(base, "/solver/kind", "jacobi"), "/solver/kind",
                    "\"jacobi\" is not one of \"auto\", \"gauss-seidel\", "
                    "\"mass-iteration\", \"bicgstab\"");
    expect_rejected(with(base, "/solver/tolerance", 0), "/solver/tolerance",
                    "0 is not in (0, 1)");
    expect_rejected(with(base, "/solver/tolerance", 1.0), "/solver/tolerance",
                    "1 is not in (0, 1)");
    expect_rejected(with(base, "/solver/tolerance", -1e-6), "/solver/tolerance",
                    "is not in (0, 1)");
    expect_rejected(with(base, "/solver/max_iterations", 0), "/solver/max_iterations",
                    "0 is not in [1, 10000000]");
    expect_rejected(with(base, "/solver/max_iterations", 10000001),
                    "/solver/max_iterations", "10000001 is not in [1, 10000000]");
    expect_rejected(with(base, "/mesh/max_edge", 0), "/mesh/max_edge",
                    "0 is not a positive number");
    expect_rejected(with(base, "/mesh/max_edge", -0.5), "/mesh/max_edge",
                    "-0.5 is not a positive number");
    expect_rejected(with(base, "/mesh/target_elements", 0), "/mesh/target_elements",
                    "0 is not in [1, 50000000]");
    expect_rejected(
        with(base, "/mesh/type", "octree"), "/mesh/type",
        "\"octree\" is not one of \"uniform\", \"discontinuity\", \"adaptive\"");
    expect_rejected(with(base, "/threads", -1), "/threads", "-1 is not in [0, 1024]");
    expect_rejected(with(base, "/threads", 1025), "/threads", "1025 is not in [0, 1024]");
    expect_rejected(with(base, "/seed", -1), "/seed",
                    "-1 is not in [0, 9007199254740991]");
    expect_rejected(with(base, "/seed", 9007199254740992u), "/seed",
                    "9007199254740992 is not in [0, 9007199254740991]");
    expect_rejected(with(base, "/seed", std::numeric_limits<std::uint64_t>::max()),
                    "/seed", "18446744073709551615 is out of range");
    expect_rejected(with(base, "/seed", 1e300), "/seed", "is out of range");
    json g = with(base, "/method", "galerkin");
    expect_rejected(with(g, "/precision", 0), "/precision", "0 is not in [1, 20]");
    expect_rejected(with(g, "/precision", 21), "/precision", "21 is not in [1, 20]");
}

TEST(JobJson, RejectsBothMeshSizes) {
    json j = minimal_job();
    j["mesh"] = {{"max_edge", 0.1}, {"target_elements", 1000}};
    expect_rejected(j, "/mesh",
                    "give at most one of \"max_edge\" and \"target_elements\"");
}

// An adaptive mesh's fields: read with their defaults, held to their ranges at their
// pointers, and refused in the mesh block of any other type.
TEST(JobJson, ReadsTheAdaptiveMesh) {
    const json base = with(minimal_job(), "/mesh/type", "adaptive");
    const JobSpec d = job_from_json(base);
    EXPECT_EQ(d.mesh_type, MeshType::kAdaptive);
    EXPECT_EQ(d.adaptive.start, MeshType::kDiscontinuity);
    EXPECT_EQ(d.adaptive.max_nodes, 20000);
    const json full = with(with(with(with(with(with(base, "/mesh/start", "uniform"),
                                               "/mesh/target_error", 0.02),
                                          "/mesh/max_nodes", 3000),
                                     "/mesh/fraction", 1.0),
                                "/mesh/indicator_points", 3),
                           "/mesh/time_budget", 12.5);
    const JobSpec f = job_from_json(full);
    EXPECT_EQ(f.adaptive.start, MeshType::kUniform);
    EXPECT_EQ(f.adaptive.target_error, 0.02);
    EXPECT_EQ(f.adaptive.max_nodes, 3000);
    EXPECT_EQ(f.adaptive.fraction, 1.0);
    EXPECT_EQ(f.adaptive.indicator_points, 3);
    EXPECT_EQ(f.adaptive.time_budget, 12.5);
    EXPECT_EQ(job_to_json(job_from_json(job_to_json(f))), job_to_json(f));
    expect_rejected(with(base, "/mesh/start", "adaptive"), "/mesh/start",
                    "the start mesh is \"uniform\" or \"discontinuity\"");
    expect_rejected(with(base, "/mesh/fraction", 0), "/mesh/fraction",
                    "0 is not in (0, 1]");
    expect_rejected(with(base, "/mesh/fraction", 1.5), "/mesh/fraction",
                    "1.5 is not in (0, 1]");
    expect_rejected(with(base, "/mesh/indicator_points", 2), "/mesh/indicator_points",
                    "2 is not 1 or 3");
    expect_rejected(with(base, "/mesh/target_error", 1), "/mesh/target_error",
                    "1 is not in (0, 1)");
    expect_rejected(with(base, "/mesh/max_nodes", 0), "/mesh/max_nodes",
                    "0 is not in [1, 50000000]");
    expect_rejected(with(base, "/mesh/max_rounds", 65), "/mesh/max_rounds",
                    "65 is not in [1, 64]");
    expect_rejected(with(base, "/mesh/time_budget", -1), "/mesh/time_budget",
                    "-1 is not a positive number");
    for (const char* key : {"start", "target_error", "max_nodes", "max_rounds",
                            "fraction", "indicator_points", "time_budget"}) {
        const std::string k = key;
        const json value = k == "start"                             ? json("uniform")
                           : k == "target_error" || k == "fraction" ? json(0.5)
                                                                    : json(1);
        expect_rejected(with(minimal_job(), std::string("/mesh/") + key, value),
                        std::string("/mesh/") + key,
                        "applies only to \"type\": \"adaptive\"");
    }
    expect_rejected(with(minimal_job(), "/error/reference", {{"mesh", "adaptive"}}),
                    "/error/reference/mesh", "not \"adaptive\"");
}

TEST(JobJson, ReadsTheMeshType) {
    EXPECT_EQ(job_from_json(with(minimal_job(), "/mesh/type", "uniform")).mesh_type,
              MeshType::kUniform);
    const JobSpec d = job_from_json(with(minimal_job(), "/mesh/type", "discontinuity"));
    EXPECT_EQ(d.mesh_type, MeshType::kDiscontinuity);
    const json w = job_to_json(d);
    EXPECT_EQ(w["mesh"], json({{"type", "discontinuity"}}));
    EXPECT_EQ(job_from_json(w).mesh_type, MeshType::kDiscontinuity);
    EXPECT_EQ(job_to_json(job_from_json(w)), w);
    expect_rejected(
        with(minimal_job(), "/mesh/type", "octree"), "/mesh/type",
        "\"octree\" is not one of \"uniform\", \"discontinuity\", \"adaptive\"");
    expect_rejected(with(minimal_job(), "/mesh/type", ""), "/mesh/type",
                    "is not one of \"uniform\", \"discontinuity\", \"adaptive\"");
}

TEST(JobJson, PrecisionOnlyForGalerkin) {
    expect_rejected(with(minimal_job(), "/precision", 4), "/precision",
                    "precision applies only to method \"galerkin\"");
    json j = with(minimal_job(), "/precision", 4);
    j["method"] = "collocation";
    expect_rejected(j, "/precision", "only to method \"galerkin\"");
    j["method"] = "galerkin";
    EXPECT_EQ(job_from_json(j).precision, 4);
}

TEST(JobJson, ErrorBlock) {
    // Absent: nothing measured. Present: the EQ 10 error against the default
    // reference and the residual estimate.
    EXPECT_EQ(job_from_json(minimal_job()).error.reference, ErrorSpec::Reference::kNone);
    EXPECT_EQ(job_from_json(minimal_job()).error.residual_points, 0);
    const JobSpec a = job_from_json(with(minimal_job(), "/error", json::object()));
    EXPECT_EQ(a.error.reference, ErrorSpec::Reference::kAuto);
    EXPECT_EQ(a.error.residual_points, 300);
    const json full = with(minimal_job(), "/error",
                           {{"reference",
                             {{"degree", 3},
                              {"target_elements", 500},
                              {"resolution", 200},
                              {"solves", 4},
                              {"seed", 9}}},
                            {"sample_spacing", 5.0},
                            {"sampling", "jittered"},
                            {"residual", {{"points", 0}, {"resolution", 64}}}});
    const JobSpec b = job_from_json(full);
    EXPECT_EQ(b.error.reference, ErrorSpec::Reference::kRecipe);
    EXPECT_EQ(b.error.recipe.mesh_type, MeshType::kDiscontinuity) << "the default";
    EXPECT_EQ(b.error.recipe.degree, 3);
    EXPECT_EQ(b.error.recipe.target_elements, 500);
    EXPECT_EQ(b.error.recipe.resolution, 200);
    EXPECT_EQ(b.error.recipe.solves, 4);
    EXPECT_EQ(b.error.recipe.seed, 9u);
    EXPECT_EQ(b.error.sampling.spacing, 5.0);
    EXPECT_EQ(b.error.sampling.pattern, SamplePattern::kJittered);
    EXPECT_EQ(b.error.residual_points, 0);
    // Normalising keeps the block and is stable.
    const json n = job_to_json(b);
    EXPECT_EQ(job_to_json(job_from_json(n)), n);
    EXPECT_EQ(n["error"]["reference"]["target_elements"], 500);
    EXPECT_EQ(n["error"]["reference"]["mesh"], "discontinuity");

    // The recipe's mesh: "uniform" is kept through normalising, a bad value is refused.
    const JobSpec u = job_from_json(
        with(minimal_job(), "/error/reference", {{"mesh", "uniform"}, {"degree", 1}}));
    EXPECT_EQ(u.error.reference, ErrorSpec::Reference::kRecipe);
    EXPECT_EQ(u.error.recipe.mesh_type, MeshType::kUniform);
    const json un = job_to_json(u);
    EXPECT_EQ(un["error"]["reference"]["mesh"], "uniform");
    EXPECT_EQ(job_from_json(un).error.recipe.mesh_type, MeshType::kUniform);
    EXPECT_EQ(job_to_json(job_from_json(un)), un);
    EXPECT_EQ(job_from_json(
                  with(minimal_job(), "/error/reference", {{"mesh", "discontinuity"}}))
                  .error.recipe.mesh_type,
              MeshType::kDiscontinuity);
    expect_rejected(with(minimal_job(), "/error/reference", {{"mesh", "square"}}),
                    "/error/reference/mesh",
                    "\"square\" is not one of \"uniform\", \"discontinuity\"");
    expect_rejected(with(minimal_job(), "/error/reference", {{"mesh", 1}}),
                    "/error/reference/mesh", "expected a string, got number");

    expect_rejected(with(minimal_job(), "/error/reference", "exact"), "/error/reference",
                    "\"exact\" is not one of \"auto\", \"none\" or a recipe object");
    expect_rejected(with(minimal_job(), "/error/sample_spacing", 0),
                    "/error/sample_spacing", "0 is not a positive number");
    expect_rejected(with(minimal_job(), "/error/reference", {{"solves", 0}}),
                    "/error/reference/solves", "0 is not in [1, 64]");
    expect_rejected(with(minimal_job(), "/error/reference", {{"resolution", 3}}),
                    "/error/reference/resolution",
                    "3 is not an even number in [2, 2048]");
    expect_rejected(with(minimal_job(), "/error/residual", {{"points", -1}}),
                    "/error/residual/points", "-1 is not in [0, 1000000]");
}

TEST(JobJson, RejectsUnknownFields) {
    expect_rejected(with(minimal_job(), "/colour", "red"), "/colour",
                    "unknown field \"colour\"");
    expect_rejected(with(minimal_job(), "/error/norm", "l2"), "/error/norm",
                    "unknown field \"norm\"");
    expect_rejected(with(minimal_job(), "/hemicube/size", 100), "/hemicube/size",
                    "unknown field \"size\"");
    expect_rejected(with(minimal_job(), "/solver/omega", 1.5), "/solver/omega",
                    "unknown field \"omega\"");
    expect_rejected(with(minimal_job(), "/basis/kind", "lagrange"), "/basis/kind",
                    "unknown field \"kind\"");
    expect_rejected(with(minimal_job(), "/mesh/min_edge", 0.1), "/mesh/min_edge",
                    "unknown field \"min_edge\"");
    expect_rejected(with(minimal_job(), "/solver/error", 1), "/solver/error",
                    "unknown field \"error\"");
    json j = minimal_job();
    j["a/b~c"] = 1;
    expect_rejected(j, "/a~1b~0c", "unknown field \"a/b~c\"");
}

TEST(JobJson, RejectsWrongTypes) {
    expect_rejected(json::array(), "", "expected an object, got array of 0");
    expect_rejected(json("cornell"), "", "expected an object, got string");
    expect_rejected(json::object(), "", "missing required field \"scene\"");
    const json base = minimal_job();
    expect_rejected(
        with(base, "/scene", 5), "/scene",
        "expected a built-in scene name, a scene object or a model, got number");
    expect_rejected(
        with(base, "/scene", json::array()), "/scene",
        "expected a built-in scene name, a scene object or a model, got array of 0");
    expect_rejected(with(base, "/mesh", 0.1), "/mesh", "expected an object, got number");
    expect_rejected(with(base, "/mesh/max_edge", "0.1"), "/mesh/max_edge",
                    "expected a number, got string");
    expect_rejected(with(base, "/mesh/target_elements", 100.5), "/mesh/target_elements",
                    "expected an integer, got 100.5");
    expect_rejected(with(base, "/mesh/type", nullptr), "/mesh/type",
                    "expected a string, got null");
    expect_rejected(with(base, "/basis", 1), "/basis", "expected an object, got number");
    expect_rejected(with(base, "/basis/degree", "1"), "/basis/degree",
                    "expected an integer, got string");
    expect_rejected(with(base, "/basis/degree", 1.5), "/basis/degree",
                    "expected an integer, got 1.5");
    expect_rejected(with(base, "/method", true), "/method",
                    "expected a string, got boolean");
    expect_rejected(with(base, "/hemicube", "fine"), "/hemicube",
                    "expected an object, got string");
    expect_rejected(with(base, "/hemicube/resolution", "100"), "/hemicube/resolution",
                    "expected an integer, got string");
    expect_rejected(with(base, "/hemicube/rotation", false), "/hemicube/rotation",
                    "expected a string, got boolean");
    expect_rejected(with(base, "/form_factors", {{"kernel", "analytic"}}),
                    "/form_factors", "expected a string, got object");
    expect_rejected(with(base, "/solver", json::array({1})), "/solver",
                    "expected an object, got array of 1");
    expect_rejected(with(base, "/solver/tolerance", "1e-6"), "/solver/tolerance",
                    "expected a number, got string");
    expect_rejected(with(base, "/solver/max_iterations", 1e4 + 0.5),
                    "/solver/max_iterations", "expected an integer, got 10000.5");
    expect_rejected(with(base, "/threads", "4"), "/threads",
                    "expected an integer, got string");
    expect_rejected(with(base, "/seed", true), "/seed",
                    "expected an integer, got boolean");
    expect_rejected(with(base, "/seed", 1.5), "/seed", "expected an integer, got 1.5");
    json g = with(base, "/method", "galerkin");
    expect_rejected(with(g, "/precision", "4"), "/precision",
                    "expected an integer, got string");
}

TEST(JobJson, SceneNameMustBeBuiltin) {
    expect_rejected(with(minimal_job(), "/scene", "no-such-scene"), "/scene",
                    "\"no-such-scene\" is not a built-in scene (built-in scenes: ");
    // A path to an existing scene file is refused: a job never opens files.
    const std::string file = kSchema + "/examples/valid-minimal.json";
    ASSERT_TRUE(fs::exists(file));
    expect_rejected(with(minimal_job(), "/scene", file), "/scene",
                    "a job sent here cannot name a file: give the scene inline");
    try {
        job_from_json(with(minimal_job(), "/scene", "nope"));
    } catch (const InputError& e) {
        for (const BuiltinSceneInfo& info : builtin_scenes())
            EXPECT_NE(e.reason().find(info.name), std::string::npos)
                << e.reason() << "\nmissing: " << info.name;
    }
}

TEST(JobJson, ResolvesBuiltinNames) {
    if (builtin_scenes().empty())
        GTEST_SKIP() << "no built-in scenes registered";
    for (const BuiltinSceneInfo& info : builtin_scenes()) {
        const JobSpec job = job_from_json(with(minimal_job(), "/scene", info.name));
        EXPECT_TRUE(job.scene == builtin_scene(info.name)) << info.name;
    }
}

TEST(JobJson, InlineSceneErrorsArePrefixed) {
    const json base = minimal_job();
    expect_rejected(with(base, "/scene/surfaces/0/reflectance/1", 1.2),
                    "/scene/surfaces/0/reflectance/1", "1.2 is not in [0, 1)");
    expect_rejected(with(base, "/scene/surfaces/0/colour", "red"),
                    "/scene/surfaces/0/colour", "unknown field \"colour\"");
    expect_rejected(with(base, "/scene/surfaces/0/vertices/2", "up"),
                    "/scene/surfaces/0/vertices/2", "expected an array of 3 numbers");
    expect_rejected(with(base, "/scene/surfaces", json::array()), "/scene/surfaces",
                    "the scene has no surfaces");
    expect_rejected(with(minimal_job(), "/scene", json::object()), "/scene",
                    "missing required field \"surfaces\"");
    json j = base;
    j["scene"]["surfaces"][0]["vertices"] = {
        {0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0.5, 1.5, 0.1}, {0, 1, 0}};
    expect_rejected(j, "/scene/surfaces/0/vertices/3", "vertex 3 lies 0.0");
}

TEST(JobJson, ReturnsSceneWarnings) {
    json j = minimal_job();
    j["scene"]["surfaces"][1].erase("emission");
    std::vector<std::string> warnings;
    job_from_json(j, &warnings);
    ASSERT_EQ(warnings.size(), 1u);
    EXPECT_EQ(warnings[0],
              "/scene/surfaces: no surface emits light: every radiosity is zero");

    warnings.clear();
    job_from_json(minimal_job(), &warnings);
    EXPECT_TRUE(warnings.empty()) << joined(warnings);
    EXPECT_NO_THROW(job_from_json(j, nullptr));
}

TEST(JobJson, CheapFieldsAreCheckedBeforeTheScene) {
    // Both the scene and the degree are bad: the degree is reported.
    json j = with(minimal_job(), "/scene/surfaces/0/reflectance/0", 2.0);
    j["basis"]["degree"] = 9;
    expect_rejected(j, "/basis/degree", "9 is not in [0, 3]");
}

// ---- Writing the normalised job ---------------------------------------------------

TEST(JobJson, RoundTrips) {
    const JobSpec a = job_from_json(full_job());
    const json written = job_to_json(a);
    const JobSpec b = job_from_json(json::parse(written.dump()));
    EXPECT_TRUE(a.scene == b.scene);
    EXPECT_EQ(b.mesh_type, a.mesh_type);
    EXPECT_EQ(b.max_edge, a.max_edge);
    EXPECT_EQ(b.target_elements, a.target_elements);
    EXPECT_EQ(b.degree, a.degree);
    EXPECT_EQ(b.method, a.method);
    EXPECT_EQ(b.form_factors.kernel, a.form_factors.kernel);
    EXPECT_EQ(b.form_factors.resolution, a.form_factors.resolution);
    EXPECT_EQ(b.form_factors.rotation, a.form_factors.rotation);
    EXPECT_EQ(b.form_factors.cells, a.form_factors.cells);
    EXPECT_EQ(b.form_factors.threads, a.form_factors.threads);
    EXPECT_EQ(b.form_factors.seed, a.form_factors.seed);
    EXPECT_EQ(b.precision, a.precision);
    EXPECT_EQ(b.solver.kind, a.solver.kind);
    EXPECT_EQ(b.solver.tolerance, a.solver.tolerance);
    EXPECT_EQ(b.solver.max_iterations, a.solver.max_iterations);
    EXPECT_EQ(b.seed, a.seed);
    EXPECT_EQ(job_to_json(b), written) << written.dump(2);

    // A built-in scene is written inline and reads back equal.
    if (!builtin_scenes().empty()) {
        const std::string name = builtin_scenes().front().name;
        const JobSpec c = job_from_json(with(minimal_job(), "/scene", name));
        const json cw = job_to_json(c);
        EXPECT_TRUE(cw["scene"].is_object());
        EXPECT_TRUE(job_from_json(cw).scene == c.scene) << name;
    }

    // target_elements instead of max_edge.
    const JobSpec t = job_from_json(with(minimal_job(), "/mesh/target_elements", 77));
    const json tw = job_to_json(t);
    EXPECT_EQ(tw["mesh"], json({{"type", "uniform"}, {"target_elements", 77}}));
    EXPECT_EQ(job_from_json(tw).target_elements, 77);
}

TEST(JobJson, WritesEveryDefault) {
    const json w = job_to_json(job_from_json(minimal_job()));
    const json expected = {{"scene", scene_to_json(scene_from_json(lit_floor()))},
                           {"mesh", {{"type", "uniform"}}},
                           {"basis", {{"degree", 1}}},
                           {"method", "collocation"},
                           {"hemicube",
                            {{"resolution", 100},
                             {"rotation", "random"},
                             {"cells", "exact"},
                             {"kernel", "auto"}}},
                           {"form_factors", "hemicube"},
                           {"solver",
                            {{"kind", "auto"},
                             {"tolerance", 1e-6},
                             {"max_iterations", 10000},
                             {"k_values", "auto"}}},
                           {"threads", 0},
                           {"seed", 1}};
    EXPECT_EQ(w, expected) << w.dump(2);
    EXPECT_FALSE(w.contains("precision")) << "collocation has no precision";
    EXPECT_EQ(job_to_json(job_from_json(w)), w) << "normalising is idempotent";
}

TEST(JobJson, ResolvesDefaultGalerkinPrecision) {
    const int expected[] = {1, 1, 4, 4};  // [TM93, §5.3]
    for (int p = 0; p <= 3; ++p) {
        json j = with(minimal_job(), "/method", "galerkin");
        j["basis"]["degree"] = p;
        const JobSpec job = job_from_json(j);
        EXPECT_EQ(job.precision, 0) << "absent: the engine's default";
        const json w = job_to_json(job);
        EXPECT_EQ(w["precision"], expected[p]) << "p=" << p;
        EXPECT_EQ(job_from_json(w).precision, expected[p]) << "p=" << p;
    }
    // A precision set on a collocation JobSpec is not written (it would be rejected).
    JobSpec c = job_from_json(minimal_job());
    c.precision = 5;
    EXPECT_FALSE(job_to_json(c).contains("precision"));
    EXPECT_NO_THROW(job_from_json(job_to_json(c)));
}

TEST(JobJson, WrittenJobsMatchTheSchema) {
    MiniValidator v("job.schema.json");
    for (const json& j :
         {minimal_job(), full_job(), with(minimal_job(), "/mesh/target_elements", 10),
          with(minimal_job(), "/mesh/type", "discontinuity"),
          with(with(minimal_job(), "/mesh/type", "adaptive"), "/mesh/max_nodes", 500),
          with(minimal_job(), "/error/reference", {{"mesh", "uniform"}}),
          with(minimal_job(), "/error", json::object())}) {
        EXPECT_TRUE(v.errors(j).empty()) << joined(v.errors(j));
        const json w = job_to_json(job_from_json(j));
        EXPECT_TRUE(v.errors(w).empty()) << joined(v.errors(w)) << w.dump(2);
    }
    // The validator does reject what the reader rejects.
    EXPECT_FALSE(v.errors(with(minimal_job(), "/precision", 4)).empty());
    EXPECT_FALSE(v.errors(with(minimal_job(), "/hemicube/resolution", 101)).empty());
    EXPECT_FALSE(v.errors(with(minimal_job(), "/scene/surfaces/0/x", 1)).empty());
    EXPECT_FALSE(v.errors(with(minimal_job(), "/mesh/type", "octree")).empty());
    EXPECT_FALSE(
        v.errors(with(minimal_job(), "/error/reference", {{"mesh", "square"}})).empty());
}

TEST(JobJson, SchemaDefaultsMatchTheReader) {
    const json schema = load_json(kSchema + "/job.schema.json");
    const json w = job_to_json(job_from_json(minimal_job()));
    // The refinement's fields are written for an adaptive mesh only.
    const json adaptive =
        job_to_json(job_from_json(with(minimal_job(), "/mesh/type", "adaptive")));
    const json& props = schema["properties"];
    for (const char* block : {"mesh", "basis", "hemicube", "solver"}) {
        EXPECT_EQ(props[block]["default"], w[block]) << block;
        for (const auto& [key, sub] : props[block]["properties"].items()) {
            if (sub.contains("default")) {
                const json& written = w[block].contains(key) ? w : adaptive;
                EXPECT_EQ(sub["default"], written[block][key]) << block << "/" << key;
            }
        }
    }
    for (const char* field : {"method", "form_factors", "threads", "seed"})
        EXPECT_EQ(props[field]["default"], w[field]) << field;
    EXPECT_EQ(schema["required"], json({"scene"}));
    EXPECT_EQ(schema["additionalProperties"], false);
}

TEST(JobJson, SchemaListsTheBuiltinScenes) {
    const json schema = load_json(kSchema + "/job.schema.json");
    const json& names = schema["properties"]["scene"]["anyOf"][0]["enum"];
    std::set<std::string> in_schema, builtin;
    for (const json& n : names)
        in_schema.insert(n.get<std::string>());
    for (const BuiltinSceneInfo& info : builtin_scenes())
        builtin.insert(info.name);
    EXPECT_EQ(in_schema, builtin);
}

// ---- Results ----------------------------------------------------------------------

// A hand-made result on a real mesh of `plates`; the numbers are arbitrary.
Result sample_result(int degree) {
    Result r;
    const Scene scene = builtin_scene("plates");
    UniformMeshOptions options;
    options.degree = degree;
    options.target_elements = 40;
    r.mesh = uniform_mesh(scene, options);
    r.scene_name = scene.name;
    r.method = Method::kGalerkin;
    r.degree = degree;
    r.precision = 4;
    for (std::size_t i = 0; i < r.mesh.nodes.size(); ++i) {
        const Node& n = r.mesh.nodes[i];
        const double b = 0.5 + 0.01 * static_cast<double>(i);
        r.nodes.push_back({n.position, n.surface, {b, 2 * b, 3 * b}});
    }
    r.counts = {static_cast<std::int64_t>(r.mesh.elements.size()),
                static_cast<std::int64_t>(r.mesh.nodes.size()), 120, 3456, 41472};
    r.timings = {0.001, 0.25, 0.002, 0.003, 0.256};
    ChannelReport c;
    c.solver = "gauss-seidel";
    c.converged = true;
    c.reason = "converged";
    c.iterations = 3;
    c.residual = 1e-8;
    c.history = {0.1, 1e-4, 1e-8};
    c.attempts = {"gauss-seidel: converged"};
    r.solver.name = "gauss-seidel";
    r.solver.converged = true;
    r.solver.iterations = 3;
    r.solver.residual = 1e-8;
    r.solver.channels = {c, c, c};
    r.energy = {{1, 2, 3}, {0.5, 1, 1.5}, {0.5, 1, 1.5}, {1e-12, 0, 2e-12}};
    r.warnings = {Warning::about(JobField::kPrecision, "a field"),
                  Warning::about_scene("/surfaces/2", "a scene value"),
                  Warning::about_result("energy", "a part of the result")};
    return r;
}

TEST(JobJson, ResultHasEveryKey) {
    for (int degree = 0; degree <= 3; ++degree) {
        SCOPED_TRACE("degree " + std::to_string(degree));
        const Result r = sample_result(degree);
        const json j = result_to_json(r);
        const std::size_t n = r.nodes.size(), m = r.mesh.elements.size();
        ASSERT_GT(n, 0u);
        ASSERT_GT(m, 0u);
        EXPECT_EQ(j["scene"], r.scene_name);
        EXPECT_EQ(j["method"], "galerkin");
        EXPECT_EQ(j["degree"], degree);
        EXPECT_EQ(j["precision"], 4);

        EXPECT_EQ(j["nodes"]["position"].size(), n);
        EXPECT_EQ(j["nodes"]["surface"].size(), n);
        EXPECT_EQ(j["nodes"]["radiosity"].size(), n);
        EXPECT_EQ(j["nodes"]["position"][n - 1],
                  json({r.nodes[n - 1].position.x, r.nodes[n - 1].position.y,
                        r.nodes[n - 1].position.z}));
        EXPECT_EQ(j["nodes"]["surface"][n - 1], r.nodes[n - 1].surface);
        EXPECT_EQ(j["nodes"]["radiosity"][1], json(r.nodes[1].radiosity));

        const json& el = j["elements"];
        EXPECT_EQ(el["degree"], degree);
        EXPECT_EQ(el["max_edge"], r.mesh.max_edge);
        EXPECT_EQ(el["surface"].size(), m);
        EXPECT_EQ(el["vertices"].size(), m);
        EXPECT_EQ(el["vertices"][0].size(), 3u);
        EXPECT_EQ(el["nodes"].size(), m);
        for (std::size_t e = 0; e < m; ++e) {
            ASSERT_EQ(el["nodes"][e].size(),
                      static_cast<std::size_t>(nodes_per_element(degree)));
            for (const json& id : el["nodes"][e])
                EXPECT_LT(id.get<std::size_t>(), n);
        }
        EXPECT_EQ(el["surface"][m - 1], r.mesh.elements[m - 1].surface);

        EXPECT_EQ(j["counts"], json({{"elements", m},
                                     {"nodes", n},
                                     {"hemicubes", 120},
                                     {"k_nonzeros", 3456},
                                     {"k_bytes", 41472},
                                     {"k_value_bytes", 8}}));
        EXPECT_EQ(j["timings"], json({{"mesh_s", 0.001},
                                      {"form_factors_s", 0.25},
                                      {"assembly_s", 0.002},
                                      {"adapt_s", 0.0},
                                      {"solve_s", 0.003},
                                      {"total_s", 0.256}}));
        const json& s = j["solver"];
        EXPECT_EQ(s["name"], "gauss-seidel");
        EXPECT_EQ(s["converged"], true);
        EXPECT_EQ(s["iterations"], 3);
        EXPECT_EQ(s["residual"], 1e-8);
        ASSERT_EQ(s["channels"].size(), 3u);
        EXPECT_EQ(s["channels"][2], json({{"solver", "gauss-seidel"},
                                          {"converged", true},
                                          {"reason", "converged"},
                                          {"iterations", 3},
                                          {"residual", 1e-8},
                                          {"history", {0.1, 1e-4, 1e-8}},
                                          {"attempts", {"gauss-seidel: converged"}}}));
        EXPECT_EQ(j["energy"], json({{"emitted", {1.0, 2.0, 3.0}},
                                     {"absorbed", {0.5, 1.0, 1.5}},
                                     {"escaped", {0.5, 1.0, 1.5}},
                                     {"imbalance", {1e-12, 0.0, 2e-12}}}));
        // Each placed in the job document, or in the result's own.
        EXPECT_EQ(j["warnings"],
                  json({"/precision: a field", "/scene/surfaces/2: a scene value",
                        "/energy: a part of the result"}));

        MiniValidator v("result.schema.json");
        EXPECT_TRUE(v.errors(j).empty()) << joined(v.errors(j));
    }
}

TEST(JobJson, ResultWithoutMesh) {
    const Result r = sample_result(1);
    const json j = result_to_json(r, false);
    EXPECT_FALSE(j.contains("elements"));
    EXPECT_FALSE(j["nodes"].contains("position"));
    EXPECT_FALSE(j["nodes"].contains("surface"));
    EXPECT_EQ(j["nodes"]["radiosity"].size(), r.nodes.size());
    for (const char* key : {"scene", "method", "degree", "precision", "counts", "timings",
                            "solver", "energy", "warnings"})
        EXPECT_TRUE(j.contains(key)) << key;
    MiniValidator v("result.schema.json");
    EXPECT_TRUE(v.errors(j).empty()) << joined(v.errors(j));
}

TEST(JobJson, ResultOfADiscontinuityMesh) {
    // A uniform mesh has no "discontinuity" object.
    Result r = sample_result(1);
    EXPECT_FALSE(result_to_json(r).contains("discontinuity"));
    EXPECT_EQ(mesh_to_json(r.mesh, builtin_scene("plates"))["type"], "uniform");
    EXPECT_FALSE(mesh_to_json(r.mesh, builtin_scene("plates")).contains("discontinuity"));

    // A hand-made one: the statistics are written as they are.
    auto info = std::make_shared<DiscontinuityInfo>();
    DiscontinuityStats& d = info->stats;
    for (int k = 0; k < 3; ++k) {
        DiscontinuityStats::Kind& c = d.kinds[static_cast<std::size_t>(k)];
        c.found = 10 * k + 7;
        c.hidden = k;
        c.boundary = 2;
        c.merged = 3;
        c.tiny = 1;
        c.capped = 0;
        c.kept = 1 + k;
    }
    d.emitter_receiver_pairs = 14;
    d.negligible_pairs = 6;
    d.regions_dropped = 1;
    d.area_dropped = 0.0625;
    d.duplicated_nodes = 9;
    d.segments_s = 0.5;
    d.triangulation_s = 0.25;
    info->min_angle_degrees = 20.7;
    r.mesh.discontinuity = info;
    const json expected = {{"emitter_receiver_pairs", 14},
                           {"negligible_pairs", 6},
                           {"regions_dropped", 1},
                           {"area_dropped", 0.0625},
                           {"duplicated_nodes", 9},
                           {"segments_s", 0.5},
                           {"triangulation_s", 0.25},
                           {"min_angle_degrees", 20.7},
                           {"D0",
                            {{"found", 7},
                             {"hidden", 0},
                             {"boundary", 2},
                             {"merged", 3},
                             {"tiny", 1},
                             {"capped", 0},
                             {"kept", 1}}},
                           {"D1",
                            {{"found", 17},
                             {"hidden", 1},
                             {"boundary", 2},
                             {"merged", 3},
                             {"tiny", 1},
                             {"capped", 0},
                             {"kept", 2}}},
                           {"D2",
                            {{"found", 27},
                             {"hidden", 2},
                             {"boundary", 2},
                             {"merged", 3},
                             {"tiny", 1},
                             {"capped", 0},
                             {"kept", 3}}}};
    MiniValidator v("result.schema.json");
    for (const bool with_mesh : {true, false}) {
        const json j = result_to_json(r, with_mesh);
        EXPECT_EQ(j["discontinuity"], expected) << j["discontinuity"].dump(2);
        EXPECT_TRUE(v.errors(j).empty()) << joined(v.errors(j));
    }
    const json m = mesh_to_json(r.mesh, builtin_scene("plates"));
    EXPECT_EQ(m["type"], "discontinuity");
    EXPECT_EQ(m["discontinuity"], expected);

    // The schema's object is closed and complete.
    json extra = result_to_json(r);
    extra["discontinuity"]["D1"]["lost"] = 1;
    EXPECT_FALSE(v.errors(extra).empty());
    json missing = result_to_json(r);
    missing["discontinuity"].erase("regions_dropped");
    EXPECT_FALSE(v.errors(missing).empty());
}

TEST(JobJson, ResultOnARealDiscontinuityMesh) {
    // The mesher's own statistics (fig1: contact lines and shadows) fit the schema.
    Result r = sample_result(1);
    const Scene fig1 = builtin_scene("fig1");
    DiscontinuityOptions o;
    o.degree = 1;
    o.max_edge = 0.2;
    r.mesh = discontinuity_mesh(fig1, o);
    ASSERT_TRUE(r.mesh.discontinuity);
    const json j = result_to_json(r);
    ASSERT_TRUE(j.contains("discontinuity"));
    EXPECT_EQ(j["discontinuity"], discontinuity_to_json(*r.mesh.discontinuity));
    MiniValidator v("result.schema.json");
    EXPECT_TRUE(v.errors(j).empty()) << joined(v.errors(j));
    const json m = mesh_to_json(r.mesh, fig1);
    EXPECT_EQ(m["type"], "discontinuity");
    EXPECT_EQ(m["discontinuity"], j["discontinuity"]);
}

TEST(JobJson, NonFiniteNumbersAreWrittenAsNull) {
    Result r = sample_result(1);
    const double nan = std::numeric_limits<double>::quiet_NaN();
    const double inf = std::numeric_limits<double>::infinity();
    r.solver.converged = false;
    r.solver.residual = nan;
    r.solver.channels[1].residual = inf;
    r.solver.channels[1].history = {0.5, inf, nan};
    r.solver.channels[1].reason = "not finite";
    r.nodes[0].radiosity = {nan, 1.0, -inf};
    r.energy.imbalance = {nan, nan, nan};
    const json j = result_to_json(r);
    EXPECT_TRUE(j["solver"]["residual"].is_null());
    EXPECT_TRUE(j["solver"]["channels"][1]["residual"].is_null());
    EXPECT_EQ(j["solver"]["channels"][1]["history"], json({0.5, nullptr, nullptr}));
    EXPECT_EQ(j["nodes"]["radiosity"][0], json({nullptr, 1.0, nullptr}));
    EXPECT_EQ(j["energy"]["imbalance"], json({nullptr, nullptr, nullptr}));
    // The text is valid JSON and reads back the same.
    const std::string text = j.dump();
    EXPECT_EQ(text.find("NaN"), std::string::npos);
    EXPECT_EQ(text.find("nan"), std::string::npos);
    EXPECT_EQ(text.find("inf"), std::string::npos);
    EXPECT_EQ(json::parse(text), j);
    MiniValidator v("result.schema.json");
    EXPECT_TRUE(v.errors(j).empty()) << joined(v.errors(j));
}

// ---- schema/examples/job-*.json ---------------------------------------------------

// Every job-valid-*.json is accepted and every job-invalid-*.json is rejected at the
// pointer listed here (each invalid example must be listed).
// The pointers of the properties a schema node declares under `at` (the alternatives
// of anyOf/oneOf declare theirs at the same place; if/then only constrain).
void schema_pointers(const json& node, const std::string& at,
                     std::map<std::string, json>& out) {
    auto declared = [&](const json& n) {
        if (!n.contains("properties"))
            return;
        for (const auto& [key, value] : n.at("properties").items()) {
            out[at + "/" + key] = value;
            schema_pointers(value, at + "/" + key, out);
        }
    };
    declared(node);
    for (const char* alternatives : {"anyOf", "oneOf"})
        if (node.contains(alternatives))
            for (const json& alt : node.at(alternatives))
                declared(alt);
}

// The io layer's one table of the job's fields (job_json.cpp) is the schema's list of
// properties, every engine field has a place in it, and the schema's ranges and
// defaults are the engine's: check_value accepts each bound and refuses one step
// beyond, and a default JobSpec is written with each default.
TEST(JobJson, TheFieldTableIsTheSchema) {
    const json schema = load_json(fs::path(kSchema) / "job.schema.json");
    std::map<std::string, json> declared;
    schema_pointers(schema, "", declared);
    std::set<std::string> in_schema;
    for (const auto& [pointer, node] : declared)
        if (pointer.rfind("/scene", 0) != 0)
            in_schema.insert(pointer);
    std::set<std::string> in_table;
    for (const std::string& p : job_document_pointers())
        if (!p.empty())
            in_table.insert(p);
    EXPECT_EQ(in_table, in_schema);

    std::map<std::string, JobField> field_at;
    for (int i = 0; i < kJobFieldCount; ++i) {
        const auto f = static_cast<JobField>(i);
        std::string pointer;
        ASSERT_NO_THROW(pointer = job_pointer(f)) << name(f);
        EXPECT_TRUE(field_at.emplace(pointer, f).second)
            << name(f) << " shares " << pointer << " with " << name(field_at[pointer]);
    }

    auto accepted = [](JobField f, double x) {
        try {
            check_value(f, x);
            return true;
        } catch (const InputError& e) {
            EXPECT_EQ(e.field(), f) << e.what();
            return false;
        }
    };
    int bounds = 0;
    for (const auto& [pointer, node] : declared) {
        if (!node.contains("type") || !field_at.count(pointer))
            continue;
        const std::string type = node.at("type").get<std::string>();
        if (type != "integer" && type != "number")
            continue;
        const JobField f = field_at.at(pointer);
        const double step = type == "integer" ? 1.0 : 1e-9;
        if (node.contains("minimum")) {
            const double lo = node.at("minimum").get<double>();
            EXPECT_TRUE(accepted(f, lo)) << pointer;
            EXPECT_FALSE(accepted(f, lo - step)) << pointer;
            ++bounds;
        }
        if (node.contains("maximum")) {
            const double hi = node.at("maximum").get<double>();
            EXPECT_TRUE(accepted(f, hi)) << pointer;
            EXPECT_FALSE(accepted(f, hi + step)) << pointer;
            ++bounds;
        }
        if (node.contains("exclusiveMinimum")) {
            const double lo = node.at("exclusiveMinimum").get<double>();
            EXPECT_FALSE(accepted(f, lo)) << pointer;
            EXPECT_TRUE(accepted(f, lo + step)) << pointer;
            ++bounds;
        }
        if (node.contains("exclusiveMaximum")) {
            const double hi = node.at("exclusiveMaximum").get<double>();
            EXPECT_FALSE(accepted(f, hi)) << pointer;
            EXPECT_TRUE(accepted(f, hi - step)) << pointer;
            ++bounds;
        }
        if (node.contains("multipleOf")) {
            const double lo = node.value("minimum", 0.0);
            EXPECT_FALSE(accepted(f, lo + 1)) << pointer;
            ++bounds;
        }
        // An unbounded side is unbounded in the engine too.
        if (!node.contains("maximum") && !node.contains("exclusiveMaximum")) {
            EXPECT_TRUE(accepted(f, 1e300)) << pointer;
        }
    }
    EXPECT_GE(bounds, 30);

    // Enumerations: the schema's words are the engine's names (femrad/names.hpp).
    auto words = [](auto table) {
        std::set<std::string> out;
        for (const auto& [value, word] : table)
            out.emplace(word);
        return out;
    };
    const std::map<JobField, std::set<std::string>> enums = {
        {JobField::kMeshType, words(names(MeshType{}))},
        // A reference's mesh and an adaptive mesh's start are one mesh: not adaptive.
        {JobField::kReferenceMeshType, {"uniform", "discontinuity"}},
        {JobField::kAdaptiveStart, {"uniform", "discontinuity"}},
        {JobField::kMethod, words(names(Method{}))},
        {JobField::kReferenceMethod, words(names(Method{}))},
        {JobField::kKernel, words(names(FormFactorKernel{}))},
        {JobField::kRotation, words(names(HemicubeRotation{}))},
        {JobField::kCells, words(names(CellFormFactors{}))},
        {JobField::kSolverKind, words(names(SolverKind{}))},
        {JobField::kSamplePattern, words(names(SamplePattern{}))}};
    for (const auto& [field, expected] : enums) {
        const std::string pointer = job_pointer(field);
        ASSERT_TRUE(declared.count(pointer)) << pointer;
        const json& node = declared.at(pointer);
        ASSERT_TRUE(node.contains("enum")) << pointer;
        EXPECT_EQ(node.at("enum").get<std::set<std::string>>(), expected) << pointer;
    }

    // Defaults: the job's own, an error block's, a recipe's and a Monte Carlo block's.
    JobSpec job;
    job.mesh_type = MeshType::kAdaptive;  // its fields are written for it only
    job.error = ErrorSpec::measuring();
    job.error.reference = ErrorSpec::Reference::kRecipe;
    job.error.monte_carlo.emplace();
    job.probes.emplace();
    job.probes->points = {{Vec3(0.0), Vec3(0.0, 1.0, 0.0)}};
    job.probes->monte_carlo.emplace();
    const json written = job_to_json(job);
    JobSpec automatic;
    automatic.error = ErrorSpec::measuring();
    const json written_auto = job_to_json(automatic);
    int defaults = 0;
    for (const auto& [pointer, node] : declared) {
        if (!node.contains("default") || pointer.rfind("/scene", 0) == 0)
            continue;
        const bool plain = pointer == "/error/reference" || pointer == "/mesh" ||
                           pointer == "/mesh/type";
        const json& w = plain ? written_auto : written;
        const json::json_pointer at(pointer);
        ASSERT_TRUE(w.contains(at)) << pointer << " is not written";
        EXPECT_EQ(w.at(at), node.at("default")) << pointer;
        ++defaults;
    }
    EXPECT_GE(defaults, 15);
}

TEST(JobJson, SchemaExamples) {
    const std::map<std::string, std::string> expected_pointer = {
        {"job-invalid-cells.json", "/hemicube/cells"},
        {"job-invalid-degree-fraction.json", "/basis/degree"},
        {"job-invalid-degree-negative.json", "/basis/degree"},
        {"job-invalid-degree.json", "/basis/degree"},
        {"job-invalid-error-reference-mesh.json", "/error/reference/mesh"},
        {"job-invalid-error-reference.json", "/error/reference"},
        {"job-invalid-error-spacing.json", "/error/sample_spacing"},
        {"job-invalid-error-unknown.json", "/error/norm"},
        {"job-invalid-form-factors.json", "/form_factors"},
        {"job-invalid-geometry-camera-look-at.json", "/scene/camera/look_at"},
        {"job-invalid-geometry-camera-up.json", "/scene/camera/up"},
        {"job-invalid-geometry-collinear.json", "/scene/surfaces/0/vertices"},
        {"job-invalid-geometry-non-planar.json", "/scene/surfaces/0/vertices/3"},
        {"job-invalid-geometry-repeated-vertex.json", "/scene/surfaces/0/vertices/3"},
        {"job-invalid-geometry-self-intersecting.json", "/scene/surfaces/0/vertices"},
        {"job-invalid-max-edge-negative.json", "/mesh/max_edge"},
        {"job-invalid-max-edge-zero.json", "/mesh/max_edge"},
        {"job-invalid-max-iterations-too-many.json", "/solver/max_iterations"},
        {"job-invalid-max-iterations-zero.json", "/solver/max_iterations"},
        {"job-invalid-mesh-both.json", "/mesh"},
        {"job-invalid-mesh-type.json", "/mesh/type"},
        {"job-invalid-method.json", "/method"},
        {"job-invalid-missing-scene.json", ""},
        {"job-invalid-model-import.json", "/scene/import/planarity"},
        {"job-invalid-precision-0.json", "/precision"},
        {"job-invalid-precision-21.json", "/precision"},
        {"job-invalid-precision-collocation.json", "/precision"},
        {"job-invalid-precision-no-method.json", "/precision"},
        {"job-invalid-resolution-2050.json", "/hemicube/resolution"},
        {"job-invalid-resolution-odd-small.json", "/hemicube/resolution"},
        {"job-invalid-resolution-odd.json", "/hemicube/resolution"},
        {"job-invalid-resolution-zero.json", "/hemicube/resolution"},
        {"job-invalid-rotation.json", "/hemicube/rotation"},
        {"job-invalid-scene-array.json", "/scene"},
        {"job-invalid-scene-camera-width.json", "/scene/camera/width"},
        {"job-invalid-scene-empty-name.json", "/scene"},
        {"job-invalid-scene-file.json", "/scene"},
        {"job-invalid-scene-name.json", "/scene"},
        {"job-invalid-scene-negative-emission.json", "/scene/surfaces/1/emission/1"},
        {"job-invalid-scene-no-surfaces.json", "/scene/surfaces"},
        {"job-invalid-scene-null.json", "/scene"},
        {"job-invalid-scene-number.json", "/scene"},
        {"job-invalid-scene-reflectance-one.json", "/scene/surfaces/0/reflectance/1"},
        {"job-invalid-scene-reflectance.json", "/scene/surfaces/0/reflectance/1"},
        {"job-invalid-scene-two-vertices.json", "/scene/surfaces/0/vertices"},
        {"job-invalid-scene-unknown-field.json", "/scene/units"},
        {"job-invalid-scene-unknown-surface-field.json", "/scene/surfaces/0/specular"},
        {"job-invalid-scene-vertex-2d.json", "/scene/surfaces/1/vertices/2"},
        {"job-invalid-seed-2p53.json", "/seed"},
        {"job-invalid-seed.json", "/seed"},
        {"job-invalid-solver-kind.json", "/solver/kind"},
        {"job-invalid-target-elements-fraction.json", "/mesh/target_elements"},
        {"job-invalid-target-elements-too-many.json", "/mesh/target_elements"},
        {"job-invalid-target-elements-zero.json", "/mesh/target_elements"},
        {"job-invalid-threads-1025.json", "/threads"},
        {"job-invalid-threads-negative.json", "/threads"},
        {"job-invalid-tolerance-negative.json", "/solver/tolerance"},
        {"job-invalid-tolerance-one.json", "/solver/tolerance"},
        {"job-invalid-tolerance.json", "/solver/tolerance"},
        {"job-invalid-unknown-basis.json", "/basis/family"},
        {"job-invalid-unknown-mesh.json", "/mesh/refine"},
        {"job-invalid-unknown-nested.json", "/hemicube/size"},
        {"job-invalid-unknown-solver.json", "/solver/omega"},
        {"job-invalid-unknown-top.json", "/priority"},
        {"job-invalid-wrong-type-block.json", "/solver"},
        {"job-invalid-wrong-type-bool.json", "/seed"},
        {"job-invalid-wrong-type-method.json", "/method"},
        {"job-invalid-wrong-type-nested.json", "/hemicube/resolution"},
        {"job-invalid-wrong-type-null.json", "/basis"},
        {"job-invalid-wrong-type.json", "/threads"},
    };
    std::vector<fs::path> files;
    for (const fs::directory_entry& e : fs::directory_iterator(kSchema + "/examples"))
        files.push_back(e.path());
    std::sort(files.begin(), files.end());
    MiniValidator v("job.schema.json");
    int valid = 0, invalid = 0;
    for (const fs::path& path : files) {
        const std::string name = path.filename().string();
        if (name.rfind("job-valid-", 0) == 0) {
            ++valid;
            const json j = load_json(path);
            EXPECT_NO_THROW(job_from_json(j)) << name;
            EXPECT_TRUE(v.errors(j).empty()) << name << "\n" << joined(v.errors(j));
        } else if (name.rfind("job-invalid-", 0) == 0) {
            ++invalid;
            const auto it = expected_pointer.find(name);
            if (it == expected_pointer.end()) {
                ADD_FAILURE() << name << " has no expected pointer in this test";
                continue;
            }
            const json j = load_json(path);
            const bool geometry = name.rfind("job-invalid-geometry-", 0) == 0;
            EXPECT_EQ(v.errors(j).empty(), geometry)
                << name << ": the schema should " << (geometry ? "accept" : "reject")
                << " it\n"
                << joined(v.errors(j));
            try {
                job_from_json(j);
                ADD_FAILURE() << name << " was accepted";
            } catch (const InputError& e) {
                EXPECT_EQ(io::job_pointer(e), it->second) << name << ": " << e.what();
            }
        }
    }
    EXPECT_GE(valid, 3);
    EXPECT_EQ(invalid, static_cast<int>(expected_pointer.size()));
}

// ---- Probes -----------------------------------------------------------------------

json probe_point(double x, double y, double z, double nx = 0, double ny = 0,
                 double nz = 1) {
    return {{"position", {x, y, z}}, {"normal", {nx, ny, nz}}};
}

// lit_floor() with probes on its floor (z = 0, facing +z).
json probe_job() {
    json j = minimal_job();
    j["probes"] = {{"points", {probe_point(0.25, 0.5, 0), probe_point(0.75, 0.25, 0)}}};
    return j;
}

TEST(JobJson, ProbesRoundTrip) {
    json doc = probe_job();
    doc["probes"]["monte_carlo"] = json::object();
    const JobSpec a = job_from_json(doc);
    ASSERT_TRUE(a.probes);
    ASSERT_EQ(a.probes->points.size(), 2u);
    EXPECT_EQ(a.probes->points[1].position, Vec3(0.75, 0.25, 0));
    EXPECT_EQ(a.probes->points[1].normal, Vec3(0, 0, 1));
    ASSERT_TRUE(a.probes->monte_carlo);

    // Normalised: neither samples nor target_stderr given reads as 1024 samples.
    const json written = job_to_json(a);
    EXPECT_EQ(
        written["probes"],
        json({{"points", doc["probes"]["points"]},
              {"monte_carlo", {{"samples", 1024}, {"max_samples", 65536}, {"seed", 1}}}}))
        << written["probes"].dump();
    const JobSpec b = job_from_json(json::parse(written.dump()));
    ASSERT_TRUE(b.probes && b.probes->monte_carlo);
    EXPECT_EQ(b.probes->monte_carlo->samples, 1024);
    EXPECT_EQ(job_to_json(b), written);
    MiniValidator v("job.schema.json");
    EXPECT_TRUE(v.errors(written).empty()) << joined(v.errors(written));

    // target_stderr stays, without samples; max_samples and seed as given.
    doc["probes"]["monte_carlo"] = {
        {"target_stderr", 0.02}, {"max_samples", 4096}, {"seed", 77}};
    const json t = job_to_json(job_from_json(doc));
    EXPECT_EQ(t["probes"]["monte_carlo"],
              json({{"target_stderr", 0.02}, {"max_samples", 4096}, {"seed", 77}}));
    EXPECT_EQ(job_to_json(job_from_json(t)), t);
    EXPECT_TRUE(v.errors(t).empty()) << joined(v.errors(t));

    // Probes without Monte Carlo: no monte_carlo block; no probes: no probes block.
    const json plain = job_to_json(job_from_json(probe_job()));
    EXPECT_EQ(plain["probes"], json({{"points", probe_job()["probes"]["points"]}}));
    EXPECT_FALSE(job_to_json(job_from_json(minimal_job())).contains("probes"));
}

TEST(JobJson, ProbeRefusalsAtTheirPointers) {
    const json j = probe_job();
    json no_points = j;
    no_points["probes"] = json::object();
    expect_rejected(no_points, "/probes", "points");
    expect_rejected(with(j, "/probes/points", 5), "/probes/points", "array");
    json no_normal = j;
    no_normal["probes"]["points"][0].erase("normal");
    expect_rejected(no_normal, "/probes/points/0", "normal");
    expect_rejected(with(j, "/probes/points/0/colour", "red"), "/probes/points/0/colour",
                    "unknown");
    expect_rejected(with(j, "/probes/points/0/position", {0.5, 0.5}),
                    "/probes/points/0/position", "3 numbers");
    expect_rejected(with(j, "/probes/points/1/normal/2", "up"),
                    "/probes/points/1/normal/2", "");
    expect_rejected(
        with(j, "/probes/monte_carlo", {{"samples", 10}, {"target_stderr", 0.1}}),
        "/probes/monte_carlo", "at most one");
    expect_rejected(with(j, "/probes/monte_carlo", {{"samples", 0}}),
                    "/probes/monte_carlo/samples", "0");
    expect_rejected(with(j, "/probes/monte_carlo", {{"target_stderr", 1}}),
                    "/probes/monte_carlo/target_stderr", "1");
    expect_rejected(with(j, "/probes/monte_carlo", {{"max_samples", 0}}),
                    "/probes/monte_carlo/max_samples", "0");
    expect_rejected(with(j, "/probes/monte_carlo", {{"seed", -1}}),
                    "/probes/monte_carlo/seed", "-1");
    expect_rejected(with(j, "/probes/monte_carlo", {{"paths", 10}}),
                    "/probes/monte_carlo/paths", "unknown");
    expect_rejected(with(j, "/probes/extra", 1), "/probes/extra", "unknown");
    // The schema refuses the same documents.
    MiniValidator v("job.schema.json");
    EXPECT_TRUE(v.errors(j).empty()) << joined(v.errors(j));
    EXPECT_FALSE(v.errors(no_points).empty());
    EXPECT_FALSE(v.errors(no_normal).empty());
    EXPECT_FALSE(v.errors(with(j, "/probes/points/0/position", {0.5, 0.5})).empty());
    EXPECT_FALSE(v.errors(with(j, "/probes/monte_carlo",
                               {{"samples", 10}, {"target_stderr", 0.1}}))
                     .empty());
    EXPECT_FALSE(v.errors(with(j, "/probes/monte_carlo", {{"samples", 0}})).empty());
    EXPECT_FALSE(
        v.errors(with(j, "/probes/monte_carlo", {{"target_stderr", 1}})).empty());
}

// Runs `f` and expects InputError("points", pointer, …).
template <typename F>
void expect_points_error(F&& f, const std::string& pointer) {
    try {
        f();
        ADD_FAILURE() << "accepted; expected an error at \"" << pointer << "\"";
    } catch (const InputError& e) {
        EXPECT_EQ(e.context(), "points") << e.what();
        EXPECT_FALSE(e.field()) << e.what();
        EXPECT_EQ(e.pointer(), pointer) << e.what();
    }
}

TEST(JobJson, ProbePointsDocument) {
    const json good = {
        {"points", {probe_point(1, 2, 3, 0, 1, 0), probe_point(-1, 0, 0.5)}}};
    const std::vector<ProbePoint> points = probe_points_from_json(good);
    ASSERT_EQ(points.size(), 2u);
    EXPECT_EQ(points[0].position, Vec3(1, 2, 3));
    EXPECT_EQ(points[0].normal, Vec3(0, 1, 0));
    EXPECT_EQ(points[1].position, Vec3(-1, 0, 0.5));
    EXPECT_EQ(points[1].normal, Vec3(0, 0, 1));

    expect_points_error([] { probe_points_from_json({{"points", 5}}); }, "/points");
    expect_points_error(
        [&] {
            json j = good;
            j["units"] = "m";
            probe_points_from_json(j);
        },
        "/units");
    expect_points_error([] { probe_points_from_json(json::object()); }, "");
    expect_points_error([] { probe_points_from_json(json::array()); }, "");
    expect_points_error(
        [] {
            probe_points_from_json({{"points", {{{"position", {0, 0, 0}}}}}});
        },
        "/points/0");
    expect_points_error(
        [] {
            probe_points_from_json({{"points",
                                     {probe_point(0, 0, 0),
                                      {{"position", {0, 0}}, {"normal", {0, 0, 1}}}}}});
        },
        "/points/1/position");
}

// fig1's floor is y = 0 facing +y; its box stands on x in [0.25, 0.5], z in
// [0.3, 0.55], 0.3 high, under a light on x, z in [0.35, 0.65] at the ceiling. These
// floor points see all of the light.
const std::vector<std::array<double, 3>> kOpenFloor = {
    {0.75, 0, 0.75}, {0.8, 0, 0.2}, {0.5, 0, 0.8}, {0.2, 0, 0.8}};

json fig1_probe_job() {
    json points = json::array();
    for (const auto& p : kOpenFloor)
        points.push_back(probe_point(p[0], p[1], p[2], 0, 1, 0));
    points.push_back(probe_point(0.375, 0.3, 0.425, 0, 1, 0));  // on the box's top
    return {{"scene", "fig1"},
            {"mesh", {{"type", "uniform"}, {"max_edge", 0.25}}},
            {"basis", {{"degree", 1}}},
            {"hemicube", {{"resolution", 16}}},
            {"threads", 1},
            {"probes",
             {{"points", points}, {"monte_carlo", {{"samples", 64}, {"seed", 5}}}}}};
}

int surface_index(const Scene& scene, const std::string& name) {
    for (std::size_t s = 0; s < scene.surfaces.size(); ++s)
        if (scene.surfaces[s].name == name)
            return static_cast<int>(s);
    ADD_FAILURE() << "no surface " << name;
    return -1;
}

double luminance_of(const json& rgb) {
    return 0.2126 * rgb[0].get<double>() + 0.7152 * rgb[1].get<double>() +
           0.0722 * rgb[2].get<double>();
}

TEST(JobJson, ResultOfASolvedJobWithProbes) {
    const JobSpec job = job_from_json(fig1_probe_job());
    ProgressSink progress;
    CancelToken cancel;
    const Result r = solve(job, progress, cancel);
    const json j = result_to_json(r, false);
    MiniValidator v("result.schema.json");
    EXPECT_TRUE(v.errors(j).empty()) << joined(v.errors(j));
    ASSERT_TRUE(j.contains("probes"));
    const json& p = j["probes"];
    const std::size_t n = kOpenFloor.size() + 1;
    EXPECT_EQ(p["surface"].size(), n);
    EXPECT_EQ(p["position"].size(), n);
    EXPECT_EQ(p["radiosity"].size(), n);
    ASSERT_TRUE(p["monte_carlo"].is_object());
    const json& mc = p["monte_carlo"];
    for (const char* key :
         {"radiosity", "standard_error", "standard_error_luminance", "samples"})
        EXPECT_EQ(mc[key].size(), n) << key;
    EXPECT_EQ(mc["samples"], json(std::vector<int>(n, 64)));
    EXPECT_EQ(mc["paths"], static_cast<int>(n) * 64);
    EXPECT_GE(mc["rays"].get<std::int64_t>(), mc["paths"].get<std::int64_t>());
    EXPECT_GE(mc["mean_path_vertices"].get<double>(), 1.0);

    const Scene& scene = job.scene;
    const int floor = surface_index(scene, "floor"),
              top = surface_index(scene, "box-top");
    for (std::size_t i = 0; i < kOpenFloor.size(); ++i) {
        EXPECT_EQ(p["surface"][i], floor) << i;
        EXPECT_EQ(p["position"][i], json(kOpenFloor[i])) << i;
    }
    EXPECT_EQ(p["surface"][n - 1], top);

    // The job's estimates are femrad::probe_monte_carlo's, bit for bit.
    MonteCarloOptions o;
    o.samples = 64;
    o.seed = 5;
    o.threads = 1;
    const ProbeResult alone = probe_monte_carlo(scene, job.probes->points, o, cancel);
    ASSERT_EQ(alone.monte_carlo.size(), n);
    ASSERT_TRUE(r.probes);
    ASSERT_EQ(r.probes->monte_carlo.size(), n);
    for (std::size_t i = 0; i < n; ++i) {
        SCOPED_TRACE("point " + std::to_string(i));
        const PointEstimate &a = r.probes->monte_carlo[i], &b = alone.monte_carlo[i];
        for (int c = 0; c < 3; ++c) {
            EXPECT_EQ(a.radiosity[c], b.radiosity[c]);
            EXPECT_EQ(a.standard_error[c], b.standard_error[c]);
        }
        EXPECT_EQ(a.luminance_standard_error, b.luminance_standard_error);
        EXPECT_EQ(a.samples, b.samples);
        EXPECT_EQ(alone.surface[i], r.probes->surface[i]);
        EXPECT_FALSE(alone.radiosity[i]);  // no solution without a solve
        EXPECT_EQ(mc["radiosity"][i], json(b.radiosity));
    }
    EXPECT_EQ(alone.stats.paths, r.probes->stats.paths);
    EXPECT_EQ(alone.stats.rays, r.probes->stats.rays);

    // The solution agrees with the estimate at the open floor points, against 4096
    // paths per point (a standard error of about 1 %), allowing 3 of those: within
    // 15 %, as this coarse mesh and hemicube leave B̃ up to 11 % from the converged B
    // there (at (0.75, 0, 0.75); a fine solve and 65536 paths agree to 0.5 %).
    o.samples = 4096;
    const ProbeResult fine = probe_monte_carlo(scene, job.probes->points, o, cancel);
    for (std::size_t i = 0; i < kOpenFloor.size(); ++i) {
        SCOPED_TRACE("point " + std::to_string(i));
        ASSERT_TRUE(p["radiosity"][i].is_array());
        const double fe = luminance_of(p["radiosity"][i]);
        const double mcl = luminance_of(json(fine.monte_carlo[i].radiosity));
        const double se = fine.monte_carlo[i].luminance_standard_error;
        EXPECT_GT(mcl, 0.0);
        EXPECT_LT(se, 0.03 * mcl);
        EXPECT_NEAR(fe, mcl, 0.15 * mcl + 3 * se);
        // And the 64-path estimate agrees with the 4096-path one within its noise.
        const double coarse = luminance_of(mc["radiosity"][i]);
        EXPECT_NEAR(coarse, mcl,
                    4 * mc["standard_error_luminance"][i].get<double>() + 3 * se);
    }

    // Without monte_carlo: the solution only, and "monte_carlo": null.
    JobSpec fe_only = job;
    fe_only.probes->monte_carlo.reset();
    const json k = result_to_json(solve(fe_only, progress, cancel), false);
    EXPECT_TRUE(k["probes"]["monte_carlo"].is_null());
    EXPECT_EQ(k["probes"]["radiosity"], p["radiosity"]);
    EXPECT_TRUE(v.errors(k).empty()) << joined(v.errors(k));
}

TEST(JobJson, ProbePointOffEverySurfaceIsRefusedAtItsPointer) {
    json doc = fig1_probe_job();
    doc["probes"]["points"][2] =
        probe_point(0.5, 1.0, 0.5, 0, 1, 0);  // 1 m above the floor
    doc["probes"].erase("monte_carlo");
    // The reader takes any point (where it lies is check()'s, with the scene).
    JobSpec job = job_from_json(doc);
    const auto expect_refused = [](auto&& f, const char* what) {
        try {
            f();
            ADD_FAILURE() << what << " accepted a point on no surface";
        } catch (const InputError& e) {
            EXPECT_EQ(e.context(), "points") << what << ": " << e.what();
            EXPECT_EQ(io::job_pointer(e), "/probes/points/2") << what << ": " << e.what();
            EXPECT_NE(std::string(e.what()).find("no surface"), std::string::npos)
                << e.what();
        }
    };
    expect_refused([&] { (void)check(job); }, "check");
    expect_refused(
        [&] {
            ProgressSink progress;
            CancelToken cancel;
            (void)solve(job, progress, cancel);
        },
        "solve");
    // A point facing away from the floor's front is on no surface's front either.
    job.probes->points[2] = {Vec3(0.7, 0, 0.7), Vec3(0, -1, 0)};
    expect_refused([&] { (void)check(job); }, "check");
    // And the Monte Carlo probe refuses it at the points document's pointer.
    try {
        MonteCarloOptions o;
        o.samples = 1;
        CancelToken cancel;
        (void)probe_monte_carlo(job.scene, job.probes->points, o, cancel);
        ADD_FAILURE() << "probe_monte_carlo accepted a point on no surface";
    } catch (const InputError& e) {
        EXPECT_EQ(e.context(), "points");
        EXPECT_EQ(e.pointer().rfind("/points/2", 0), 0u) << e.what();
    }
}

}  // namespace
}  // namespace femrad::io
