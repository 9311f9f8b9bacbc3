find_package(GTest REQUIRED)
include(GoogleTest)

# Engine tests: link the engine only, never the service.
add_executable(engine_tests
  engine/adaptive_test.cpp
  engine/analytic_test.cpp
  engine/basis_test.cpp
  engine/cluster_test.cpp
  engine/bias_test.cpp
  engine/check_test.cpp
  engine/creases_test.cpp
  engine/discontinuity_test.cpp
  engine/estimate_test.cpp
  engine/hemicube_test.cpp
  engine/image_test.cpp
  engine/locate_test.cpp
  engine/mesher_test.cpp
  engine/metrics_test.cpp
  engine/montecarlo_test.cpp
  engine/quadrature_test.cpp
  engine/raycast_test.cpp
  engine/refine_test.cpp
  engine/kvalues_test.cpp
  engine/robustness_test.cpp
  engine/scene_test.cpp
  engine/scenes_test.cpp
  engine/solve_test.cpp
  engine/solver_test.cpp
  engine/triangulate_test.cpp
  engine/views_test.cpp
)
target_link_libraries(engine_tests PRIVATE femrad::engine PNG::PNG Eigen3::Eigen GTest::gtest_main
                                           femrad_warnings)
target_compile_definitions(engine_tests PRIVATE
  FEMRAD_TEST_DATA_DIR="${CMAKE_CURRENT_SOURCE_DIR}/data")
gtest_discover_tests(engine_tests PROPERTIES LABELS unit DISCOVERY_TIMEOUT 60)
# The property tests again with 8× as many random members (label `slow`).
add_test(NAME engine.properties_slow
  COMMAND engine_tests --gtest_filter=Creases.*:Robustness.*)
set_tests_properties(engine.properties_slow PROPERTIES LABELS slow TIMEOUT 3600
                                                     ENVIRONMENT FEMRAD_PROPERTY_SCALE=8)

# io-layer tests: JSON and OBJ, no sockets.
add_subdirectory(io)

# The job service: the real binary on a free loopback port (Python, label `service`).
add_subdirectory(server)

# The speed/accuracy sweep: a smoke run in every `make test`, the full sweep (label
# `slow`, an hour at most) by `make slow` or `make sweep`.
find_program(FEMRAD_SWEEP_PYTHON3 NAMES python3 PATHS /usr/bin NO_DEFAULT_PATH)
if(FEMRAD_SWEEP_PYTHON3)
  add_test(NAME bench.sweep_check
    COMMAND ${FEMRAD_SWEEP_PYTHON3} ${PROJECT_SOURCE_DIR}/tests/bench/sweep.py --check
            --femrad $<TARGET_FILE:femrad>)
  set_tests_properties(bench.sweep_check PROPERTIES LABELS unit TIMEOUT 300
                                                    RUN_SERIAL TRUE)
  add_test(NAME bench.sweep
    COMMAND ${FEMRAD_SWEEP_PYTHON3} ${PROJECT_SOURCE_DIR}/tests/bench/sweep.py
            --femrad $<TARGET_FILE:femrad>
            --reference-cache ${CMAKE_BINARY_DIR}/sweep/references
            --out ${CMAKE_BINARY_DIR}/sweep/out)
  set_tests_properties(bench.sweep PROPERTIES LABELS slow TIMEOUT 3600 RUN_SERIAL TRUE)
endif()

# One job on several processes under mpirun (label `cluster`).
add_subdirectory(cluster)

# The browser viewer in Debian's chromium (Node + playwright-core, label `browser`).
add_subdirectory(e2e)

# The command-line program, run as a user would.
add_test(NAME cli.scenes COMMAND femrad scenes)
add_test(NAME cli.mesh_default COMMAND femrad mesh --scene cornell --degree 2 --max-edge 100)
add_test(NAME cli.mesh_bad_scene COMMAND femrad mesh --scene no-such-scene)
set_tests_properties(cli.mesh_bad_scene PROPERTIES WILL_FAIL TRUE)
set_tests_properties(cli.scenes cli.mesh_default cli.mesh_bad_scene PROPERTIES LABELS unit)

# Formatting of engine/, server/ and tests/ (clang-format 14, --dry-run -Werror).
find_program(CLANG_FORMAT NAMES clang-format-14 clang-format)
if(CLANG_FORMAT)
  add_test(NAME format.check
    COMMAND ${CMAKE_COMMAND} -DCLANG_FORMAT=${CLANG_FORMAT}
            -DROOT=${PROJECT_SOURCE_DIR} -P ${PROJECT_SOURCE_DIR}/cmake/format_check.cmake)
  set_tests_properties(format.check PROPERTIES LABELS unit)
endif()

if(FEMRAD_BUILD_BENCHMARKS)
  add_subdirectory(bench)
endif()
