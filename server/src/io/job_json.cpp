// femrad::io — job JSON ⇄ femrad::JobSpec, and femrad::Result → result JSON. The
// accepted job is exactly schema/job.schema.json and the written result is
// schema/result.schema.json; docs/jobs.md gives every field, its default and range.
#include "femrad/io/job_json.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <initializer_list>
#include <limits>
#include <string_view>
#include <utility>

#include "femrad/discontinuity.hpp"
#include "femrad/error.hpp"
#include "femrad/hemicube.hpp"
#include "femrad/io/mesh_json.hpp"
#include "femrad/io/scene_json.hpp"
#include "femrad/mesher.hpp"
#include "femrad/metrics.hpp"
#include "femrad/quadrature.hpp"

#include "json_util.hpp"

namespace femrad::io {
namespace {

using nlohmann::json;
using Pointer = json::json_pointer;

// Limits of the job document that the engine does not define itself (docs/jobs.md).
constexpr int kMaxThreads = 1024;           // a guard against absurd requests
constexpr int kMaxIterations = 10'000'000;  // per channel
constexpr std::int64_t kMaxSeed = (std::int64_t{1} << 53) - 1;  // exact in a double

// The names written in job and result documents. Kept here rather than taken from
// femrad::to_string so that the document format does not follow engine wording.
template <typename T>
using Name = std::pair<std::string_view, T>;

constexpr Name<Method> kMethods[] = {{"collocation", Method::kCollocation},
                                     {"galerkin", Method::kGalerkin}};
constexpr Name<MeshType> kMeshTypes[] = {{"uniform", MeshType::kUniform},
                                         {"discontinuity", MeshType::kDiscontinuity}};
constexpr Name<FormFactorKernel> kKernels[] = {{"hemicube", FormFactorKernel::kHemicube},
                                               {"analytic", FormFactorKernel::kAnalytic}};
constexpr Name<HemicubeRotation> kRotations[] = {{"random", HemicubeRotation::kRandom},
                                                 {"none", HemicubeRotation::kNone}};
constexpr Name<CellFormFactors> kCells[] = {{"exact", CellFormFactors::kExact},
                                            {"midpoint", CellFormFactors::kMidpoint}};
constexpr Name<SamplePattern> kPatterns[] = {{"centred", SamplePattern::kCentred},
                                             {"jittered", SamplePattern::kJittered}};
constexpr int kMaxResidualPoints = 1'000'000;
constexpr int kMaxReferenceSolves = 64;
constexpr Name<SolverKind> kSolverKinds[] = {
    {"auto", SolverKind::kAuto},
    {"gauss-seidel", SolverKind::kGaussSeidel},
    {"mass-iteration", SolverKind::kMassIteration},
    {"bicgstab", SolverKind::kBiCGStab}};

template <typename T, std::size_t N>
std::string name_of(const Name<T> (&table)[N], T value) {
    for (const auto& [name, v] : table)
        if (v == value)
            return std::string(name);
    throw InternalError("job: enumerator " + std::to_string(static_cast<int>(value)) +
                        " has no name");
}

// The Galerkin degree of precision when a job gives none [TM93, §5.3]: the thesis'
// optimum, 1 for p = 0, 1 and 4 for p = 2, 3.
int default_precision(int degree) {
    return degree >= 2 ? 4 : 1;
}

const detail::JsonReader kReader("job");

[[noreturn]] void fail(const Pointer& p, const std::string& reason) {
    kReader.fail(p, reason);
}

std::string what(const json& j) {
    return detail::json_kind(j);
}

void require_object(const json& j, const Pointer& p) {
    kReader.require_object(j, p);
}

// Rejects any key of `obj` not in `allowed`. Fields planned for later versions get a
// reason that says so.
void check_fields(const json& obj, const Pointer& p,
                  std::initializer_list<std::string_view> allowed) {
    for (const auto& [key, value] : obj.items()) {
        if (std::find(allowed.begin(), allowed.end(), key) != allowed.end())
            continue;
        fail(p / key, "unknown field \"" + key + "\"");
    }
}

std::string read_string(const json& j, const Pointer& p) {
    return kReader.read_string(j, p);
}

template <typename T, std::size_t N>
T read_enum(const json& j, const Pointer& p, const Name<T> (&table)[N]) {
    const std::string s = read_string(j, p);
    std::string names;
    for (const auto& [name, value] : table) {
        if (name == s)
            return value;
        names += (names.empty() ? "\"" : ", \"") + std::string(name) + "\"";
    }
    fail(p, "\"" + s + "\" is not one of " + names);
}

double read_number(const json& j, const Pointer& p) {
    return kReader.read_number(j, p);
}

// An integer as JSON Schema counts one: any number with no fractional part.
std::int64_t read_integer(const json& j, const Pointer& p) {
    if (j.is_number_unsigned()) {
        const auto u = j.get<std::uint64_t>();
        if (u > static_cast<std::uint64_t>(std::numeric_limits<std::int64_t>::max()))
            fail(p, j.dump() + " is out of range");
        return static_cast<std::int64_t>(u);
    }
    if (j.is_number_integer())
        return j.get<std::int64_t>();
    if (j.is_number_float()) {
        const double x = j.get<double>();
        if (!std::isfinite(x) || std::floor(x) != x)
            fail(p, "expected an integer, got " + j.dump());
        // 2^63 exactly: the first double beyond the int64 range.
        if (std::abs(x) >= 9223372036854775808.0)
            fail(p, j.dump() + " is out of range");
        return static_cast<std::int64_t>(x);
    }
    fail(p, "expected an integer, got " + what(j));
}

std::int64_t read_integer_in(const json& j, const Pointer& p, std::int64_t lo,
                             std::int64_t hi) {
    const std::int64_t i = read_integer(j, p);
    if (i < lo || i > hi)
        fail(p, j.dump() + " is not in [" + std::to_string(lo) + ", " +
                    std::to_string(hi) + "]");
    return i;
}

int read_int_in(const json& j, const Pointer& p, int lo, int hi) {
    return static_cast<int>(read_integer_in(j, p, lo, hi));
}

// A hemicube resolution N: even, in [kMinHemicubeResolution, kMaxHemicubeResolution].
int read_resolution(const json& j, const Pointer& p) {
    const std::int64_t n = read_integer(j, p);
    if (n < kMinHemicubeResolution || n > kMaxHemicubeResolution || n % 2 != 0)
        fail(p, j.dump() + " is not an even number in [" +
                    std::to_string(kMinHemicubeResolution) + ", " +
                    std::to_string(kMaxHemicubeResolution) + "]");
    return static_cast<int>(n);
}

// "/scene" + a pointer into the scene document.
std::string scene_pointer(const std::string& pointer) {
    return "/scene" + pointer;
}

void append_scene_warnings(const std::vector<SceneWarning>& found,
                           const std::string& prefix, std::vector<std::string>* out) {
    if (!out)
        return;
    for (const SceneWarning& w : found)
        out->push_back(prefix + scene_pointer(w.pointer) + ": " + w.message);
}

Scene read_scene(const json& j, const Pointer& p, std::vector<std::string>* warnings) {
    std::vector<SceneWarning> found;
    if (j.is_string()) {
        const std::string name = j.get<std::string>();
        std::string names;
        for (const BuiltinSceneInfo& info : builtin_scenes()) {
            if (info.name == name) {
                // Only ever called with a built-in name, so never opens a file.
                Scene scene = resolve_scene(name, &found);
                append_scene_warnings(found,
                                      "built-in scene \"" + name + "\": ", warnings);
                return scene;
            }
            names += (names.empty() ? "" : ", ") + info.name;
        }
        fail(p, "\"" + name + "\" is not a built-in scene (built-in scenes: " + names +
                    "); a job cannot name a file: give the scene inline");
    }
    if (!j.is_object())
        fail(p, "expected a built-in scene name or a scene object, got " + what(j));
    try {
        Scene scene = scene_from_json(j, &found);
        append_scene_warnings(found, "", warnings);
        return scene;
    } catch (const InputError& e) {
        throw InputError("job", scene_pointer(e.pointer()), e.reason());
    }
}

void read_mesh(const json& j, const Pointer& p, JobSpec& job) {
    require_object(j, p);
    check_fields(j, p, {"type", "max_edge", "target_elements"});
    if (j.contains("type")) {
        job.mesh_type = read_enum(j.at("type"), p / "type", kMeshTypes);
    }
    if (j.contains("max_edge") && j.contains("target_elements"))
        fail(p, "give at most one of \"max_edge\" and \"target_elements\"");
    if (j.contains("max_edge")) {
        const Pointer ep = p / "max_edge";
        job.max_edge = read_number(j.at("max_edge"), ep);
        if (!(job.max_edge > 0.0))
            fail(ep, j.at("max_edge").dump() + " is not a positive number");
    }
    if (j.contains("target_elements"))
        job.target_elements =
            read_integer_in(j.at("target_elements"), p / "target_elements", 1,
                            UniformMeshOptions{}.max_elements);
}

void read_hemicube(const json& j, const Pointer& p, FormFactorOptions& ff) {
    require_object(j, p);
    check_fields(j, p, {"resolution", "rotation", "cells"});
    if (j.contains("resolution"))
        ff.resolution = read_resolution(j.at("resolution"), p / "resolution");
    if (j.contains("rotation"))
        ff.rotation = read_enum(j.at("rotation"), p / "rotation", kRotations);
    if (j.contains("cells"))
        ff.cells = read_enum(j.at("cells"), p / "cells", kCells);
}

void read_solver(const json& j, const Pointer& p, SolverOptions& solver) {
    require_object(j, p);
    check_fields(j, p, {"kind", "tolerance", "max_iterations"});
    if (j.contains("kind"))
        solver.kind = read_enum(j.at("kind"), p / "kind", kSolverKinds);
    if (j.contains("tolerance")) {
        const Pointer tp = p / "tolerance";
        solver.tolerance = read_number(j.at("tolerance"), tp);
        if (!(solver.tolerance > 0.0 && solver.tolerance < 1.0))
            fail(tp, j.at("tolerance").dump() + " is not in (0, 1)");
    }
    if (j.contains("max_iterations"))
        solver.max_iterations =
            read_int_in(j.at("max_iterations"), p / "max_iterations", 1, kMaxIterations);
}

void read_recipe(const json& j, const Pointer& p, ReferenceRecipe& r) {
    require_object(j, p);
    check_fields(j, p,
                 {"mesh", "degree", "method", "precision", "max_edge", "target_elements",
                  "resolution", "solves", "seed"});
    if (j.contains("mesh"))
        r.mesh_type = read_enum(j.at("mesh"), p / "mesh", kMeshTypes);
    if (j.contains("degree"))
        r.degree = read_int_in(j.at("degree"), p / "degree", 0, kMaxDegree);
    if (j.contains("method"))
        r.method = read_enum(j.at("method"), p / "method", kMethods);
    if (j.contains("precision")) {
        r.precision = read_int_in(j.at("precision"), p / "precision",
                                  kMinQuadratureDegree, kMaxQuadratureDegree);
        if (r.method != Method::kGalerkin)
            fail(p / "precision", "precision applies only to method \"galerkin\"");
    }
    if (j.contains("max_edge") && j.contains("target_elements"))
        fail(p, "give at most one of \"max_edge\" and \"target_elements\"");
    if (j.contains("max_edge")) {
        r.max_edge = read_number(j.at("max_edge"), p / "max_edge");
        if (!(r.max_edge > 0.0))
            fail(p / "max_edge", j.at("max_edge").dump() + " is not a positive number");
    }
    if (j.contains("target_elements"))
        r.target_elements =
            read_integer_in(j.at("target_elements"), p / "target_elements", 1,
                            UniformMeshOptions{}.max_elements);
    if (j.contains("resolution"))
        r.resolution = read_resolution(j.at("resolution"), p / "resolution");
    if (j.contains("solves"))
        r.solves = read_int_in(j.at("solves"), p / "solves", 1, kMaxReferenceSolves);
    if (j.contains("seed"))
        r.seed = static_cast<std::uint64_t>(
            read_integer_in(j.at("seed"), p / "seed", 0, kMaxSeed));
}

// The "error" block: an error block asks for the EQ 10 error against the default
// reference and for the residual estimate unless it says otherwise.
void read_error(const json& j, const Pointer& p, ErrorSpec& e) {
    require_object(j, p);
    check_fields(j, p, {"reference", "sample_spacing", "sampling", "residual"});
    e.reference = ErrorSpec::Reference::kAuto;
    e.residual_points = 300;
    if (j.contains("reference")) {
        const json& r = j.at("reference");
        const Pointer rp = p / "reference";
        if (r.is_string()) {
            const std::string s = r.get<std::string>();
            if (s == "auto")
                e.reference = ErrorSpec::Reference::kAuto;
            else if (s == "none")
                e.reference = ErrorSpec::Reference::kNone;
            else
                fail(rp,
                     "\"" + s + "\" is not one of \"auto\", \"none\" or a recipe object");
        } else if (r.is_object()) {
            e.reference = ErrorSpec::Reference::kRecipe;
            read_recipe(r, rp, e.recipe);
        } else {
            fail(rp, "expected \"auto\", \"none\" or a recipe object, got " + what(r));
        }
    }
    if (j.contains("sample_spacing")) {
        const Pointer sp = p / "sample_spacing";
        e.sampling.spacing = read_number(j.at("sample_spacing"), sp);
        if (!(e.sampling.spacing > 0.0))
            fail(sp, j.at("sample_spacing").dump() + " is not a positive number");
    }
    if (j.contains("sampling"))
        e.sampling.pattern = read_enum(j.at("sampling"), p / "sampling", kPatterns);
    if (j.contains("residual")) {
        const json& r = j.at("residual");
        const Pointer rp = p / "residual";
        require_object(r, rp);
        check_fields(r, rp, {"points", "resolution"});
        if (r.contains("points"))
            e.residual_points =
                read_int_in(r.at("points"), rp / "points", 0, kMaxResidualPoints);
        if (r.contains("resolution"))
            e.residual_resolution =
                read_resolution(r.at("resolution"), rp / "resolution");
    }
}

}  // namespace

json recipe_to_json(const ReferenceRecipe& r) {
    json j = {{"mesh", name_of(kMeshTypes, r.mesh_type)},
              {"degree", r.degree},
              {"method", name_of(kMethods, r.method)},
              {"resolution", r.resolution},
              {"solves", r.solves},
              {"seed", r.seed}};
    if (r.method == Method::kGalerkin)
        j["precision"] = r.precision > 0 ? r.precision : default_precision(r.degree);
    if (r.max_edge > 0.0)
        j["max_edge"] = r.max_edge;
    else
        j["target_elements"] =
            r.target_elements > 0 ? r.target_elements : kDefaultReferenceElements;
    return j;
}

namespace {

// A double, or null when it is not finite (JSON has no NaN or infinity).
json num(double x) {
    return std::isfinite(x) ? json(x) : json(nullptr);
}

json rgb(const Rgb& c) {
    return json::array({num(c[0]), num(c[1]), num(c[2])});
}

json vec3(const Vec3& v) {
    return json::array({num(v.x), num(v.y), num(v.z)});
}

json doubles(const std::vector<double>& xs) {
    json out = json::array();
    for (double x : xs)
        out.push_back(num(x));
    return out;
}

json channel_to_json(const ChannelReport& c) {
    return {{"solver", c.solver},          {"converged", c.converged},
            {"reason", c.reason},          {"iterations", c.iterations},
            {"residual", num(c.residual)}, {"history", doubles(c.history)},
            {"attempts", c.attempts}};
}

}  // namespace

JobSpec job_from_json(const json& j, std::vector<std::string>* warnings) {
    const Pointer root;
    require_object(j, root);
    check_fields(j, root,
                 {"scene", "mesh", "basis", "method", "hemicube", "form_factors",
                  "precision", "solver", "threads", "seed", "error"});
    if (!j.contains("scene"))
        fail(root, "missing required field \"scene\"");

    JobSpec job;
    if (j.contains("mesh"))
        read_mesh(j.at("mesh"), root / "mesh", job);
    if (j.contains("basis")) {
        const Pointer bp = root / "basis";
        const json& b = j.at("basis");
        require_object(b, bp);
        check_fields(b, bp, {"degree"});
        if (b.contains("degree"))
            job.degree = read_int_in(b.at("degree"), bp / "degree", 0, kMaxDegree);
    }
    if (j.contains("method"))
        job.method = read_enum(j.at("method"), root / "method", kMethods);
    if (j.contains("hemicube"))
        read_hemicube(j.at("hemicube"), root / "hemicube", job.form_factors);
    if (j.contains("form_factors"))
        job.form_factors.kernel =
            read_enum(j.at("form_factors"), root / "form_factors", kKernels);
    if (j.contains("precision")) {
        const Pointer pp = root / "precision";
        job.precision = read_int_in(j.at("precision"), pp, kMinQuadratureDegree,
                                    kMaxQuadratureDegree);
        if (job.method != Method::kGalerkin)
            fail(pp,
                 "precision applies only to method \"galerkin\"; collocation "
                 "integrates nothing");
    }
    if (j.contains("solver"))
        read_solver(j.at("solver"), root / "solver", job.solver);
    if (j.contains("threads"))
        job.form_factors.threads =
            read_int_in(j.at("threads"), root / "threads", 0, kMaxThreads);
    if (j.contains("seed")) {
        job.seed = static_cast<std::uint64_t>(
            read_integer_in(j.at("seed"), root / "seed", 0, kMaxSeed));
    }
    job.form_factors.seed = job.seed;
    if (j.contains("error"))
        read_error(j.at("error"), root / "error", job.error);

    // Last, so that every cheap field is checked before the scene is validated.
    job.scene = read_scene(j.at("scene"), root / "scene", warnings);
    return job;
}

json job_to_json(const JobSpec& job) {
    json mesh = {{"type", name_of(kMeshTypes, job.mesh_type)}};
    if (job.max_edge > 0.0)
        mesh["max_edge"] = job.max_edge;
    if (job.target_elements > 0)
        mesh["target_elements"] = job.target_elements;
    const FormFactorOptions& ff = job.form_factors;
    json j = {
        {"scene", scene_to_json(job.scene)},
        {"mesh", std::move(mesh)},
        {"basis", {{"degree", job.degree}}},
        {"method", name_of(kMethods, job.method)},
        {"hemicube",
         {{"resolution", ff.resolution},
          {"rotation", name_of(kRotations, ff.rotation)},
          {"cells", name_of(kCells, ff.cells)}}},
        {"form_factors", name_of(kKernels, ff.kernel)},
        {"solver",
         {{"kind", name_of(kSolverKinds, job.solver.kind)},
          {"tolerance", job.solver.tolerance},
          {"max_iterations", job.solver.max_iterations}}},
        {"threads", ff.threads},
        {"seed", job.seed},
    };
    if (job.method == Method::kGalerkin)
        j["precision"] =
            job.precision > 0 ? job.precision : default_precision(job.degree);
    const ErrorSpec& e = job.error;
    if (e.reference != ErrorSpec::Reference::kNone || e.residual_points > 0) {
        json err = {
            {"sampling", name_of(kPatterns, e.sampling.pattern)},
            {"residual",
             {{"points", e.residual_points}, {"resolution", e.residual_resolution}}}};
        if (e.reference == ErrorSpec::Reference::kNone)
            err["reference"] = "none";
        else if (e.reference == ErrorSpec::Reference::kAuto)
            err["reference"] = "auto";
        else
            err["reference"] = recipe_to_json(e.recipe);
        if (e.sampling.spacing > 0.0)
            err["sample_spacing"] = e.sampling.spacing;
        j["error"] = std::move(err);
    }
    return j;
}

namespace {

json log10_or_null(double x) {
    return x > 0.0 ? json(std::log10(x)) : json(nullptr);
}

json log10_rgb(const Rgb& c) {
    return json::array({log10_or_null(c[0]), log10_or_null(c[1]), log10_or_null(c[2])});
}

json optional_num(const std::optional<double>& x) {
    return x ? num(*x) : json(nullptr);
}

json metrics_to_json(const Metrics& m) {
    json j = {{"seconds", num(m.seconds)}};
    if (m.error) {
        const ErrorMetrics& e = *m.error;
        json ref = {
            {"recipe", recipe_to_json(m.recipe)}, {"cache", m.reference_origin},
            {"mesh", m.reference_mesh_type},      {"nodes", m.reference_nodes},
            {"solves", m.recipe.solves},          {"seconds", num(m.reference_seconds)}};
        if (m.uncertainty) {
            const ReferenceUncertainty& u = *m.uncertainty;
            ref["uncertainty"] = {
                {"spread_abs", rgb(u.spread_abs)},
                {"spread_abs_luminance", num(u.spread_abs_luminance)},
                {"rms_abs", u.uncertainty_abs ? rgb(*u.uncertainty_abs) : json(nullptr)},
                {"rms_abs_luminance", optional_num(u.uncertainty_abs_luminance)},
                {"rms_rel_luminance", optional_num(u.uncertainty_rel_luminance)},
                {"log10_rel_luminance", u.uncertainty_rel_luminance
                                            ? log10_or_null(*u.uncertainty_rel_luminance)
                                            : json(nullptr)}};
        }
        j["reference"] = std::move(ref);
        j["sampling"] = {{"spacing", num(e.spacing)},
                         {"pattern", name_of(kPatterns, e.pattern)},
                         {"samples", e.samples},
                         {"skipped", e.skipped}};
        j["rms_abs"] = rgb(e.rms_abs);
        j["rms_abs_luminance"] = num(e.rms_abs_luminance);
        j["rms_ref"] = rgb(e.rms_ref);
        j["rms_ref_luminance"] = num(e.rms_ref_luminance);
        j["rms_rel"] = rgb(e.rms_rel);
        j["rms_rel_luminance"] = num(e.rms_rel_luminance);
        j["log10_abs"] = log10_rgb(e.rms_abs);
        j["log10_abs_luminance"] = log10_or_null(e.rms_abs_luminance);
        j["log10_rel"] = log10_rgb(e.rms_rel);
        j["log10_rel_luminance"] = log10_or_null(e.rms_rel_luminance);
        static const char* kChannel[] = {"r", "g", "b"};
        j["max_abs"] = {{"value", num(e.max_abs)},
                        {"channel", kChannel[e.max_channel]},
                        {"surface", e.max_surface},
                        {"surface_name", e.max_surface_name},
                        {"position", vec3(e.max_position)}};
        json surfaces = json::array();
        for (const SurfaceError& s : e.surfaces)
            surfaces.push_back({{"surface", s.surface},
                                {"name", s.name},
                                {"samples", s.samples},
                                {"rms_abs", rgb(s.rms_abs)},
                                {"rms_abs_luminance", num(s.rms_abs_luminance)},
                                {"rms_rel_luminance", num(s.rms_rel_luminance)}});
        j["surfaces"] = std::move(surfaces);
    }
    if (m.residual) {
        const ResidualEstimate& r = *m.residual;
        j["residual"] = {{"points", r.points},
                         {"resolution", r.resolution},
                         {"rms_abs", rgb(r.rms_abs)},
                         {"rms_abs_luminance", num(r.rms_abs_luminance)},
                         {"rms_rel_luminance", num(r.rms_rel_luminance)},
                         {"log10_rel_luminance", log10_or_null(r.rms_rel_luminance)},
                         {"mean_abs", rgb(r.mean_abs)},
                         {"mean_abs_luminance", num(r.mean_abs_luminance)},
                         {"mean_rel_luminance", num(r.mean_rel_luminance)},
                         {"mean_rel_stderr", num(r.mean_rel_stderr)}};
    }
    return j;
}

}  // namespace

json result_to_json(const Result& r, bool include_mesh) {
    json nodes = json::object();
    {
        json radiosity = json::array();
        for (const NodeResult& n : r.nodes)
            radiosity.push_back(rgb(n.radiosity));
        if (include_mesh) {
            json position = json::array(), surface = json::array();
            for (const NodeResult& n : r.nodes) {
                position.push_back(vec3(n.position));
                surface.push_back(n.surface);
            }
            nodes["position"] = std::move(position);
            nodes["surface"] = std::move(surface);
        }
        nodes["radiosity"] = std::move(radiosity);
    }

    json channels = json::array();
    for (const ChannelReport& c : r.solver.channels)
        channels.push_back(channel_to_json(c));

    const Counts& k = r.counts;
    const Timings& t = r.timings;
    const Energy& e = r.energy;
    json j = {
        {"scene", r.scene_name},
        {"method", name_of(kMethods, r.method)},
        {"degree", r.degree},
        {"precision", r.precision},
        {"nodes", std::move(nodes)},
        {"counts",
         {{"elements", k.elements},
          {"nodes", k.nodes},
          {"hemicubes", k.hemicubes},
          {"k_nonzeros", k.k_nonzeros},
          {"k_bytes", k.k_bytes}}},
        {"timings",
         {{"mesh_s", num(t.mesh_s)},
          {"form_factors_s", num(t.form_factors_s)},
          {"assembly_s", num(t.assembly_s)},
          {"solve_s", num(t.solve_s)},
          {"total_s", num(t.total_s)}}},
        {"solver",
         {{"name", r.solver.name},
          {"converged", r.solver.converged},
          {"iterations", r.solver.iterations},
          {"residual", num(r.solver.residual)},
          {"channels", std::move(channels)}}},
        {"energy",
         {{"emitted", rgb(e.emitted)},
          {"absorbed", rgb(e.absorbed)},
          {"escaped", rgb(e.escaped)},
          {"imbalance", rgb(e.imbalance)}}},
        {"warnings", r.warnings},
    };
    if (r.metrics)
        j["metrics"] = metrics_to_json(*r.metrics);
    if (r.mesh.discontinuity)
        j["discontinuity"] = discontinuity_to_json(*r.mesh.discontinuity);

    if (include_mesh) {
        const Mesh& m = r.mesh;
        json surface = json::array(), vertices = json::array(), ids = json::array();
        for (int el = 0; el < static_cast<int>(m.elements.size()); ++el) {
            const Element& elem = m.elements[el];
            surface.push_back(elem.surface);
            vertices.push_back(
                json::array({vec3(elem.vertices[0]), vec3(elem.vertices[1]),
                             vec3(elem.vertices[2])}));
            const auto local = m.element_nodes(el);
            ids.push_back(std::vector<int>(local.begin(), local.end()));
        }
        j["elements"] = {{"degree", m.degree},
                         {"max_edge", num(m.max_edge)},
                         {"surface", std::move(surface)},
                         {"vertices", std::move(vertices)},
                         {"nodes", std::move(ids)}};
    }
    return j;
}

}  // namespace femrad::io
