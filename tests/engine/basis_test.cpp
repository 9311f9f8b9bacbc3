// Tests of the Lagrange elements against the exact rationals of docs/equations.md,
// "Lagrange triangle elements".
#include <femrad/basis.hpp>
#include <femrad/error.hpp>

#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <vector>

namespace femrad {
namespace {

// A few interior and boundary points in barycentric coordinates.
const std::vector<std::array<double, 3>> kSamplePoints = {
    {1.0 / 3.0, 1.0 / 3.0, 1.0 / 3.0},
    {0.2, 0.5, 0.3},
    {0.7, 0.1, 0.2},
    {0.05, 0.05, 0.9},
    {0.5, 0.5, 0.0},
    {0.0, 0.25, 0.75},
};

TEST(Basis, NodeCounts) {
    EXPECT_EQ(nodes_per_element(0), 1);
    EXPECT_EQ(nodes_per_element(1), 3);
    EXPECT_EQ(nodes_per_element(2), 6);
    EXPECT_EQ(nodes_per_element(3), 10);
    for (int p = 0; p <= 3; ++p)
        EXPECT_EQ(static_cast<int>(lattice(p).size()), nodes_per_element(p));
}

// A degree outside [0, 3] is a precondition (check_parameters refuses a job's).
TEST(Basis, RejectsDegreeOutsideRange) {
    EXPECT_THROW(lattice(4), InternalError);
    EXPECT_THROW(lattice(-1), InternalError);
    EXPECT_THROW(reference_M(4), InternalError);
}

TEST(Basis, KroneckerAtNodes) {
    for (int p = 0; p <= 3; ++p) {
        const int n = nodes_per_element(p);
        std::vector<double> N(n);
        for (int k = 0; k < n; ++k) {
            shape_functions(p, node_barycentric(p, k), N);
            for (int l = 0; l < n; ++l)
                EXPECT_NEAR(N[l], k == l ? 1.0 : 0.0, 1e-15)
                    << "p=" << p << " node " << k << " N_" << l;
        }
    }
}

TEST(Basis, PartitionOfUnity) {
    for (int p = 0; p <= 3; ++p) {
        std::vector<double> N(nodes_per_element(p));
        for (const auto& L : kSamplePoints) {
            shape_functions(p, L, N);
            double sum = 0.0;
            for (double v : N)
                sum += v;
            EXPECT_NEAR(sum, 1.0, 1e-14) << "p=" << p;
        }
    }
}

TEST(Basis, ReproducesPolynomialsOfItsDegree) {
    // Σ_k N_k f(x_k) = f for f of degree ≤ p: here f = L2^p + L3 (degree p ≥ 1).
    for (int p = 1; p <= 3; ++p) {
        const int n = nodes_per_element(p);
        std::vector<double> N(n);
        auto f = [p](const std::array<double, 3>& L) {
            double v = 1.0;
            for (int k = 0; k < p; ++k)
                v *= L[1];
            return v + L[2];
        };
        for (const auto& L : kSamplePoints) {
            shape_functions(p, L, N);
            double interp = 0.0;
            for (int k = 0; k < n; ++k)
                interp += N[k] * f(node_barycentric(p, k));
            EXPECT_NEAR(interp, f(L), 1e-14) << "p=" << p;
        }
    }
}

TEST(Basis, GradientsMatchFiniteDifferences) {
    const double h = 1e-6;
    for (int p = 0; p <= 3; ++p) {
        const int n = nodes_per_element(p);
        std::vector<double> dxi(n), deta(n), Np(n), Nm(n);
        for (const auto& L : kSamplePoints) {
            shape_gradients(p, L, dxi, deta);
            // ξ = L2: move along +ξ keeping η fixed, so L1 decreases.
            shape_functions(p, {L[0] - h, L[1] + h, L[2]}, Np);
            shape_functions(p, {L[0] + h, L[1] - h, L[2]}, Nm);
            for (int k = 0; k < n; ++k)
                EXPECT_NEAR(dxi[k], (Np[k] - Nm[k]) / (2 * h), 1e-7)
                    << "p=" << p << " k=" << k;
            shape_functions(p, {L[0] - h, L[1], L[2] + h}, Np);
            shape_functions(p, {L[0] + h, L[1], L[2] - h}, Nm);
            for (int k = 0; k < n; ++k)
                EXPECT_NEAR(deta[k], (Np[k] - Nm[k]) / (2 * h), 1e-7)
                    << "p=" << p << " k=" << k;
        }
    }
}

TEST(Basis, ReferenceVectorMatchesExactRationals) {
    // docs/equations.md, "Reference vectors V": V = ∫N_i dA / A.
    const std::vector<std::vector<double>> expected = {
        {1.0},
        {1.0 / 3, 1.0 / 3, 1.0 / 3},
        {0.0, 0.0, 0.0, 1.0 / 3, 1.0 / 3, 1.0 / 3},
        {1.0 / 30, 1.0 / 30, 1.0 / 30, 3.0 / 40, 3.0 / 40, 3.0 / 40, 3.0 / 40, 3.0 / 40,
         3.0 / 40, 9.0 / 20},
    };
    for (int p = 0; p <= 3; ++p) {
        const auto V = reference_V(p);
        ASSERT_EQ(V.size(), expected[p].size());
        for (size_t k = 0; k < V.size(); ++k)
            EXPECT_NEAR(V[k], expected[p][k], 1e-14) << "p=" << p << " k=" << k;
    }
}

void expect_mass_matrix(int p, double scale,
                        const std::vector<std::vector<double>>& M_exact) {
    const auto M = reference_M(p);
    const size_t n = M_exact.size();
    ASSERT_EQ(M.size(), n * n);
    for (size_t i = 0; i < n; ++i)
        for (size_t j = 0; j < n; ++j)
            EXPECT_NEAR(M[i * n + j], M_exact[i][j] / scale, 1e-14)
                << "p=" << p << " M(" << i << "," << j << ")";
}

TEST(Basis, MassMatricesMatchExactRationals) {
    expect_mass_matrix(0, 1.0, {{1.0}});
    expect_mass_matrix(1, 12.0, {{2, 1, 1}, {1, 2, 1}, {1, 1, 2}});
    expect_mass_matrix(2, 180.0,
                       {{6, -1, -1, 0, 0, -4},
                        {-1, 6, -1, 0, -4, 0},
                        {-1, -1, 6, -4, 0, 0},
                        {0, 0, -4, 32, 16, 16},
                        {0, -4, 0, 16, 32, 16},
                        {-4, 0, 0, 16, 16, 32}});
    expect_mass_matrix(3, 6720.0,
                       {{76, 11, 11, 18, 18, 0, 0, 27, 27, 36},
                        {11, 76, 11, 0, 27, 18, 27, 18, 0, 36},
                        {11, 11, 76, 27, 0, 27, 18, 0, 18, 36},
                        {18, 0, 27, 540, 270, -189, -135, -135, -54, 162},
                        {18, 27, 0, 270, 540, -135, -189, -54, -135, 162},
                        {0, 18, 27, -189, -135, 540, -54, 270, -135, 162},
                        {0, 27, 18, -135, -189, -54, 540, -135, 270, 162},
                        {27, 18, 0, -135, -54, 270, -135, 540, -189, 162},
                        {27, 0, 18, -54, -135, -135, 270, -189, 540, 162},
                        {36, 36, 36, 162, 162, 162, 162, 162, 162, 1944}});
}

TEST(Basis, MassRowsSumToVAndTotalIsOne) {
    for (int p = 0; p <= 3; ++p) {
        const auto M = reference_M(p);
        const auto V = reference_V(p);
        const size_t n = V.size();
        double total = 0.0;
        for (size_t i = 0; i < n; ++i) {
            double row = 0.0;
            for (size_t j = 0; j < n; ++j)
                row += M[i * n + j];
            EXPECT_NEAR(row, V[i], 1e-14) << "p=" << p << " row " << i;
            total += row;
        }
        EXPECT_NEAR(total, 1.0, 1e-14) << "p=" << p;
    }
}

TEST(Basis, HigherMassMatricesAreNotDiagonallyDominant) {
    // docs/equations.md, "Element properties the tests check": Gauss–Seidel
    // convergence must be monitored for p = 2, 3.
    for (int p = 2; p <= 3; ++p) {
        const auto M = reference_M(p);
        const size_t n = nodes_per_element(p);
        bool dominant = true;
        for (size_t i = 0; i < n; ++i) {
            double off = 0.0;
            for (size_t j = 0; j < n; ++j)
                if (j != i)
                    off += std::abs(M[i * n + j]);
            dominant = dominant && std::abs(M[i * n + i]) >= off;
        }
        EXPECT_FALSE(dominant) << "p=" << p;
    }
}

TEST(Basis, MonomialCoefficientsReproduceTheShapeFunctions) {
    for (int p = 0; p <= 3; ++p) {
        const int n = nodes_per_element(p);
        const auto C = shape_monomial_coefficients(p);
        ASSERT_EQ(C.size(), static_cast<size_t>(n * n));
        std::vector<double> N(n), mono(n);
        for (const auto& L : kSamplePoints) {
            shape_functions(p, L, N);
            monomials(p, L[1], L[2], mono);
            for (int k = 0; k < n; ++k) {
                double v = 0.0;
                for (int m = 0; m < n; ++m)
                    v += C[k * n + m] * mono[m];
                EXPECT_NEAR(v, N[k], 1e-14) << "p=" << p << " k=" << k;
            }
        }
    }
}

}  // namespace
}  // namespace femrad
