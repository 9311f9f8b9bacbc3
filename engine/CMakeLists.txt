# femrad::engine — the numerical engine. Public headers carry no JSON, HTTP or CGAL.
add_library(femrad_engine STATIC
  src/adaptive.cpp
  src/analytic.cpp
  src/assembly.cpp
  src/basis.cpp
  src/cluster.cpp
  src/discontinuity.cpp
  src/discontinuity_mesh.cpp
  src/energy.cpp
  src/formfactor.cpp
  src/hemicube.cpp
  src/image.cpp
  src/job.cpp
  src/mesh.cpp
  src/locate.cpp
  src/memory.cpp
  src/mesher.cpp
  src/triangulate.cpp
  src/quadrature.cpp
  src/refine.cpp
  src/raycast.cpp
  src/reconstruct.cpp
  src/scene.cpp
  src/scenes.cpp
  src/metrics.cpp
  src/montecarlo.cpp
  src/solver.cpp
)
add_library(femrad::engine ALIAS femrad_engine)
target_include_directories(femrad_engine PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(femrad_engine PUBLIC glm::glm PRIVATE embree TBB::tbb Eigen3::Eigen CGAL::CGAL OpenEXR::OpenEXR PNG::PNG femrad_warnings)
