// The Monte Carlo ground truth (femrad/montecarlo.hpp) against closed forms: the furnace
// on random closed solids at any scale, Lambert's formula for direct light from random
// polygons, the energy balance of random closed solids; its standard errors against its
// own scatter; EQ 10 against it scoring zero for the exact field.
#include <femrad/analytic.hpp>
#include <femrad/error.hpp>
#include <femrad/job.hpp>
#include <femrad/metrics.hpp>
#include <femrad/montecarlo.hpp>

#include "solids.hpp"
#include "support.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <string>

namespace femrad {
namespace {

MonteCarloOptions paths(std::int64_t n, std::uint64_t seed = 1) {
    MonteCarloOptions o;
    o.samples = n;
    o.seed = seed;
    return o;
}

Scene solid_scene(const std::vector<test::Polygon>& faces, double scale,
                  const Vec3& shift, const std::function<Surface(int)>& material) {
    Scene s;
    for (size_t f = 0; f < faces.size(); ++f) {
        Surface surface = material(static_cast<int>(f));
        surface.name = "face " + std::to_string(f);
        for (const Vec3& v : faces[f])
            surface.vertices.push_back(v * scale + shift);
        s.surfaces.push_back(std::move(surface));
    }
    return s;
}

// Inside a closed solid with E = 1 and one ρ on every face, B = 1/(1 − ρ) exactly, for
// every shape, scale and position: every path stays inside (no leak at an edge, at any
// dihedral angle, with coordinates anywhere in the double range), and the estimator is
// unbiased at every path length. Each point within 5 of its standard errors.
TEST(MonteCarlo, FurnaceOnClosedSolidsAtAnyScale) {
    std::mt19937_64 rng(18);
    std::uniform_real_distribution<double> u(-1.0, 1.0);
    CancelToken cancel;
    for (int m = 0; m < test::members(8); ++m) {
        std::string what;
        const auto faces = test::random_solid(rng, what);
        const int k = std::uniform_int_distribution<int>(-300, 300)(rng);
        const double scale = std::ldexp(1.0, k);
        const Vec3 shift = 1000.0 * scale * Vec3(u(rng), u(rng), u(rng));
        const double rho = 0.5 + 0.35 * u(rng);
        const Scene s = solid_scene(faces, scale, shift, [&](int) {
            return Surface{"", {}, {1, 1, 1}, {rho, rho, rho}};
        });
        const MonteCarloScene mc(s);
        const auto points = mc.area_samples(24, static_cast<std::uint64_t>(m));
        MonteCarloStats stats;
        const auto est = mc.estimate(points, paths(256, m + 1), cancel, &stats);
        const double exact = 1.0 / (1.0 - rho);
        for (size_t i = 0; i < points.size(); ++i) {
            const PointEstimate& e = est[i];
            ASSERT_EQ(e.samples, 256);
            for (int c = 0; c < 3; ++c) {
                EXPECT_LT(std::abs(e.radiosity[c] - exact),
                          5.0 * e.standard_error[c] + 1e-12)
                    << what << " 2^" << k << " rho " << rho << " point " << i;
                EXPECT_GT(e.standard_error[c], 0.0);
            }
        }
        // Russian roulette with survival max ρ: a path has 1/(1 − ρ) vertices on average.
        EXPECT_NEAR(stats.mean_path_vertices, exact, 0.1 * exact) << what;
    }
}

// Walls modelled two-sided, as two coincident surfaces back to back: a ray arriving at
// a wall meets the front of the one and the back of the other at the same distance, and
// the front wins, as in the hemicube. Inside the furnace with every face doubled by an
// outward twin (another E and ρ, never seen from inside), B is still E/(1 − ρ), and every
// point on an inner face is located on it.
TEST(MonteCarlo, TwoSidedWallsSendLightFromTheSideSeen) {
    Scene s = test::furnace(0.6);
    const size_t n = s.surfaces.size();
    for (size_t f = 0; f < n; ++f) {
        Surface twin = s.surfaces[f];
        std::reverse(twin.vertices.begin(), twin.vertices.end());
        twin.name += "-outside";
        twin.emission = {5, 5, 5};
        twin.reflectance = {0.1, 0.1, 0.1};
        s.surfaces.push_back(std::move(twin));
    }
    const MonteCarloScene mc(s);
    std::vector<SurfaceSample> points;
    for (const SurfaceSample& p : mc.area_samples(400, 2))
        if (p.surface < static_cast<int>(n))
            points.push_back(p);
    ASSERT_GT(points.size(), 100u);
    CancelToken cancel;
    const auto est = mc.estimate(points, paths(128, 4), cancel);
    for (size_t i = 0; i < points.size(); ++i) {
        EXPECT_LT(std::abs(est[i].radiosity[0] - 2.5), 5.0 * est[i].standard_error[0])
            << "point " << i << " on " << s.surfaces[points[i].surface].name;
        const Vec3 normal = polygon_frame(s.surfaces[points[i].surface].vertices).normal;
        EXPECT_EQ(mc.locate({points[i].position, normal}, 0).surface, points[i].surface);
    }
}

// A planar receiver point lit by one emitting polygon (black, so nothing returns):
// B(x) = ρ E F(x → polygon), Lambert's formula, for random polygons and points. The
// z-scores (estimate − exact) / standard error over all points have unit scatter: the
// reported standard errors are honest.
TEST(MonteCarlo, DirectLightIsLambertsFormula) {
    std::mt19937_64 rng(1760);
    std::uniform_real_distribution<double> u(0.0, 1.0);
    CancelToken cancel;
    double z2 = 0.0;
    int n = 0;
    for (int m = 0; m < test::members(10); ++m) {
        // The emitter: a random convex polygon above the floor z = 0, tilted, facing
        // roughly down.
        const int sides = std::uniform_int_distribution<int>(3, 6)(rng);
        const Vec3 centre(2 * u(rng) - 1, 2 * u(rng) - 1, 0.3 + u(rng));
        const double tilt = 1.2 * (u(rng) - 0.5);
        const Vec3 ax(std::cos(tilt), 0.0, std::sin(tilt)), ay(0.0, 1.0, 0.0);
        std::vector<Vec3> emitter;
        const double r = 0.2 + 0.6 * u(rng);
        for (int j = 0; j < sides; ++j) {
            // Clockwise seen from below, so the normal points down.
            const double phi = -2.0 * std::numbers::pi * (j + 0.4 * u(rng)) / sides;
            emitter.push_back(centre + r * std::cos(phi) * ax + r * std::sin(phi) * ay);
        }
        const Rgb E{1.0 + u(rng), 2.0 * u(rng), 0.5};
        const double rho = 0.2 + 0.7 * u(rng);
        Scene s;
        s.surfaces.push_back({"emitter", emitter, E, {0, 0, 0}});
        s.surfaces.push_back(
            {"floor",
             {Vec3(-3, -3, 0), Vec3(3, -3, 0), Vec3(3, 3, 0), Vec3(-3, 3, 0)},
             {0, 0, 0},
             {rho, rho * 0.5, rho}});
        const MonteCarloScene mc(s);
        std::vector<ProbePoint> probes;
        for (int i = 0; i < 12; ++i)
            probes.push_back({Vec3(4 * u(rng) - 2, 4 * u(rng) - 2, 0.0), Vec3(0, 0, 1)});
        const auto points = mc.locate(probes);
        const auto est = mc.estimate(points, paths(512, m), cancel);
        for (size_t i = 0; i < points.size(); ++i) {
            ASSERT_EQ(points[i].surface, 1);
            const double F =
                point_polygon_form_factor(probes[i].position, Vec3(0, 0, 1), emitter);
            for (int c = 0; c < 3; ++c) {
                const double exact = s.surfaces[1].reflectance[c] * E[c] * F;
                const double se = est[i].standard_error[c];
                EXPECT_LT(std::abs(est[i].radiosity[c] - exact), 5.0 * se + 1e-12)
                    << "member " << m << " point " << i << " channel " << c;
                if (se > 0.0) {
                    z2 += std::pow((est[i].radiosity[c] - exact) / se, 2);
                    ++n;
                }
            }
        }
    }
    ASSERT_GT(n, 100);
    const double z_rms = std::sqrt(z2 / n);
    EXPECT_GT(z_rms, 0.7);
    EXPECT_LT(z_rms, 1.4);
}

// The built-in plates and perpendicular scenes (the closed forms of docs/equations.md):
// B = ρ E F at random receiver points, the perpendicular pair's shared edge included.
TEST(MonteCarlo, PlatesAndPerpendicularPlates) {
    CancelToken cancel;
    for (const char* name : {"plates", "perpendicular"}) {
        const Scene s = builtin_scene(name);
        const MonteCarloScene mc(s);
        std::mt19937_64 rng(7);
        std::uniform_real_distribution<double> u(0.0, 1.0);
        std::vector<ProbePoint> probes;
        for (int i = 0; i < 40; ++i) {
            // The receiver is the square y = 0 facing up; points crowd its edge z = 0
            // (the shared edge, for perpendicular).
            const double z = i < 10 ? std::pow(10.0, -1 - 4 * u(rng)) : u(rng);
            probes.push_back({Vec3(u(rng), 0.0, z), Vec3(0, 1, 0)});
        }
        const auto points = mc.locate(probes);
        const auto est = mc.estimate(points, paths(1024), cancel);
        for (size_t i = 0; i < probes.size(); ++i) {
            ASSERT_EQ(points[i].surface, 1);
            const double F = point_polygon_form_factor(probes[i].position, Vec3(0, 1, 0),
                                                       s.surfaces[0].vertices);
            const double exact = 0.5 * F;
            EXPECT_LT(std::abs(est[i].radiosity[0] - exact),
                      5.0 * est[i].standard_error[0] + 1e-12)
                << name << " at z = " << probes[i].position.z;
        }
    }
}

// A closed solid absorbs what it emits: Σ E_s A_s = Σ_s (1 − ρ_s) ∫_s Γ dA with
// Γ = (B − E)/ρ, estimated at area-uniform points, for random solids whose faces have
// random E (most zero) and ρ.
TEST(MonteCarlo, ClosedSolidsAbsorbWhatTheyEmit) {
    std::mt19937_64 rng(1991);
    std::uniform_real_distribution<double> u(0.0, 1.0);
    CancelToken cancel;
    for (int m = 0; m < test::members(6); ++m) {
        std::string what;
        const auto faces = test::random_solid(rng, what);
        const Scene s = solid_scene(faces, 1.0, Vec3(0.0), [&](int f) {
            const double e = f == 0 || u(rng) < 0.2 ? 1.0 + u(rng) : 0.0;
            const double rho = 0.1 + 0.8 * u(rng);
            return Surface{"", {}, {e, e, e}, {rho, rho, rho}};
        });
        double emitted = 0.0, area = 0.0;
        for (const Surface& f : s.surfaces) {
            const PolygonFrame pf = polygon_frame(f.vertices);
            emitted += f.emission[0] * pf.area;
            area += pf.area;
        }
        const MonteCarloScene mc(s);
        const int n = 600;
        const auto points = mc.area_samples(n, m);
        const auto est = mc.estimate(points, paths(64, m), cancel);
        double sum = 0.0, sum2 = 0.0;
        for (int i = 0; i < n; ++i) {
            const Surface& f = s.surfaces[points[i].surface];
            const double absorbed = (1.0 - f.reflectance[0]) *
                                    (est[i].radiosity[0] - f.emission[0]) /
                                    f.reflectance[0] * area;
            sum += absorbed;
            sum2 += absorbed * absorbed;
        }
        const double mean = sum / n;
        const double se = std::sqrt((sum2 / n - mean * mean) / (n - 1));
        EXPECT_LT(std::abs(mean - emitted), 4.5 * se) << what;
        EXPECT_LT(se, 0.1 * emitted) << what;
    }
}

// The same estimates for any thread count; another seed gives others.
TEST(MonteCarlo, DeterministicForASeed) {
    const Scene s = builtin_scene("cornell");
    const MonteCarloScene mc(s);
    const auto points = mc.area_samples(40, 3);
    CancelToken cancel;
    MonteCarloOptions o = paths(64, 5);
    o.threads = 1;
    const auto a = mc.estimate(points, o, cancel);
    o.threads = 2;
    const auto b = mc.estimate(points, o, cancel);
    o.seed = 6;
    const auto c = mc.estimate(points, o, cancel);
    int differ = 0;
    for (size_t i = 0; i < points.size(); ++i) {
        for (int ch = 0; ch < 3; ++ch) {
            EXPECT_EQ(a[i].radiosity[ch], b[i].radiosity[ch]);
            EXPECT_EQ(a[i].standard_error[ch], b[i].standard_error[ch]);
        }
        differ += a[i].radiosity[1] != c[i].radiosity[1];
    }
    EXPECT_GT(differ, 30);
}

// target_stderr: every point stops once its luminance's standard error is within the
// target of its estimate, or at max_samples; fixed samples take exactly that many.
TEST(MonteCarlo, TargetStandardError) {
    const Scene s = builtin_scene("fig1");
    const MonteCarloScene mc(s);
    const auto points = mc.area_samples(30, 9);
    CancelToken cancel;
    MonteCarloOptions o;
    o.target_stderr = 0.03;
    o.max_samples = 4096;
    const auto est = mc.estimate(points, o, cancel);
    int capped = 0;
    for (const PointEstimate& e : est) {
        ASSERT_GE(e.samples, 2 * kMonteCarloRound);
        ASSERT_LE(e.samples, o.max_samples);
        EXPECT_EQ(e.samples % kMonteCarloRound, 0);
        if (e.samples == o.max_samples)
            ++capped;
        else
            EXPECT_LE(e.luminance_standard_error,
                      0.03 * luminance(e.radiosity) * 1.000001);
    }
    EXPECT_LT(capped, 5);
}

// EQ 10 against Monte Carlo takes the estimator's variance out: the exact field scores
// zero within the reported uncertainty, and a field off by a known constant δ scores δ.
TEST(MonteCarlo, ErrorOfTheExactFieldIsZero) {
    const Scene s = builtin_scene("plates");
    const MonteCarloScene mc(s);
    CancelToken cancel;
    MonteCarloReference ref;
    ref.points = mc.area_samples(2000, 4);
    // Only the receiver's points (the emitter's B is E exactly, with no variance).
    std::erase_if(ref.points, [](const SurfaceSample& p) { return p.surface != 1; });
    ref.estimates = mc.estimate(ref.points, paths(16, 2), cancel);
    const auto exact = [&](double offset) -> Field {
        return [&s, offset](int surface, const Vec3& x) -> std::optional<Rgb> {
            const double b =
                0.5 * point_polygon_form_factor(x, Vec3(0, 1, 0), s.surfaces[0].vertices);
            (void)surface;
            return Rgb{b + offset, b + offset, b + offset};
        };
    };
    const MonteCarloError zero = compare_monte_carlo(ref, exact(0.0), s);
    // The raw RMS difference is the estimator's noise; what is left after taking its
    // variance out is zero within 3 standard errors.
    EXPECT_GT(zero.luminance.noise, 1e-3);
    EXPECT_LT(std::abs(zero.luminance.rms_abs_squared),
              3.0 * zero.luminance.stderr_squared);
    EXPECT_LT(zero.rms_rel_luminance, zero.uncertainty_rel_luminance * 1.5 + 1e-12);
    const double delta = 0.01;
    const MonteCarloError off = compare_monte_carlo(ref, exact(delta), s);
    EXPECT_NEAR(off.luminance.rms_abs, delta, 3.0 * off.luminance.stderr_squared / delta);
}

// A probe point is found on the surface it lies on, and refused with its pointer when
// it lies on none, on a surface's back, or is not finite.
TEST(MonteCarlo, LocatesProbePoints) {
    const Scene s = builtin_scene("cornell");
    const MonteCarloScene mc(s);
    const std::vector<SurfaceSample> samples = mc.area_samples(200, 1);
    for (size_t i = 0; i < samples.size(); ++i) {
        const Vec3 n = polygon_frame(s.surfaces[samples[i].surface].vertices).normal;
        const SurfaceSample found =
            mc.locate({samples[i].position, n}, static_cast<int>(i));
        const Vec3 nf = polygon_frame(s.surfaces[found.surface].vertices).normal;
        EXPECT_GT(glm::dot(n, nf), 0.999);
        EXPECT_LT(glm::length(found.position - samples[i].position), 1e-6);
    }
    const Vec3 floor(200, 0, 200), up(0, 1, 0);
    EXPECT_NO_THROW(mc.locate({floor, up}, 0));
    const auto refused = [&](const ProbePoint& p, const std::string& pointer) {
        try {
            mc.locate(p, 7);
            ADD_FAILURE() << "accepted " << pointer;
        } catch (const InputError& e) {
            EXPECT_EQ(e.context(), "points");
            EXPECT_EQ(e.pointer(), pointer) << e.what();
        }
    };
    refused({floor + Vec3(0, 5, 0), up}, "/points/7");  // above the floor
    refused({floor, -up}, "/points/7");                 // the floor's back
    refused({floor, Vec3(1, 0, 0)}, "/points/7");       // a normal across the plane
    refused({Vec3(NAN, 0, 0), up}, "/points/7/position");
    refused({floor, Vec3(0, 0, 0)}, "/points/7/normal");
}

}  // namespace
}  // namespace femrad

