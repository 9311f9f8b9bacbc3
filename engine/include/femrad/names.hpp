// femrad — the names of the engine's enumerations: one table per enumeration, the one
// place its words are written. The engine writes them in reports and messages
// (to_string), and a reader of documents accepts exactly these (from_string); the job
// schema's enums are held to them (JobJson.TheFieldTableIsTheSchema).
#pragma once

#include <femrad/discontinuity.hpp>
#include <femrad/formfactor.hpp>
#include <femrad/hemicube.hpp>
#include <femrad/job.hpp>
#include <femrad/solver.hpp>

#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <utility>

namespace femrad {

template <typename E>
using EnumName = std::pair<E, std::string_view>;

inline constexpr EnumName<Method> kMethodNames[] = {{Method::kCollocation, "collocation"},
                                                    {Method::kGalerkin, "galerkin"}};
inline constexpr EnumName<MeshType> kMeshTypeNames[] = {
    {MeshType::kUniform, "uniform"},
    {MeshType::kDiscontinuity, "discontinuity"},
    {MeshType::kAdaptive, "adaptive"}};
inline constexpr EnumName<FormFactorKernel> kKernelNames[] = {
    {FormFactorKernel::kHemicube, "hemicube"}, {FormFactorKernel::kAnalytic, "analytic"}};
inline constexpr EnumName<HemicubeRotation> kRotationNames[] = {
    {HemicubeRotation::kRandom, "random"}, {HemicubeRotation::kNone, "none"}};
inline constexpr EnumName<CellFormFactors> kCellNames[] = {
    {CellFormFactors::kExact, "exact"}, {CellFormFactors::kMidpoint, "midpoint"}};
inline constexpr EnumName<HemicubeKernel> kHemicubeKernelNames[] = {
    {HemicubeKernel::kRaster, "raster"},
    {HemicubeKernel::kRaycast, "raycast"},
    {HemicubeKernel::kAuto, "auto"}};
inline constexpr EnumName<SamplePattern> kPatternNames[] = {
    {SamplePattern::kCentred, "centred"}, {SamplePattern::kJittered, "jittered"}};
inline constexpr EnumName<SolverKind> kSolverKindNames[] = {
    {SolverKind::kAuto, "auto"},
    {SolverKind::kGaussSeidel, "gauss-seidel"},
    {SolverKind::kMassIteration, "mass-iteration"},
    {SolverKind::kBiCGStab, "bicgstab"}};
inline constexpr EnumName<KValues> kKValuesNames[] = {
    {KValues::kAuto, "auto"}, {KValues::kFloat, "float"}, {KValues::kDouble, "double"}};
inline constexpr EnumName<Phase> kPhaseNames[] = {{Phase::kMesh, "mesh"},
                                                  {Phase::kFormFactors, "form_factors"},
                                                  {Phase::kAssembly, "assembly"},
                                                  {Phase::kSolve, "solve"},
                                                  {Phase::kReference, "reference"},
                                                  {Phase::kMetrics, "metrics"},
                                                  {Phase::kDone, "done"}};
inline constexpr EnumName<SegmentKind> kSegmentKindNames[] = {
    {SegmentKind::kD0, "D0"}, {SegmentKind::kD1, "D1"}, {SegmentKind::kD2, "D2"}};

// The table of an enumeration, found by its type.
constexpr std::span<const EnumName<Method>> names(Method) {
    return kMethodNames;
}
constexpr std::span<const EnumName<MeshType>> names(MeshType) {
    return kMeshTypeNames;
}
constexpr std::span<const EnumName<FormFactorKernel>> names(FormFactorKernel) {
    return kKernelNames;
}
constexpr std::span<const EnumName<HemicubeRotation>> names(HemicubeRotation) {
    return kRotationNames;
}
constexpr std::span<const EnumName<CellFormFactors>> names(CellFormFactors) {
    return kCellNames;
}
constexpr std::span<const EnumName<HemicubeKernel>> names(HemicubeKernel) {
    return kHemicubeKernelNames;
}
constexpr std::span<const EnumName<SamplePattern>> names(SamplePattern) {
    return kPatternNames;
}
constexpr std::span<const EnumName<SolverKind>> names(SolverKind) {
    return kSolverKindNames;
}
constexpr std::span<const EnumName<KValues>> names(KValues) {
    return kKValuesNames;
}
constexpr std::span<const EnumName<Phase>> names(Phase) {
    return kPhaseNames;
}
constexpr std::span<const EnumName<SegmentKind>> names(SegmentKind) {
    return kSegmentKindNames;
}

template <typename E>
concept NamedEnum = requires(E e) {
    names(e);
};

template <NamedEnum E>
std::string to_string(E value) {
    for (const auto& [e, name] : names(value))
        if (e == value)
            return std::string(name);
    return "unknown";
}

template <NamedEnum E>
std::optional<E> from_string(std::string_view name) {
    for (const auto& [e, n] : names(E{}))
        if (n == name)
            return e;
    return std::nullopt;
}

}  // namespace femrad
