// femrad — EQ 10 error metric, reference solutions and the EQ 4 residual estimate
// [TM93, §5.1; docs/equations.md, "EQ 10: error metric", "EQ 4: residual"].
#include <femrad/error.hpp>
#include <femrad/formfactor.hpp>
#include <femrad/locate.hpp>
#include <femrad/mesher.hpp>
#include <femrad/metrics.hpp>
#include <femrad/montecarlo.hpp>

#include "random.hpp"

#include <glm/geometric.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>

namespace femrad {

Metrics::Metrics() = default;
Metrics::~Metrics() = default;
Metrics::Metrics(Metrics&&) noexcept = default;
Metrics& Metrics::operator=(Metrics&&) noexcept = default;
Metrics::Metrics(const Metrics& o)
    : error(o.error ? std::make_unique<ErrorMetrics>(*o.error) : nullptr),
      recipe(o.recipe),
      reference_mesh_type(o.reference_mesh_type),
      reference_nodes(o.reference_nodes),
      reference_origin(o.reference_origin),
      reference_seconds(o.reference_seconds),
      uncertainty(o.uncertainty ? std::make_unique<ReferenceUncertainty>(*o.uncertainty)
                                : nullptr),
      residual(o.residual ? std::make_unique<ResidualEstimate>(*o.residual) : nullptr),
      monte_carlo(o.monte_carlo ? std::make_unique<MonteCarloError>(*o.monte_carlo)
                                : nullptr),
      seconds(o.seconds) {}
Metrics& Metrics::operator=(const Metrics& o) {
    if (this != &o)
        *this = Metrics(o);
    return *this;
}

namespace {

using detail::SplitMix64;

// Even–odd point-in-polygon test in the plane.
bool inside(const std::vector<std::array<double, 2>>& poly, double x, double y) {
    bool in = false;
    for (size_t i = 0, j = poly.size() - 1; i < poly.size(); j = i++) {
        const auto& a = poly[i];
        const auto& b = poly[j];
        if ((a[1] > y) != (b[1] > y) &&
            x < (b[0] - a[0]) * (y - a[1]) / (b[1] - a[1]) + a[0])
            in = !in;
    }
    return in;
}

// Within `tolerance` of an edge of the polygon.
bool on_boundary(const std::vector<std::array<double, 2>>& poly, double x, double y,
                 double tolerance) {
    for (size_t i = 0, j = poly.size() - 1; i < poly.size(); j = i++) {
        const double ex = poly[i][0] - poly[j][0], ey = poly[i][1] - poly[j][1];
        const double px = x - poly[j][0], py = y - poly[j][1];
        const double len2 = ex * ex + ey * ey;
        const double t =
            len2 > 0.0 ? std::clamp((px * ex + py * ey) / len2, 0.0, 1.0) : 0.0;
        const double dx = px - t * ex, dy = py - t * ey;
        if (std::hypot(dx, dy) <= tolerance)
            return true;
    }
    return false;
}

double safe_ratio(double num, double den) {
    return den > 0.0 ? num / den : 0.0;
}

}  // namespace

double sample_spacing(const Scene& scene, const SampleOptions& options) {
    if (options.spacing == 0.0)
        return 0.01 * scene_diagonal(scene);
    FEMRAD_CHECK(options.spacing > 0.0 && std::isfinite(options.spacing));
    return options.spacing;
}

namespace {

// A surface's plane coordinates for the sample grid: origin v[0], axes u (along the first
// edge) and w = n × u, the polygon and its bounding box in them.
struct SampleFrame {
    Vec3 u, w;
    std::vector<std::array<double, 2>> poly;
    double lo[2], hi[2];
};

SampleFrame sample_frame(const std::vector<Vec3>& v) {
    SampleFrame f;
    const Vec3 n = polygon_frame(v).normal;
    f.u = glm::normalize(v[1] - v[0]);
    f.w = glm::cross(n, f.u);
    f.lo[0] = f.lo[1] = std::numeric_limits<double>::infinity();
    f.hi[0] = f.hi[1] = -std::numeric_limits<double>::infinity();
    for (const Vec3& p : v) {
        const std::array<double, 2> q{glm::dot(p - v[0], f.u), glm::dot(p - v[0], f.w)};
        f.poly.push_back(q);
        for (int k = 0; k < 2; ++k) {
            f.lo[k] = std::min(f.lo[k], q[k]);
            f.hi[k] = std::max(f.hi[k], q[k]);
        }
    }
    return f;
}

// Grid cells along a side, counted in double: a spacing of 1e-300 must be refused, not
// wrap to none. A side that is a whole number of spacings up to rounding (1 / 0.1 in
// units that make it 10.000000000000002) gets that number of cells, not one more: the
// count, and with it the jittered pattern, must not depend on the units.
double grid_cells(double side, double h) {
    return std::max(1.0, std::ceil(side / h * (1.0 - 1e-12)));
}

constexpr double kMaxSamplesPerSurface = 200'000'000.0;

}  // namespace

void check_sampling(const Scene& scene, const SampleOptions& options) {
    const double h = sample_spacing(scene, options);
    if (!(h > 0.0) || !std::isfinite(h))
        throw InputError(JobField::kSampleSpacing,
                         "the default spacing of this scene is not a positive length");
    for (size_t s = 0; s < scene.surfaces.size(); ++s) {
        const SampleFrame f = sample_frame(scene.surfaces[s].vertices);
        if (!(grid_cells(f.hi[0] - f.lo[0], h) * grid_cells(f.hi[1] - f.lo[1], h) <=
              kMaxSamplesPerSurface))
            throw InputError(
                JobField::kSampleSpacing,
                "gives more than 2e8 samples on surface " + std::to_string(s));
    }
}

std::vector<SurfaceSample> surface_samples(const Scene& scene,
                                           const SampleOptions& options) {
    check_sampling(scene, options);
    const double h = sample_spacing(scene, options);
    std::vector<SurfaceSample> out;
    SplitMix64 rng(options.seed);
    for (size_t s = 0; s < scene.surfaces.size(); ++s) {
        const std::vector<Vec3>& v = scene.surfaces[s].vertices;
        const SampleFrame f = sample_frame(v);
        const Vec3& u = f.u;
        const Vec3& w = f.w;
        const auto& poly = f.poly;
        const double* lo = f.lo;
        // At most kMaxSamplesPerSurface (check_sampling).
        const auto nu = static_cast<std::int64_t>(grid_cells(f.hi[0] - f.lo[0], h));
        const auto nv = static_cast<std::int64_t>(grid_cells(f.hi[1] - f.lo[1], h));
        for (std::int64_t j = 0; j < nv; ++j)
            for (std::int64_t i = 0; i < nu; ++i) {
                double a = 0.5, b = 0.5;
                if (options.pattern == SamplePattern::kJittered) {
                    a = rng.uniform();
                    b = rng.uniform();
                }
                const double x = lo[0] + (static_cast<double>(i) + a) * h;
                const double y = lo[1] + (static_cast<double>(j) + b) * h;
                // A centred grid puts samples on the edges of surfaces whose sides are
                // whole numbers of spacings; whether rounding puts such a sample inside
                // must not depend on the units, so the boundary counts as inside.
                if (inside(poly, x, y) || on_boundary(poly, x, y, 1e-9 * h))
                    out.push_back({static_cast<int>(s), v[0] + x * u + y * w});
            }
    }
    // An error from no samples would read as zero error: refuse instead.
    if (out.empty())
        throw InputError(JobField::kSampleSpacing,
                         "a spacing of " + format_length(h) +
                             " puts no sample on any surface (it is larger than every "
                             "surface); use a smaller spacing or 0 for the default");
    return out;
}

Field mesh_field(const Mesh& mesh, const std::vector<NodeResult>& nodes) {
    struct State {
        Mesh mesh;
        std::vector<NodeResult> nodes;
        std::vector<std::unique_ptr<SurfaceLocator>> locators;
    };
    auto state = std::make_shared<State>();
    state->mesh = mesh;
    state->nodes = nodes;
    std::vector<bool> has(mesh.surface_normals.size(), false);
    for (const Element& e : mesh.elements)
        if (e.surface >= 0 && e.surface < static_cast<int>(has.size()))
            has[e.surface] = true;
    for (size_t s = 0; s < has.size(); ++s)
        state->locators.push_back(
            has[s] ? std::make_unique<SurfaceLocator>(state->mesh, static_cast<int>(s))
                   : nullptr);
    return [state](int surface, const Vec3& x) -> std::optional<Rgb> {
        if (surface < 0 || surface >= static_cast<int>(state->locators.size()) ||
            !state->locators[surface])
            return std::nullopt;
        return reconstruct_at(state->mesh, state->nodes, *state->locators[surface], x);
    };
}

ErrorMetrics compare(const Scene& scene, const std::vector<SurfaceSample>& samples,
                     const Field& test, const Field& reference) {
    ErrorMetrics m;
    struct Sums {
        std::int64_t n = 0;
        Rgb d2{}, r2{};
        double dy2 = 0.0, ry2 = 0.0;
    };
    std::vector<Sums> per(scene.surfaces.size());
    Sums all;
    for (const SurfaceSample& p : samples) {
        const std::optional<Rgb> t = test(p.surface, p.position);
        const std::optional<Rgb> r = reference(p.surface, p.position);
        if (!t || !r) {
            ++m.skipped;
            continue;
        }
        Sums& s = per[p.surface];
        for (int c = 0; c < 3; ++c) {
            const double d = (*r)[c] - (*t)[c];
            s.d2[c] += d * d;
            s.r2[c] += (*r)[c] * (*r)[c];
            if (std::abs(d) > m.max_abs) {
                m.max_abs = std::abs(d);
                m.max_channel = c;
                m.max_surface = p.surface;
                m.max_position = p.position;
            }
        }
        const double dy = luminance(*r) - luminance(*t);
        s.dy2 += dy * dy;
        s.ry2 += luminance(*r) * luminance(*r);
        ++s.n;
    }
    for (size_t i = 0; i < per.size(); ++i) {
        const Sums& s = per[i];
        all.n += s.n;
        for (int c = 0; c < 3; ++c) {
            all.d2[c] += s.d2[c];
            all.r2[c] += s.r2[c];
        }
        all.dy2 += s.dy2;
        all.ry2 += s.ry2;
        if (s.n == 0)
            continue;
        SurfaceError e;
        e.surface = static_cast<int>(i);
        e.name = scene.surfaces[i].name;
        e.samples = s.n;
        const double inv = 1.0 / static_cast<double>(s.n);
        for (int c = 0; c < 3; ++c)
            e.rms_abs[c] = std::sqrt(s.d2[c] * inv);
        e.rms_abs_luminance = std::sqrt(s.dy2 * inv);
        e.rms_rel_luminance = safe_ratio(e.rms_abs_luminance, std::sqrt(s.ry2 * inv));
        m.surfaces.push_back(e);
    }
    m.samples = all.n;
    if (m.max_surface >= 0)
        m.max_surface_name = scene.surfaces[m.max_surface].name;
    if (all.n > 0) {
        const double inv = 1.0 / static_cast<double>(all.n);
        for (int c = 0; c < 3; ++c) {
            m.rms_abs[c] = std::sqrt(all.d2[c] * inv);
            m.rms_ref[c] = std::sqrt(all.r2[c] * inv);
            m.rms_rel[c] = safe_ratio(m.rms_abs[c], m.rms_ref[c]);
        }
        m.rms_abs_luminance = std::sqrt(all.dy2 * inv);
        m.rms_ref_luminance = std::sqrt(all.ry2 * inv);
        m.rms_rel_luminance = safe_ratio(m.rms_abs_luminance, m.rms_ref_luminance);
    }
    return m;
}

JobSpec reference_job(const Scene& scene, const ReferenceRecipe& recipe, int solve,
                      int threads) {
    JobSpec job;
    job.scene = scene;
    job.mesh_type = recipe.mesh_type;
    job.degree = recipe.degree;
    job.method = recipe.method;
    job.precision = recipe.precision;
    job.max_edge = recipe.max_edge;
    job.target_elements = recipe.target_elements;
    if (recipe.max_edge <= 0.0 && recipe.target_elements <= 0)
        job.target_elements = kDefaultReferenceElements;
    job.form_factors.resolution = recipe.resolution;
    job.form_factors.rotation = HemicubeRotation::kRandom;
    job.form_factors.threads = threads;
    job.solver.tolerance = 1e-9;
    job.solver.max_iterations = 100'000;
    job.seed = recipe.seed + static_cast<std::uint64_t>(solve);
    return job;
}

Reference compute_reference(const Scene& scene, const ReferenceRecipe& recipe,
                            ProgressSink& progress, const CancelToken& cancel,
                            int threads) {
    FEMRAD_CHECK(recipe.solves >= 1 && recipe.solves <= kMaxReferenceSolves);
    const auto t0 = std::chrono::steady_clock::now();
    Reference ref;
    ref.recipe = recipe;
    for (int k = 0; k < recipe.solves; ++k) {
        Result r = solve(reference_job(scene, recipe, k, threads), progress, cancel);
        if (!r.solver.converged)
            throw InternalError("reference solve " + std::to_string(k) +
                                " did not converge (residual " +
                                std::to_string(r.solver.residual) + ")");
        std::vector<Rgb> b;
        b.reserve(r.nodes.size());
        for (const NodeResult& n : r.nodes)
            b.push_back(n.radiosity);
        ref.solves.push_back(std::move(b));
        if (k == 0) {
            ref.mesh_type = recipe.mesh_type == MeshType::kDiscontinuity ? "discontinuity"
                                                                         : "uniform";
            ref.mesh = std::move(r.mesh);
            ref.mean = std::move(r.nodes);
        }
    }
    const double inv = 1.0 / static_cast<double>(recipe.solves);
    for (size_t i = 0; i < ref.mean.size(); ++i)
        for (int c = 0; c < 3; ++c) {
            double sum = 0.0;
            for (const auto& b : ref.solves)
                sum += b[i][c];
            ref.mean[i].radiosity[c] = sum * inv;
        }
    ref.seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    return ref;
}

ReferenceUncertainty reference_uncertainty(const Scene& scene, const Reference& reference,
                                           const std::vector<SurfaceSample>& samples) {
    ReferenceUncertainty u;
    const Field mean = mesh_field(reference.mesh, reference.mean);
    const int k = static_cast<int>(reference.solves.size());
    double y2 = 0.0, ref_y = 0.0;
    Rgb d2{};
    for (const auto& b : reference.solves) {
        std::vector<NodeResult> nodes = reference.mean;
        for (size_t i = 0; i < nodes.size(); ++i)
            nodes[i].radiosity = b[i];
        const ErrorMetrics e =
            compare(scene, samples, mesh_field(reference.mesh, nodes), mean);
        for (int c = 0; c < 3; ++c)
            d2[c] += e.rms_abs[c] * e.rms_abs[c];
        y2 += e.rms_abs_luminance * e.rms_abs_luminance;
        ref_y = e.rms_ref_luminance;
    }
    for (int c = 0; c < 3; ++c)
        u.spread_abs[c] = std::sqrt(d2[c] / k);
    u.spread_abs_luminance = std::sqrt(y2 / k);
    if (k > 1) {
        const double f = 1.0 / std::sqrt(static_cast<double>(k - 1));
        Rgb a{};
        for (int c = 0; c < 3; ++c)
            a[c] = u.spread_abs[c] * f;
        u.uncertainty_abs = a;
        u.uncertainty_abs_luminance = u.spread_abs_luminance * f;
        u.uncertainty_rel_luminance = safe_ratio(*u.uncertainty_abs_luminance, ref_y);
    }
    return u;
}

std::shared_ptr<const Reference> ComputeReferences::get(
    const Scene& scene, const ReferenceRecipe& recipe, ProgressSink& progress,
    const CancelToken& cancel, std::string& origin, int threads) {
    origin = "computed";
    return std::make_shared<Reference>(
        compute_reference(scene, recipe, progress, cancel, threads));
}

ResidualEstimate residual_estimate(const Scene& scene, const Mesh& mesh,
                                   const std::vector<NodeResult>& nodes, int points,
                                   int resolution, std::uint64_t seed, int threads,
                                   const CancelToken& cancel) {
    FEMRAD_CHECK_GE(points, 1);
    ResidualEstimate est;
    est.points = points;
    est.resolution = resolution;
    if (mesh.elements.empty())
        return est;
    // Area-uniform points: an element by its share of the area, then a uniform point in
    // it (L1 = 1 − √a, L2 = √a (1 − b), L3 = √a b).
    std::vector<double> cdf;
    double total = 0.0;
    for (const Element& e : mesh.elements)
        cdf.push_back(total += e.area);
    SplitMix64 rng(seed ^ 0x5eed5eed5eed5eedULL);
    std::vector<FormFactorPoint> pts;
    std::vector<std::array<double, 3>> bary;
    for (int i = 0; i < points; ++i) {
        const double pick = rng.uniform() * total;
        const int e = static_cast<int>(
            std::min<size_t>(std::upper_bound(cdf.begin(), cdf.end(), pick) - cdf.begin(),
                             mesh.elements.size() - 1));
        const double a = std::sqrt(rng.uniform()), b = rng.uniform();
        const std::array<double, 3> L{1.0 - a, a * (1.0 - b), a * b};
        pts.push_back({mesh.point(e, L), e});
        bary.push_back(L);
    }
    FormFactorOptions ff;
    ff.resolution = resolution;
    ff.rotation = HemicubeRotation::kRandom;
    ff.seed = seed;
    ff.threads = threads;
    FormFactorHooks hooks;
    hooks.cancel = cancel.flag();
    const FormFactorRows rows = form_factor_rows(mesh, pts, ff, false, hooks);
    if (cancel.cancelled())
        throw Cancelled();
    Rgb r2{}, r1{};
    double y2 = 0.0, b2 = 0.0, y1 = 0.0, b1 = 0.0;
    for (int i = 0; i < points; ++i) {
        const int e = pts[i].element;
        const Surface& s = scene.surfaces[mesh.elements[e].surface];
        const Rgb bt = reconstruct(mesh, nodes, e, bary[i]);
        // ∫ G B̃ dA = Σ_j F_j(x) B_j [TM93, EQ 7].
        Rgb gathered{};
        const SparseRow& row = rows.basis[i];
        for (size_t k = 0; k < row.index.size(); ++k)
            for (int c = 0; c < 3; ++c)
                gathered[c] += row.value[k] * nodes[row.index[k]].radiosity[c];
        Rgb r{};
        for (int c = 0; c < 3; ++c) {
            r[c] =
                bt[c] - s.emission[c] - s.reflectance[c] * gathered[c];  // [TM93, EQ 4]
            r2[c] += r[c] * r[c];
            r1[c] += r[c];
        }
        y2 += luminance(r) * luminance(r);
        b2 += luminance(bt) * luminance(bt);
        y1 += luminance(r);
        Rgb reflected;
        for (int c = 0; c < 3; ++c)
            reflected[c] = bt[c] - s.emission[c];
        b1 += luminance(reflected);
    }
    const double inv = 1.0 / points;
    for (int c = 0; c < 3; ++c) {
        est.rms_abs[c] = std::sqrt(r2[c] * inv);
        est.mean_abs[c] = r1[c] * inv;
    }
    est.rms_abs_luminance = std::sqrt(y2 * inv);
    est.rms_rel_luminance = safe_ratio(est.rms_abs_luminance, std::sqrt(b2 * inv));
    // Area-uniform points: the sample mean estimates the area mean, with the standard
    // error of a mean of independent samples. Relative to the reflected part B̃ − E,
    // which is all the bias concerns (a light's own emission would hide it).
    est.mean_abs_luminance = y1 * inv;
    est.mean_rel_luminance = safe_ratio(est.mean_abs_luminance, b1 * inv);
    const double variance =
        points > 1 ? std::max(0.0, (y2 - y1 * y1 * inv) / (points - 1)) : 0.0;
    est.mean_rel_stderr = safe_ratio(std::sqrt(variance * inv), std::abs(b1 * inv));
    return est;
}

std::string residual_bias_warning(const ResidualEstimate& r) {
    const double m = r.mean_rel_luminance;
    if (!(std::abs(m) > 0.01 && std::abs(m) > 4.0 * r.mean_rel_stderr))
        return "";
    // The usual causes, by sign (docs/metrics.md, "Bias").
    const char* cause =
        m < 0 ? "degree-1 collocation integrates the light a surface gathers by the "
                "trapezoidal rule of its nodes, which falls below a peaked light"
              : "one value per element (degree 0, or Galerkin at precision 1) integrates "
                "the light a surface gathers by the midpoint rule, which lies above a "
                "peaked light";
    char buf[640];
    std::snprintf(
        buf, sizeof buf,
        "the EQ 4 residual's mean over %d points is %+.3g %% (standard "
        "error %.2g %%) of the reflected radiosity: the reflected light is "
        "biased %s by about that much or more (typically: %s; Galerkin at precision 2 or "
        "more, a higher degree or a finer mesh reduce it; "
        "docs/metrics.md, \"Bias\")",
        r.points, 100.0 * m, 100.0 * r.mean_rel_stderr, m < 0 ? "low" : "high", cause);
    return buf;
}

}  // namespace femrad
