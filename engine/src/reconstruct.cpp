// femrad — reconstruction of the radiosity from the element basis [TM93, EQ 1].
#include <femrad/basis.hpp>
#include <femrad/error.hpp>
#include <femrad/radiosity.hpp>

namespace femrad {

Rgb reconstruct(const Mesh& mesh, const std::vector<NodeResult>& nodes, int element,
                const std::array<double, 3>& L) {
    FEMRAD_CHECK(element >= 0 && element < static_cast<int>(mesh.elements.size()));
    std::array<double, kMaxNodesPerElement> N{};
    shape_functions(mesh.degree, L, N);
    const auto ids = mesh.element_nodes(element);
    Rgb B{0.0, 0.0, 0.0};
    // [TM93, EQ 1] B̃(x) = Σ_i N_i(x) B_i
    for (size_t k = 0; k < ids.size(); ++k)
        for (int c = 0; c < 3; ++c)
            B[c] += N[k] * nodes[ids[k]].radiosity[c];
    return B;
}

}  // namespace femrad
