// femrad::io — job JSON ⇄ femrad::JobSpec, and femrad::Result → result JSON. The
// accepted job is exactly schema/job.schema.json and the written result is
// schema/result.schema.json; docs/jobs.md gives every field, its default and range.
#include "femrad/io/job_json.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <initializer_list>
#include <limits>
#include <map>
#include <optional>
#include <string_view>
#include <utility>

#include "femrad/discontinuity.hpp"
#include "femrad/error.hpp"
#include "femrad/hemicube.hpp"
#include "femrad/io/mesh_json.hpp"
#include "femrad/io/obj_import.hpp"
#include "femrad/io/scene_json.hpp"
#include "femrad/mesher.hpp"
#include "femrad/metrics.hpp"
#include "femrad/montecarlo.hpp"
#include "femrad/names.hpp"
#include "femrad/quadrature.hpp"

#include "json_util.hpp"

namespace femrad::io {
namespace {

using nlohmann::json;
using Pointer = json::json_pointer;

// Enumerations are written and read by their engine names (femrad/names.hpp); the
// schema's enums are held to them (JobJson.TheFieldTableIsTheSchema).
template <NamedEnum E>
std::string name_of(E value) {
    return to_string(value);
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

template <NamedEnum E>
E read_enum(const json& j, const Pointer& p) {
    const std::string s = kReader.read_string(j, p);
    if (const std::optional<E> e = from_string<E>(s))
        return *e;
    std::string list;
    for (const auto& [value, name] : names(E{}))
        list += (list.empty() ? "\"" : ", \"") + std::string(name) + "\"";
    fail(p, "\"" + s + "\" is not one of " + list);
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

// A field's value, held to the engine's rule for it (femrad::check_value: the ranges
// live there, not here).
std::int64_t read_int64(const json& j, const Pointer& p, JobField field) {
    const std::int64_t i = read_integer(j, p);
    check_value(field, i);
    return i;
}
int read_int(const json& j, const Pointer& p, JobField field) {
    return static_cast<int>(read_int64(j, p, field));  // every int field's range fits
}
std::uint64_t read_seed(const json& j, const Pointer& p, JobField field) {
    return static_cast<std::uint64_t>(read_int64(j, p, field));
}
double read_real(const json& j, const Pointer& p, JobField field) {
    const double x = kReader.read_number(j, p);
    check_value(field, x);
    return x;
}

// A list of probe points, [{"position": [x, y, z], "normal": [nx, ny, nz]}, ...], read
// by `reader` (its document's context) at `at`.
std::vector<ProbePoint> read_probe_points(const json& list, const Pointer& at,
                                          const detail::JsonReader& reader) {
    if (!list.is_array())
        reader.fail(at, "expected an array of points, got " + what(list));
    if (list.size() > static_cast<std::size_t>(kMaxProbePoints))
        reader.fail(at, std::to_string(list.size()) + " points are more than " +
                            std::to_string(kMaxProbePoints));
    const auto triple = [&](const json& j, const Pointer& p) {
        if (!j.is_array() || j.size() != 3)
            reader.fail(p, "expected an array of 3 numbers, got " + what(j));
        return Vec3(reader.read_number(j[0], p / 0), reader.read_number(j[1], p / 1),
                    reader.read_number(j[2], p / 2));
    };
    std::vector<ProbePoint> out;
    out.reserve(list.size());
    for (std::size_t i = 0; i < list.size(); ++i) {
        const Pointer p = at / i;
        const json& item = list[i];
        reader.require_object(item, p);
        for (const auto& [key, value] : item.items())
            if (key != "position" && key != "normal")
                reader.fail(p / key, "unknown field \"" + key + "\"");
        for (const char* key : {"position", "normal"})
            if (!item.contains(key))
                reader.fail(p, "missing required field \"" + std::string(key) + "\"");
        out.push_back({triple(item.at("position"), p / "position"),
                       triple(item.at("normal"), p / "normal")});
    }
    return out;
}

json points_to_json(const std::vector<ProbePoint>& points) {
    json out = json::array();
    for (const ProbePoint& p : points)
        out.push_back({{"position", {p.position.x, p.position.y, p.position.z}},
                       {"normal", {p.normal.x, p.normal.y, p.normal.z}}});
    return out;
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

// The "import" block beside a model (docs/jobs.md, "Models").
ObjImportOptions read_import(const json& j, const Pointer& p) {
    require_object(j, p);
    ObjImportOptions o;
    for (const auto& [key, value] : j.items()) {
        const Pointer at = p / key;
        if (key == "planarity") {
            if (value.is_string() && value.get<std::string>() == "refuse") {
                o.refuse_non_planar = true;
                continue;
            }
            if (!value.is_number())
                fail(at, "expected a number ≥ 0 or \"refuse\", got " + what(value));
            o.planarity = kReader.read_number(value, at);
            if (!(o.planarity >= 0.0))
                fail(at, value.dump() + " is not a number ≥ 0");
        } else if (key == "unit") {
            o.unit = kReader.read_number(value, at);
            if (!(o.unit > 0.0))
                fail(at, value.dump() + " is not a positive number");
        } else if (key == "emission") {
            const std::string v = kReader.read_string(value, at);
            if (v == "radiance")
                o.emission = ObjImportOptions::Emission::kRadiance;
            else if (v == "radiosity")
                o.emission = ObjImportOptions::Emission::kRadiosity;
            else
                fail(at, "\"" + v + "\" is not one of \"radiance\", \"radiosity\"");
        } else if (key == "ambient_as_emission" || key == "merge_coplanar") {
            if (!value.is_boolean())
                fail(at, "expected true or false, got " + what(value));
            (key == "merge_coplanar" ? o.merge_coplanar : o.ambient_as_emission) =
                value.get<bool>();
        } else {
            fail(at, "unknown field \"" + key + "\"");
        }
    }
    return o;
}

// A model given with the job: its OBJ text and MTL texts (an upload), or, where the
// reader may open files, its path.
Scene read_model(const json& j, const Pointer& p, const JobReadOptions& options,
                 std::vector<SceneWarning>* found) {
    for (const auto& [key, value] : j.items())
        if (key != "obj" && key != "file" && key != "name" && key != "mtl" &&
            key != "import")
            fail(p / key, "unknown field \"" + key + "\" of a model");
    if (j.contains("obj") == j.contains("file"))
        fail(p,
             "a model gives exactly one of \"obj\" (its text) and \"file\" (its path)");
    const ObjImportOptions import = j.contains("import")
                                        ? read_import(j.at("import"), p / "import")
                                        : ObjImportOptions{};
    if (j.contains("file")) {
        const std::string file = kReader.read_string(j.at("file"), p / "file");
        if (!options.base_dir)
            fail(p / "file",
                 "this reader opens no files: give the model's text as \"obj\" (and its "
                 "MTL files as \"mtl\")");
        if (j.contains("name") || j.contains("mtl"))
            fail(p,
                 "\"name\" and \"mtl\" go with \"obj\"; a file's MTL files are read "
                 "beside it");
        const std::string path =
            (std::filesystem::path(*options.base_dir) / file).string();
        return load_scene_file(path, import, found);
    }
    const std::string text = kReader.read_string(j.at("obj"), p / "obj");
    const std::string name =
        j.contains("name") ? kReader.read_string(j.at("name"), p / "name") : "model.obj";
    std::map<std::string, std::string> mtl;
    if (j.contains("mtl")) {
        const json& m = j.at("mtl");
        require_object(m, p / "mtl");
        for (const auto& [file, content] : m.items())
            mtl[file] = kReader.read_string(content, p / "mtl" / file);
    }
    return import_obj_text(name, text, mtl, import, found);
}

Scene read_scene(const json& j, const Pointer& p, std::vector<std::string>* warnings,
                 const JobReadOptions& options) {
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
        if (options.base_dir) {
            try {
                Scene scene = load_scene_file(
                    (std::filesystem::path(*options.base_dir) / name).string(), {},
                    &found);
                append_scene_warnings(found, "", warnings);
                return scene;
            } catch (const InputError& e) {
                throw InputError("job", scene_pointer(e.pointer()), e.reason());
            }
        }
        fail(p, "\"" + name + "\" is not a built-in scene (built-in scenes: " + names +
                    "); a job sent here cannot name a file: give the scene inline, or a "
                    "model as {\"obj\": its text}");
    }
    if (!j.is_object())
        fail(p,
             "expected a built-in scene name, a scene object or a model, got " + what(j));
    try {
        Scene scene = j.contains("obj") || j.contains("file")
                          ? read_model(j, p, options, &found)
                          : scene_from_json(j, &found);
        append_scene_warnings(found, "", warnings);
        return scene;
    } catch (const InputError& e) {
        if (e.context() != "scene")
            throw;
        throw InputError("job", scene_pointer(e.pointer()), e.reason());
    }
}

// Whether a job measures anything, so that its document has an "error" block.
bool measuring(const JobSpec& job) {
    return job.error.reference != ErrorSpec::Reference::kNone ||
           job.error.residual_points > 0 || job.error.monte_carlo.has_value();
}
// The Monte Carlo block's options, when the job has one.
const MonteCarloOptions* monte_carlo(const JobSpec& job) {
    return job.error.monte_carlo ? &job.error.monte_carlo->options : nullptr;
}
const MonteCarloOptions* probe_monte_carlo(const JobSpec& job) {
    return job.probes && job.probes->monte_carlo ? &*job.probes->monte_carlo : nullptr;
}
MonteCarloOptions& monte_carlo(JobSpec& job) {
    if (!job.error.monte_carlo)
        job.error.monte_carlo.emplace();
    return job.error.monte_carlo->options;
}
bool is_adaptive_field(JobField f) {
    return f >= JobField::kAdaptiveStart && f <= JobField::kAdaptiveIndicatorResolution;
}
bool adaptive(const JobSpec& job) {
    return job.mesh_type == MeshType::kAdaptive;
}
bool has_recipe(const JobSpec& job) {
    return job.error.reference == ErrorSpec::Reference::kRecipe;
}
json recipe_precision(const ReferenceRecipe& r) {
    if (r.method != Method::kGalerkin)
        return nullptr;
    return r.precision > 0 ? r.precision : default_precision(r.degree);
}
json recipe_target(const ReferenceRecipe& r) {
    if (r.max_edge > 0.0)
        return nullptr;
    return r.target_elements > 0 ? r.target_elements : kDefaultReferenceElements;
}

// The job document, one row per member: where it sits (an RFC 6901 pointer; its
// parents are objects), the engine's field, how a value is read into a JobSpec and how
// the JobSpec's value is written back (null: left out). This table is the only list of
// the job's fields in the io layer: the reader refuses any key that is not in it (or a
// parent of one), the writer writes what it lists, and a refusal from the engine is
// placed by its field (job_pointer). An object's row reads the object before its
// members (null: it only has to be one). "/scene" is read apart, last.
struct FieldRow {
    std::string_view pointer;
    std::optional<JobField> field;  // none: an object that is no field of its own
    void (*read)(const json&, const Pointer&, JobSpec&);
    json (*write)(const JobSpec&);
};

using J = const json&;
using P = const Pointer&;
using S = const JobSpec&;
json none(S) {
    return nullptr;
}

const FieldRow
    kFields
        [] =
            {
                {"", JobField::kJob, nullptr, none},
                {"/mesh", JobField::kMesh, nullptr, none},
                {"/mesh/type", JobField::kMeshType,
                 [](J j, P p, JobSpec& s) { s.mesh_type = read_enum<MeshType>(j, p); },
                 [](S s) -> json { return name_of(s.mesh_type); }},
                {"/mesh/max_edge", JobField::kMaxEdge,
                 [](J j, P p, JobSpec& s) {
                     s.max_edge = read_real(j, p, JobField::kMaxEdge);
                 },
                 [](S s) -> json {
                     return s.max_edge > 0.0 ? json(s.max_edge) : json(nullptr);
                 }},
                {"/mesh/target_elements", JobField::kTargetElements,
                 [](J j, P p, JobSpec& s) {
                     s.target_elements = read_int64(j, p, JobField::kTargetElements);
                 },
                 [](S s) -> json {
                     return s.target_elements > 0 ? json(s.target_elements)
                                                  : json(nullptr);
                 }},
                // An adaptive mesh's refinement (AdaptiveOptions); written for an
                // adaptive job only, and refused in the mesh block of any other
                // (job_from_json).
                {"/mesh/start", JobField::kAdaptiveStart,
                 [](J j, P p, JobSpec& s) {
                     s.adaptive.start = read_enum<MeshType>(j, p);
                 },
                 [](S s) -> json {
                     return adaptive(s) ? json(name_of(s.adaptive.start)) : json(nullptr);
                 }},
                {"/mesh/target_error", JobField::kAdaptiveTargetError,
                 [](J j, P p, JobSpec& s) {
                     s.adaptive.target_error =
                         read_real(j, p, JobField::kAdaptiveTargetError);
                 },
                 [](S s) -> json {
                     return adaptive(s) ? json(s.adaptive.target_error) : json(nullptr);
                 }},
                {"/mesh/max_nodes", JobField::kAdaptiveMaxNodes,
                 [](J j, P p, JobSpec& s) {
                     s.adaptive.max_nodes = read_int64(j, p, JobField::kAdaptiveMaxNodes);
                 },
                 [](S s) -> json {
                     return adaptive(s) ? json(s.adaptive.max_nodes) : json(nullptr);
                 }},
                {"/mesh/max_rounds", JobField::kAdaptiveMaxRounds,
                 [](J j, P p, JobSpec& s) {
                     s.adaptive.max_rounds = read_int(j, p, JobField::kAdaptiveMaxRounds);
                 },
                 [](S s) -> json {
                     return adaptive(s) ? json(s.adaptive.max_rounds) : json(nullptr);
                 }},
                {"/mesh/fraction", JobField::kAdaptiveFraction,
                 [](J j, P p, JobSpec& s) {
                     s.adaptive.fraction = read_real(j, p, JobField::kAdaptiveFraction);
                 },
                 [](S s) -> json {
                     return adaptive(s) ? json(s.adaptive.fraction) : json(nullptr);
                 }},
                {"/mesh/indicator_points", JobField::kAdaptiveIndicatorPoints,
                 [](J j, P p, JobSpec& s) {
                     s.adaptive.indicator_points =
                         read_int(j, p, JobField::kAdaptiveIndicatorPoints);
                 },
                 [](S s) -> json {
                     return adaptive(s) ? json(s.adaptive.indicator_points)
                                        : json(nullptr);
                 }},
                {"/mesh/time_budget", JobField::kAdaptiveTimeBudget,
                 [](J j, P p, JobSpec& s) {
                     s.adaptive.time_budget =
                         read_real(j, p, JobField::kAdaptiveTimeBudget);
                 },
                 [](S s) -> json {
                     return adaptive(s) && s.adaptive.time_budget > 0.0
                                ? json(s.adaptive.time_budget)
                                : json(nullptr);
                 }},
                {"/mesh/min_growth", JobField::kAdaptiveMinGrowth,
                 [](J j, P p, JobSpec& s) {
                     s.adaptive.min_growth =
                         read_real(j, p, JobField::kAdaptiveMinGrowth);
                 },
                 [](S s) -> json {
                     return adaptive(s) && s.adaptive.min_growth > 0.0
                                ? json(s.adaptive.min_growth)
                                : json(nullptr);
                 }},
                {"/mesh/indicator_resolution", JobField::kAdaptiveIndicatorResolution,
                 [](J j, P p, JobSpec& s) {
                     s.adaptive.indicator_resolution =
                         read_int(j, p, JobField::kAdaptiveIndicatorResolution);
                 },
                 [](S s) -> json {
                     return adaptive(s) && s.adaptive.indicator_resolution > 0
                                ? json(s.adaptive.indicator_resolution)
                                : json(nullptr);
                 }},
                {"/mesh/reuse", JobField::kAdaptiveReuse,
                 [](J j, P p, JobSpec& s) {
                     if (!j.is_boolean())
                         kReader.fail(p, "expected true or false, got " + what(j));
                     s.adaptive.reuse = j.get<bool>();
                 },
                 [](S s) -> json {
                     return adaptive(s) ? json(s.adaptive.reuse) : json(nullptr);
                 }},
                {"/basis", std::nullopt, nullptr, none},
                {"/basis/degree", JobField::kDegree,
                 [](J j, P p, JobSpec& s) {
                     s.degree = read_int(j, p, JobField::kDegree);
                 },
                 [](S s) -> json { return s.degree; }},
                {"/method", JobField::kMethod,
                 [](J j, P p, JobSpec& s) { s.method = read_enum<Method>(j, p); },
                 [](S s) -> json { return name_of(s.method); }},
                {"/precision", JobField::kPrecision,
                 [](J j, P p, JobSpec& s) {
                     s.precision = read_int(j, p, JobField::kPrecision);
                 },
                 [](S s) -> json {
                     return s.method == Method::kGalerkin ? json(galerkin_precision(s))
                                                          : json(nullptr);
                 }},
                {"/form_factors", JobField::kKernel,
                 [](J j, P p, JobSpec& s) {
                     s.form_factors.kernel = read_enum<FormFactorKernel>(j, p);
                 },
                 [](S s) -> json { return name_of(s.form_factors.kernel); }},
                {"/hemicube", std::nullopt, nullptr, none},
                {"/hemicube/resolution", JobField::kResolution,
                 [](J j, P p, JobSpec& s) {
                     s.form_factors.resolution = read_int(j, p, JobField::kResolution);
                 },
                 [](S s) -> json { return s.form_factors.resolution; }},
                {"/hemicube/rotation", JobField::kRotation,
                 [](J j, P p, JobSpec& s) {
                     s.form_factors.rotation = read_enum<HemicubeRotation>(j, p);
                 },
                 [](S s) -> json { return name_of(s.form_factors.rotation); }},
                {"/hemicube/cells", JobField::kCells,
                 [](J j, P p, JobSpec& s) {
                     s.form_factors.cells = read_enum<CellFormFactors>(j, p);
                 },
                 [](S s) -> json { return name_of(s.form_factors.cells); }},
                {"/hemicube/kernel", JobField::kHemicubeKernel,
                 [](J j, P p, JobSpec& s) {
                     s.form_factors.hemicube_kernel = read_enum<HemicubeKernel>(j, p);
                 },
                 [](S s) -> json { return name_of(s.form_factors.hemicube_kernel); }},
                {"/solver", JobField::kSolver, nullptr, none},
                {"/solver/kind", JobField::kSolverKind,
                 [](J j, P p, JobSpec& s) {
                     s.solver.kind = read_enum<SolverKind>(j, p);
                 },
                 [](S s) -> json { return name_of(s.solver.kind); }},
                {"/solver/tolerance", JobField::kTolerance,
                 [](J j, P p, JobSpec& s) {
                     s.solver.tolerance = read_real(j, p, JobField::kTolerance);
                 },
                 [](S s) -> json { return s.solver.tolerance; }},
                {"/solver/max_iterations", JobField::kMaxIterations,
                 [](J j, P p, JobSpec& s) {
                     s.solver.max_iterations = read_int(j, p, JobField::kMaxIterations);
                 },
                 [](S s) -> json { return s.solver.max_iterations; }},
                {"/solver/k_values", JobField::kKValues,
                 [](J j, P p, JobSpec& s) {
                     s.solver.k_values = read_enum<KValues>(j, p);
                 },
                 [](S s) -> json { return name_of(s.solver.k_values); }},
                {"/threads", JobField::kThreads,
                 [](J j, P p, JobSpec& s) {
                     s.form_factors.threads = read_int(j, p, JobField::kThreads);
                 },
                 [](S s) -> json { return s.form_factors.threads; }},
                {"/seed", JobField::kSeed,
                 [](J j, P p, JobSpec& s) { s.seed = read_seed(j, p, JobField::kSeed); },
                 [](S s) -> json { return s.seed; }},
                // An error block asks for what ErrorSpec::measuring() gives unless it
                // says otherwise.
                {"/error", JobField::kError,
                 [](J j, P p, JobSpec& s) {
                     require_object(j, p);
                     s.error = ErrorSpec::measuring();
                 },
                 none},
                {"/error/reference", JobField::kReference,
                 [](J j, P p, JobSpec& s) {
                     if (j.is_object()) {
                         s.error.reference = ErrorSpec::Reference::kRecipe;
                         return;
                     }
                     if (!j.is_string())
                         fail(p, "expected \"auto\", \"none\" or a recipe object, got " +
                                     what(j));
                     const std::string v = j.get<std::string>();
                     if (v == "auto")
                         s.error.reference = ErrorSpec::Reference::kAuto;
                     else if (v == "none")
                         s.error.reference = ErrorSpec::Reference::kNone;
                     else
                         fail(p, "\"" + v +
                                     "\" is not one of \"auto\", \"none\" or a recipe "
                                     "object");
                 },
                 [](S s) -> json {
                     if (!measuring(s) || has_recipe(s))
                         return nullptr;
                     return s.error.reference == ErrorSpec::Reference::kAuto ? "auto"
                                                                             : "none";
                 }},
                {"/error/reference/mesh", JobField::kReferenceMeshType,
                 [](J j, P p, JobSpec& s) {
                     s.error.recipe.mesh_type = read_enum<MeshType>(j, p);
                 },
                 [](S s) -> json {
                     return has_recipe(s) ? json(name_of(s.error.recipe.mesh_type))
                                          : json(nullptr);
                 }},
                {"/error/reference/degree", JobField::kReferenceDegree,
                 [](J j, P p, JobSpec& s) {
                     s.error.recipe.degree = read_int(j, p, JobField::kReferenceDegree);
                 },
                 [](S s) -> json {
                     return has_recipe(s) ? json(s.error.recipe.degree) : json(nullptr);
                 }},
                {"/error/reference/method", JobField::kReferenceMethod,
                 [](J j, P p, JobSpec& s) {
                     s.error.recipe.method = read_enum<Method>(j, p);
                 },
                 [](S s) -> json {
                     return has_recipe(s) ? json(name_of(s.error.recipe.method))
                                          : json(nullptr);
                 }},
                {"/error/reference/precision", JobField::kReferencePrecision,
                 [](J j, P p, JobSpec& s) {
                     s.error.recipe.precision =
                         read_int(j, p, JobField::kReferencePrecision);
                 },
                 [](S s) -> json {
                     return has_recipe(s) ? recipe_precision(s.error.recipe) : nullptr;
                 }},
                {"/error/reference/max_edge", JobField::kReferenceMaxEdge,
                 [](J j, P p, JobSpec& s) {
                     s.error.recipe.max_edge =
                         read_real(j, p, JobField::kReferenceMaxEdge);
                 },
                 [](S s) -> json {
                     return has_recipe(s) && s.error.recipe.max_edge > 0.0
                                ? json(s.error.recipe.max_edge)
                                : json(nullptr);
                 }},
                {"/error/reference/target_elements", JobField::kReferenceTargetElements,
                 [](J j, P p, JobSpec& s) {
                     s.error.recipe.target_elements =
                         read_int64(j, p, JobField::kReferenceTargetElements);
                 },
                 [](S s) -> json {
                     return has_recipe(s) ? recipe_target(s.error.recipe) : nullptr;
                 }},
                {"/error/reference/resolution", JobField::kReferenceResolution,
                 [](J j, P p, JobSpec& s) {
                     s.error.recipe.resolution =
                         read_int(j, p, JobField::kReferenceResolution);
                 },
                 [](S s) -> json {
                     return has_recipe(s) ? json(s.error.recipe.resolution)
                                          : json(nullptr);
                 }},
                {"/error/reference/solves", JobField::kReferenceSolves,
                 [](J j, P p, JobSpec& s) {
                     s.error.recipe.solves = read_int(j, p, JobField::kReferenceSolves);
                 },
                 [](S s) -> json {
                     return has_recipe(s) ? json(s.error.recipe.solves) : json(nullptr);
                 }},
                {"/error/reference/seed", JobField::kReferenceSeed,
                 [](J j, P p, JobSpec& s) {
                     s.error.recipe.seed = read_seed(j, p, JobField::kReferenceSeed);
                 },
                 [](S s) -> json {
                     return has_recipe(s) ? json(s.error.recipe.seed) : json(nullptr);
                 }},
                {"/error/sample_spacing", JobField::kSampleSpacing,
                 [](J j, P p, JobSpec& s) {
                     s.error.sampling.spacing = read_real(j, p, JobField::kSampleSpacing);
                 },
                 [](S s) -> json {
                     return measuring(s) && s.error.sampling.spacing > 0.0
                                ? json(s.error.sampling.spacing)
                                : json(nullptr);
                 }},
                {"/error/sampling", JobField::kSamplePattern,
                 [](J j, P p, JobSpec& s) {
                     s.error.sampling.pattern = read_enum<SamplePattern>(j, p);
                 },
                 [](S s) -> json {
                     return measuring(s) ? json(name_of(s.error.sampling.pattern))
                                         : json(nullptr);
                 }},
                {"/error/residual", std::nullopt, nullptr, none},
                {"/error/residual/points", JobField::kResidualPoints,
                 [](J j, P p, JobSpec& s) {
                     s.error.residual_points = read_int(j, p, JobField::kResidualPoints);
                 },
                 [](S s) -> json {
                     return measuring(s) ? json(s.error.residual_points) : json(nullptr);
                 }},
                {"/error/residual/resolution", JobField::kResidualResolution,
                 [](J j, P p, JobSpec& s) {
                     s.error.residual_resolution =
                         read_int(j, p, JobField::kResidualResolution);
                 },
                 [](S s) -> json {
                     return measuring(s) ? json(s.error.residual_resolution)
                                         : json(nullptr);
                 }},
                // B at given points: the solution's, and the Monte Carlo estimate's
                // (docs/metrics.md).
                {"/probes", JobField::kProbes,
                 [](J j, P p, JobSpec& s) {
                     require_object(j, p);
                     if (!j.contains("points"))
                         fail(p, "missing required field \"points\"");
                     s.probes.emplace();
                 },
                 none},
                {"/probes/points", JobField::kProbePoints,
                 [](J j, P p, JobSpec& s) {
                     s.probes->points = read_probe_points(j, p, kReader);
                 },
                 [](S s) -> json {
                     return s.probes ? points_to_json(s.probes->points) : json(nullptr);
                 }},
                {"/probes/monte_carlo", JobField::kProbeMonteCarlo,
                 [](J j, P p, JobSpec& s) {
                     require_object(j, p);
                     s.probes->monte_carlo.emplace();
                 },
                 none},
                {"/probes/monte_carlo/samples", JobField::kProbeSamples,
                 [](J j, P p, JobSpec& s) {
                     s.probes->monte_carlo->samples =
                         read_int64(j, p, JobField::kProbeSamples);
                 },
                 [](S s) -> json {
                     const MonteCarloOptions* o = probe_monte_carlo(s);
                     if (!o || o->target_stderr > 0.0)
                         return nullptr;
                     return o->samples > 0 ? o->samples : kDefaultMonteCarloSamples;
                 }},
                {"/probes/monte_carlo/target_stderr", JobField::kProbeTargetStderr,
                 [](J j, P p, JobSpec& s) {
                     s.probes->monte_carlo->target_stderr =
                         read_real(j, p, JobField::kProbeTargetStderr);
                 },
                 [](S s) -> json {
                     const MonteCarloOptions* o = probe_monte_carlo(s);
                     return o && o->target_stderr > 0.0 ? json(o->target_stderr)
                                                        : json(nullptr);
                 }},
                {"/probes/monte_carlo/max_samples", JobField::kProbeMaxSamples,
                 [](J j, P p, JobSpec& s) {
                     s.probes->monte_carlo->max_samples =
                         read_int64(j, p, JobField::kProbeMaxSamples);
                 },
                 [](S s) -> json {
                     const MonteCarloOptions* o = probe_monte_carlo(s);
                     return o ? json(o->max_samples) : json(nullptr);
                 }},
                {"/probes/monte_carlo/seed", JobField::kProbeSeed,
                 [](J j, P p, JobSpec& s) {
                     s.probes->monte_carlo->seed = read_seed(j, p, JobField::kProbeSeed);
                 },
                 [](S s) -> json {
                     const MonteCarloOptions* o = probe_monte_carlo(s);
                     return o ? json(o->seed) : json(nullptr);
                 }},
                // EQ 10 against the Monte Carlo ground truth, beside the reference
                // (docs/metrics.md).
                {
                    "/error/monte_carlo", JobField::kMonteCarlo,
                    [](J j, P p, JobSpec& s) {
                        require_object(j, p);
                        s.error.monte_carlo.emplace();
                    },
                    none},
                {"/error/monte_carlo/points", JobField::kMonteCarloPoints,
                 [](J j, P p, JobSpec& s) {
                     (void)monte_carlo(s);
                     s.error.monte_carlo->points =
                         read_int(j, p, JobField::kMonteCarloPoints);
                 },
                 [](S s) -> json {
                     return s.error.monte_carlo ? json(s.error.monte_carlo->points)
                                                : json(nullptr);
                 }},
                {"/error/monte_carlo/samples", JobField::kMonteCarloSamples,
                 [](J j, P p, JobSpec& s) {
                     monte_carlo(s).samples =
                         read_int64(j, p, JobField::kMonteCarloSamples);
                 },
                 [](S s) -> json {
                     const MonteCarloOptions* o = monte_carlo(s);
                     if (!o || o->target_stderr > 0.0)
                         return nullptr;
                     return o->samples > 0 ? o->samples : kDefaultMonteCarloSamples;
                 }},
                {"/error/monte_carlo/target_stderr", JobField::kMonteCarloTargetStderr,
                 [](J j, P p, JobSpec& s) {
                     monte_carlo(s).target_stderr =
                         read_real(j, p, JobField::kMonteCarloTargetStderr);
                 },
                 [](S s) -> json {
                     const MonteCarloOptions* o = monte_carlo(s);
                     return o && o->target_stderr > 0.0 ? json(o->target_stderr)
                                                        : json(nullptr);
                 }},
                {"/error/monte_carlo/max_samples", JobField::kMonteCarloMaxSamples,
                 [](J j, P p, JobSpec& s) {
                     monte_carlo(s).max_samples =
                         read_int64(j, p, JobField::kMonteCarloMaxSamples);
                 },
                 [](S s) -> json {
                     const MonteCarloOptions* o = monte_carlo(s);
                     return o ? json(o->max_samples) : json(nullptr);
                 }},
                {"/error/monte_carlo/seed", JobField::kMonteCarloSeed,
                 [](J j, P p, JobSpec& s) {
                     monte_carlo(s).seed = read_seed(j, p, JobField::kMonteCarloSeed);
                 },
                 [](S s) -> json {
                     const MonteCarloOptions* o = monte_carlo(s);
                     return o ? json(o->seed) : json(nullptr);
                 }},
};

const FieldRow* row_at(std::string_view pointer) {
    for (const FieldRow& row : kFields)
        if (row.pointer == pointer)
            return &row;
    return nullptr;
}

// Whether some row sits inside the object at `pointer`.
bool has_members(std::string_view pointer) {
    for (const FieldRow& row : kFields)
        if (row.pointer.size() > pointer.size() &&
            row.pointer.substr(0, pointer.size()) == pointer &&
            row.pointer[pointer.size()] == '/')
            return true;
    return false;
}

// Reads the members of the object `obj` at `p` by the table, refusing any key it does
// not list.
void read_members(const json& obj, const Pointer& p, JobSpec& job) {
    require_object(obj, p);
    for (const auto& [key, value] : obj.items()) {
        const Pointer at = p / key;
        const std::string pointer = at.to_string();
        if (pointer == "/scene")
            continue;
        const FieldRow* row = row_at(pointer);
        const bool object = has_members(pointer);
        if (!row)
            fail(at, "unknown field \"" + key + "\"");
        if (row->read)
            row->read(value, at, job);
        if (object && (!row->read || value.is_object()))
            read_members(value, at, job);
    }
}

// The job's document, written by the table; `root` is the pointer of the subtree
// wanted ("" for the whole job).
json write_fields(const JobSpec& job, std::string_view root) {
    json out = json::object();
    for (const FieldRow& row : kFields) {
        if (row.pointer.substr(0, root.size()) != root ||
            row.pointer.size() == root.size())
            continue;
        json value = row.write(job);
        if (!value.is_null())
            out[Pointer(std::string(row.pointer.substr(root.size())))] = std::move(value);
    }
    return out;
}

}  // namespace

std::string job_pointer(JobField field) {
    for (const FieldRow& row : kFields)
        if (row.field && *row.field == field)
            return std::string(row.pointer);
    throw InternalError("job: field " + std::string(name(field)) + " has no pointer");
}

std::string job_pointer(const InputError& e) {
    if (e.field())
        return job_pointer(*e.field());
    if (e.context() == "scene")
        return scene_pointer(e.pointer());
    if (e.context() ==
        "points")  // a probe point: "/points/3" is the job's /probes/points/3
        return "/probes" + e.pointer();
    return e.pointer();
}

std::string describe(const InputError& e) {
    if (!e.field())
        return e.what();
    const std::string pointer = job_pointer(e);
    return "job: " + (pointer.empty() ? std::string("/") : pointer) + ": " + e.reason();
}

std::string warning_text(const Warning& w) {
    std::string pointer;
    if (w.field)
        pointer = job_pointer(*w.field);
    else if (!w.scene_pointer.empty())
        pointer = scene_pointer(w.scene_pointer);
    else
        pointer = "/" + w.result_member;  // the result document's member of that name
    return (pointer.empty() ? std::string("/") : pointer) + ": " + w.message;
}

void prepend_warnings(json& result, const std::vector<std::string>& warnings) {
    json& listed = result["warnings"];
    json merged = json::array();
    for (const std::string& w : warnings)
        if (std::find(listed.begin(), listed.end(), w) == listed.end() &&
            std::find(merged.begin(), merged.end(), w) == merged.end())
            merged.push_back(w);
    for (json& w : listed)
        merged.push_back(std::move(w));
    listed = std::move(merged);
}

std::vector<std::string> job_document_pointers() {
    std::vector<std::string> out;
    for (const FieldRow& row : kFields)
        out.emplace_back(row.pointer);
    return out;
}

json recipe_to_json(const ReferenceRecipe& r) {
    JobSpec job;
    job.error = ErrorSpec::measuring();
    job.error.reference = ErrorSpec::Reference::kRecipe;
    job.error.recipe = r;
    return write_fields(job, "/error/reference");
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

JobSpec job_from_json(const json& j, std::vector<std::string>* warnings,
                      const JobReadOptions& options) {
    const Pointer root;
    require_object(j, root);
    if (!j.contains("scene"))
        fail(root, "missing required field \"scene\"");
    JobSpec job;
    read_members(j, root, job);
    job.form_factors.seed = job.seed;
    // The refinement's fields (the table's adaptive rows) belong to an adaptive mesh.
    if (job.mesh_type != MeshType::kAdaptive)
        for (const FieldRow& row : kFields)
            if (row.field && is_adaptive_field(*row.field)) {
                const Pointer at{std::string(row.pointer)};
                if (j.contains(at))
                    fail(at, "applies only to \"type\": \"adaptive\" (the mesh is \"" +
                                 name_of(job.mesh_type) + "\")");
            }
    // Every field alone and together, before the scene is read and validated.
    check_parameters(job);
    job.scene = read_scene(j.at("scene"), root / "scene", warnings, options);
    return job;
}

json job_to_json(const JobSpec& job) {
    json j = write_fields(job, "");
    j["scene"] = scene_to_json(job.scene);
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

// The Monte Carlo estimates of a probe: B, its standard error per channel and for the
// luminance, and the paths of each point; the totals.
json monte_carlo_estimates_to_json(const ProbeResult& pr) {
    json radiosity = json::array(), se = json::array(), se_lum = json::array(),
         samples = json::array();
    for (const PointEstimate& e : pr.monte_carlo) {
        radiosity.push_back(rgb(e.radiosity));
        se.push_back(rgb(e.standard_error));
        se_lum.push_back(num(e.luminance_standard_error));
        samples.push_back(e.samples);
    }
    return {{"radiosity", std::move(radiosity)},
            {"standard_error", std::move(se)},
            {"standard_error_luminance", std::move(se_lum)},
            {"samples", std::move(samples)},
            {"paths", pr.stats.paths},
            {"rays", pr.stats.rays},
            {"mean_path_vertices", num(pr.stats.mean_path_vertices)},
            {"seconds", num(pr.stats.seconds)}};
}

json monte_carlo_error_to_json(const MonteCarloError& e) {
    json surfaces = json::array();
    for (const MonteCarloSurfaceError& s : e.surfaces)
        surfaces.push_back(
            {{"surface", s.surface},
             {"name", s.name},
             {"points", s.points},
             {"rms_abs_luminance", num(s.rms_abs_luminance)},
             {"rms_ref_luminance", num(s.rms_ref_luminance)},
             {"rms_rel_luminance", num(s.rms_rel_luminance)},
             {"uncertainty_rel_luminance", num(s.uncertainty_rel_luminance)}});
    const auto channels = [&](double MonteCarloChannelError::*member) {
        return rgb({e.channel[0].*member, e.channel[1].*member, e.channel[2].*member});
    };
    return {{"points", e.points},
            {"skipped", e.skipped},
            {"paths", e.paths},
            {"mean_samples", num(e.mean_samples)},
            {"seconds", num(e.seconds)},
            {"cache", e.origin},
            {"rms_abs", channels(&MonteCarloChannelError::rms_abs)},
            {"rms_abs_luminance", num(e.luminance.rms_abs)},
            {"rms_ref", channels(&MonteCarloChannelError::rms_ref)},
            {"rms_ref_luminance", num(e.luminance.rms_ref)},
            {"rms_rel_luminance", num(e.rms_rel_luminance)},
            {"log10_rel_luminance", log10_or_null(e.rms_rel_luminance)},
            {"uncertainty_rel_luminance", num(e.uncertainty_rel_luminance)},
            {"squared_abs_luminance", num(e.luminance.rms_abs_squared)},
            {"squared_abs_luminance_stderr", num(e.luminance.stderr_squared)},
            {"noise", channels(&MonteCarloChannelError::noise)},
            {"noise_luminance", num(e.luminance.noise)},
            {"max_abs",
             {{"value", num(e.max_abs_luminance)},
              {"surface", e.max_surface},
              {"position", vec3(e.max_position)}}},
            {"surfaces", surfaces}};
}

json probes_to_json(const ProbeResult& pr) {
    json surface = json::array(), position = json::array(), radiosity = json::array();
    for (std::size_t i = 0; i < pr.surface.size(); ++i) {
        surface.push_back(pr.surface[i]);
        position.push_back(vec3(pr.position[i]));
        radiosity.push_back(pr.radiosity[i] ? rgb(*pr.radiosity[i]) : json(nullptr));
    }
    json out = {{"surface", std::move(surface)},
                {"position", std::move(position)},
                {"radiosity", std::move(radiosity)},
                {"monte_carlo", nullptr}};
    if (!pr.monte_carlo.empty())
        out["monte_carlo"] = monte_carlo_estimates_to_json(pr);
    return out;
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
                         {"pattern", name_of(e.pattern)},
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
    if (m.monte_carlo)
        j["monte_carlo"] = monte_carlo_error_to_json(*m.monte_carlo);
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

// The rounds of an adaptive job, why it stopped, where B̃ is negative, and (with the
// mesh) each element's indicator.
json adaptive_to_json(const AdaptiveReport& a, bool include_mesh) {
    json rounds = json::array();
    for (const AdaptiveRound& r : a.rounds)
        rounds.push_back({{"elements", r.elements},
                          {"nodes", r.nodes},
                          {"hemicubes", r.hemicubes},
                          {"indicator_hemicubes", r.indicator_hemicubes},
                          {"replayed", r.replayed},
                          {"indicator_replayed", r.indicator_replayed},
                          {"indicator", num(r.indicator)},
                          {"indicator_rel", num(r.indicator_rel)},
                          {"log10_indicator_rel", log10_or_null(r.indicator_rel)},
                          {"marked", r.marked},
                          {"solve_s", num(r.solve_s)},
                          {"indicator_s", num(r.indicator_s)},
                          {"error_rel_luminance", optional_num(r.error_rel)},
                          {"monte_carlo_rel_luminance", optional_num(r.monte_carlo_rel)},
                          {"monte_carlo_uncertainty_rel_luminance",
                           optional_num(r.monte_carlo_rel_uncertainty)}});
    const Undershoot& u = a.undershoot;
    json j = {{"rounds", std::move(rounds)},
              {"stop", a.stop},
              {"undershoot",
               {{"points", u.points},
                {"negative", u.negative},
                {"lowest", num(u.lowest)},
                {"lowest_rel", num(u.lowest_rel)},
                {"surface", u.negative > 0 ? json(u.surface) : json(nullptr)},
                {"position", u.negative > 0 ? vec3(u.position) : json(nullptr)}}}};
    if (include_mesh)
        j["indicator"] = doubles(a.indicator);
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

    json warnings = json::array();
    for (const Warning& w : r.warnings)
        warnings.push_back(warning_text(w));

    json channels = json::array();
    for (const ChannelReport& c : r.solver.channels)
        channels.push_back(channel_to_json(c));

    const Counts& k = r.counts;
    const Timings& t = r.timings;
    const Energy& e = r.energy;
    json j = {
        {"scene", r.scene_name},
        {"method", name_of(r.method)},
        {"degree", r.degree},
        {"precision", r.precision},
        {"hemicube_kernel",
         r.hemicube_kernel ? json(name_of(*r.hemicube_kernel)) : json(nullptr)},
        {"nodes", std::move(nodes)},
        {"counts",
         {{"elements", k.elements},
          {"nodes", k.nodes},
          {"hemicubes", k.hemicubes},
          {"k_nonzeros", k.k_nonzeros},
          {"k_bytes", k.k_bytes},
          {"k_value_bytes", k.k_value_bytes}}},
        {"timings",
         {{"mesh_s", num(t.mesh_s)},
          {"form_factors_s", num(t.form_factors_s)},
          {"assembly_s", num(t.assembly_s)},
          {"solve_s", num(t.solve_s)},
          {"adapt_s", num(t.adapt_s)},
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
        {"warnings", warnings},
    };
    if (r.metrics)
        j["metrics"] = metrics_to_json(*r.metrics);
    if (r.probes)
        j["probes"] = probes_to_json(*r.probes);
    if (r.adaptive)
        j["adaptive"] = adaptive_to_json(*r.adaptive, include_mesh);
    if (r.cluster)
        j["cluster"] = {{"processes", r.cluster->processes},
                        {"rows", r.cluster->rows},
                        {"hemicubes", r.cluster->hemicubes},
                        {"k_bytes", r.cluster->k_bytes},
                        {"form_factors_s", r.cluster->form_factors_s}};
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

std::vector<ProbePoint> probe_points_from_json(const json& doc) {
    static const detail::JsonReader reader("points");
    reader.require_object(doc, Pointer());
    for (const auto& [key, value] : doc.items())
        if (key != "points")
            reader.fail(Pointer() / key, "unknown field \"" + key + "\"");
    if (!doc.contains("points"))
        reader.fail(Pointer(), "missing required field \"points\"");
    return read_probe_points(doc.at("points"), Pointer() / "points", reader);
}

json probe_to_json(const std::vector<ProbePoint>& points, const ProbeResult& pr) {
    const bool monte_carlo = !pr.monte_carlo.empty();
    json located = json::array();
    for (std::size_t i = 0; i < points.size(); ++i)
        located.push_back({{"position", vec3(points[i].position)},
                           {"normal", vec3(points[i].normal)},
                           {"surface", pr.surface[i]},
                           {"on_surface", vec3(pr.position[i])}});
    json out = {{"source", monte_carlo ? "monte-carlo" : "finite-element"},
                {"points", std::move(located)}};
    if (monte_carlo) {
        json mc = monte_carlo_estimates_to_json(pr);
        out["radiosity"] = std::move(mc["radiosity"]);
        out["standard_error"] = std::move(mc["standard_error"]);
        out["standard_error_luminance"] = std::move(mc["standard_error_luminance"]);
        out["samples"] = std::move(mc["samples"]);
        out["stats"] = {{"paths", mc["paths"]},
                        {"rays", mc["rays"]},
                        {"mean_path_vertices", mc["mean_path_vertices"]},
                        {"seconds", mc["seconds"]}};
    } else {
        json radiosity = json::array(), se = json::array();
        for (const std::optional<Rgb>& b : pr.radiosity) {
            radiosity.push_back(b ? rgb(*b) : json(nullptr));
            se.push_back(nullptr);
        }
        out["radiosity"] = std::move(radiosity);
        out["standard_error"] = std::move(se);
    }
    return out;
}

}  // namespace femrad::io