namespace femrad {
namespace {

double segment_distance(const Vec3& p, const Vec3& a, const Vec3& b) {
    const Vec3 ab = b - a;
    const double t = std::clamp(glm::dot(p - a, ab) / glm::dot(ab, ab), 0.0, 1.0);
    return glm::length(p - (a + t * ab));
}

// The distance from a point of surface s to the nearest edge of any other surface: small
// near a contact line (a block on the floor) or a near-contact (a light hung just below
// its ceiling's opening).
double distance_to_other_edges(const Scene& scene, int s, const Vec3& p) {
    double d = std::numeric_limits<double>::infinity();
    for (size_t t = 0; t < scene.surfaces.size(); ++t) {
        if (static_cast<int>(t) == s)
            continue;
        const auto& v = scene.surfaces[t].vertices;
        for (size_t k = 0; k < v.size(); ++k)
            d = std::min(d, segment_distance(p, v[k], v[(k + 1) % v.size()]));
    }
    return d;
}

// The finite elements and the Monte Carlo estimate agree on fig1 and the Cornell box,
// point by point within their combined noise (the estimator's standard error and 2 % for
// the hemicube's sampling at N = 64), wherever a point is more than 4 % of the scene's
// size from another surface's edge. Nearer to one, the difference is the finite
// elements' own error (docs/metrics.md, "Where the finite elements are wrong"): a
// near-contact boundary layer that the mesh does not resolve.
TEST(MonteCarlo, AgreesWithTheFiniteElementsAwayFromContacts) {
    for (const char* name : {"fig1", "cornell"}) {
        JobSpec job;
        job.scene = builtin_scene(name);
        job.mesh_type = MeshType::kDiscontinuity;
        job.target_elements = 1500;
        job.degree = 2;
        job.form_factors.resolution = 64;
        const Result r = test::run(job);
        const Field fe = mesh_field(r.mesh, r.nodes);
        const MonteCarloScene mc(job.scene);
        const auto points = mc.area_samples(800, 11);
        CancelToken cancel;
        const auto est = mc.estimate(points, paths(512, 3), cancel);
        const double size = scene_diagonal(job.scene);
        int compared = 0, outliers = 0;
        double mean_z = 0.0;
        for (size_t i = 0; i < points.size(); ++i) {
            const SurfaceSample& p = points[i];
            if (distance_to_other_edges(job.scene, p.surface, p.position) < 0.04 * size)
                continue;
            const std::optional<Rgb> b = fe(p.surface, p.position);
            if (!b) {
                // Only where the mesher dropped a closed-off region (the floor under a
                // block), which no light reaches: there every path meets a back face.
                EXPECT_EQ(luminance(est[i].radiosity), 0.0) << name << " point " << i;
                continue;
            }
            const double bm = luminance(est[i].radiosity);
            const double sigma = std::hypot(est[i].luminance_standard_error, 0.02 * bm);
            if (!(sigma > 0.0))
                continue;
            const double z = (luminance(*b) - bm) / sigma;
            ++compared;
            mean_z += z;
            outliers += std::abs(z) > 4.0;
        }
        ASSERT_GT(compared, 300) << name;
        EXPECT_LT(outliers, 0.01 * compared) << name;
        EXPECT_LT(std::abs(mean_z / compared), 0.3) << name;
    }
}

}  // namespace
}  // namespace femrad
