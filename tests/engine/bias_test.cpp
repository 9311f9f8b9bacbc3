// The bias of degree-1 collocation, against closed forms: a wall lit by a light in the
// plane of its top edge (the Cornell box's walls and ceiling light, reduced to two
// polygons). The wall reflects, the light does not, and nothing else is there, so the
// exact radiosity of the wall is B(x) = ρ F(x → light) (Lambert's closed form,
// analytic.hpp) and its exact power is ρ A_light F(light → wall).
//
// What is checked (docs/metrics.md, "Bias"): nodes on the wall's edges and corners get
// the exact radiosity like every other node, with both kernels; the power of the
// reconstruction B̃ is low, by the trapezoidal rule's O(h²) law, because collocation at
// degree 1 makes B̃ the interpolant of nodal values of a peaked field; Galerkin with a
// rule of degree 2 has no such bias; and the EQ 4 residual's signed mean measures the
// bias without a reference and warns about it.
#include <femrad/analytic.hpp>
#include <femrad/basis.hpp>
#include <femrad/metrics.hpp>
#include <femrad/quadrature.hpp>

#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include "support.hpp"

namespace femrad {
namespace {

using test::run;

constexpr double kRho = 0.5;

const std::vector<Vec3>& wall() {
    static const std::vector<Vec3> v = {{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0}};
    return v;  // z = 0, facing +z
}
const std::vector<Vec3>& light() {
    static const std::vector<Vec3> v = {
        {0.3, 1, 0.2}, {0.7, 1, 0.2}, {0.7, 1, 0.5}, {0.3, 1, 0.5}};
    return v;  // y = 1 (the plane of the wall's top edge), facing −y, 0.2 from the wall
}

Scene wall_under_light() {
    Scene s;
    s.name = "wall under a light";
    Surface w;
    w.name = "wall";
    w.vertices = wall();
    w.reflectance = {kRho, kRho, kRho};
    Surface l;
    l.name = "light";
    l.vertices = light();
    l.emission = {1, 1, 1};
    s.surfaces = {w, l};
    return s;
}

double exact_radiosity(const Vec3& x) {
    return kRho * point_polygon_form_factor(x, Vec3(0, 0, 1), light());
}

// ρ A_light F(light → wall): separated polygons, exact to rounding (analytic.hpp).
double exact_wall_power() {
    return kRho * 0.4 * 0.3 * polygon_polygon_form_factor(light(), wall());
}

// ∫ B̃ over the wall (channel 0), exactly for B̃ of any degree ≤ 3.
double wall_power(const Result& r) {
    const Mesh& m = r.mesh;
    const TriangleRule& rule = triangle_rule(6);
    std::vector<double> N(m.nodes_per_element());
    double power = 0.0;
    for (int e = 0; e < static_cast<int>(m.elements.size()); ++e) {
        if (m.elements[e].surface != 0)
            continue;
        for (const QuadraturePoint& q : rule.points) {
            shape_functions(m.degree, q.bary, N);
            double b = 0.0;
            for (int k = 0; k < m.nodes_per_element(); ++k)
                b += N[k] * r.nodes[m.elements[e].nodes[k]].radiosity[0];
            power += m.elements[e].area * q.weight * b;
        }
    }
    return power;
}

JobSpec job(int degree, Method method, double h, FormFactorKernel kernel) {
    JobSpec j;
    j.scene = wall_under_light();
    j.degree = degree;
    j.method = method;
    j.max_edge = h;
    j.form_factors.kernel = kernel;
    j.form_factors.resolution = 256;
    j.precision = method == Method::kGalerkin ? 2 : 0;
    j.solver.tolerance = 1e-12;
    return j;
}

bool on_wall_boundary(const Vec3& x) {
    constexpr double eps = 1e-12;
    return x.x < eps || x.x > 1 - eps || x.y < eps || x.y > 1 - eps;
}

// Nodes on the wall's edges and corners do not lose energy: their radiosity is the
// closed form's, as every other node's is (to the kernel's accuracy), with no sign
// bias between edge and interior nodes. (The analytic kernel's 1e-7 relative error is
// the collocation point's move of 1e-7 toward its element's centroid, as
// docs/formfactors.md says, where the light's form factor is steepest: the top edge.)
TEST(Bias, EdgeAndCornerNodesGetTheExactRadiosity) {
    for (const FormFactorKernel kernel :
         {FormFactorKernel::kAnalytic, FormFactorKernel::kHemicube}) {
        for (int degree = 1; degree <= 3; ++degree) {
            const Result r = run(job(degree, Method::kCollocation, 0.25, kernel));
            double peak = 0.0;
            for (const NodeResult& n : r.nodes)
                if (n.surface == 0)
                    peak = std::max(peak, exact_radiosity(n.position));
            double worst = 0.0, edge_sum = 0.0, inner_sum = 0.0;
            int edge = 0, inner = 0;
            for (const NodeResult& n : r.nodes) {
                if (n.surface != 0)
                    continue;
                const double err = n.radiosity[0] - exact_radiosity(n.position);
                worst = std::max(worst, std::abs(err));
                if (on_wall_boundary(n.position)) {
                    edge_sum += err;
                    ++edge;
                } else {
                    inner_sum += err;
                    ++inner;
                }
            }
            ASSERT_GT(edge, 0);
            ASSERT_GT(inner, 0);
            const bool analytic = kernel == FormFactorKernel::kAnalytic;
            const std::string what = std::string(analytic ? "analytic" : "hemicube") +
                                     ", p = " + std::to_string(degree);
            EXPECT_LT(worst, (analytic ? 1e-6 : 5e-3) * peak) << what;
            EXPECT_LT(std::abs(edge_sum / edge), (analytic ? 1e-7 : 1e-3) * peak) << what;
            EXPECT_LT(std::abs(inner_sum / inner), (analytic ? 1e-7 : 1e-3) * peak)
                << what;
        }
    }
}

// With exact nodes, the power of B̃ is the trapezoidal rule of a peaked field: below the
// exact power, by an error that falls as h². Galerkin's power is its rule's integral of
// the gathered light, which a rule of degree 2 gets far closer.
TEST(Bias, CollocationPowerIsLowByTheTrapezoidalLaw) {
    const double exact = exact_wall_power();
    std::vector<double> bias;
    for (const double h : {0.25, 0.125, 0.0625}) {
        const double col =
            wall_power(run(job(1, Method::kCollocation, h, FormFactorKernel::kAnalytic)));
        const double gal =
            wall_power(run(job(1, Method::kGalerkin, h, FormFactorKernel::kAnalytic)));
        const double c = (col - exact) / exact, g = (gal - exact) / exact;
        EXPECT_LT(c, -1e-3) << "h = " << h;
        EXPECT_LT(std::abs(g), 0.2 * std::abs(c)) << "h = " << h << ", collocation " << c;
        bias.push_back(c);
    }
    for (size_t k = 1; k < bias.size(); ++k) {
        const double ratio = bias[k - 1] / bias[k];
        EXPECT_GT(ratio, 3.0) << "halving h from step " << k;
        EXPECT_LT(ratio, 5.0) << "halving h from step " << k;
    }
}

// The EQ 4 residual's signed mean is the power bias (r = B̃ − ρ F exactly on the wall,
// 0 on the light), measured without a reference; the result warns about it, and not
// about Galerkin's.
TEST(Bias, ResidualMeanMeasuresTheBiasAndWarns) {
    auto measured = [](Method method) {
        JobSpec j = job(1, method, 0.25, FormFactorKernel::kHemicube);
        j.error.residual_points = 3000;
        j.error.residual_resolution = 256;
        const Result r = run(j);
        return std::pair{r, wall_power(r)};
    };
    const double exact = exact_wall_power();
    {
        const auto [r, power] = measured(Method::kCollocation);
        ASSERT_TRUE(r.metrics && r.metrics->residual);
        const ResidualEstimate& e = *r.metrics->residual;
        const double bias = (power - exact) / power;
        EXPECT_LT(bias, -0.01);
        EXPECT_NEAR(e.mean_rel_luminance, bias, 4 * e.mean_rel_stderr + 2e-3)
            << "standard error " << e.mean_rel_stderr;
        EXPECT_LT(e.mean_rel_stderr, 0.25 * std::abs(bias));
        int warned = 0;
        for (const Warning& w : r.warnings)
            warned += w.field == JobField::kMethod &&
                      w.message.rfind("the EQ 4 residual's mean", 0) == 0 &&
                      w.message.find("biased low") != std::string::npos;
        EXPECT_EQ(warned, 1);
    }
    {
        const auto [r, power] = measured(Method::kGalerkin);
        const ResidualEstimate& e = *r.metrics->residual;
        EXPECT_LT(std::abs(e.mean_rel_luminance), 0.01);
        for (const Warning& w : r.warnings)
            EXPECT_EQ(w.message.find("residual's mean"), std::string::npos) << w.message;
    }
}

}  // namespace
}  // namespace femrad
