add_executable(io_tests
  obj_import_test.cpp
  scene_json_test.cpp
)
target_link_libraries(io_tests PRIVATE femrad::io GTest::gtest_main femrad_warnings)
target_compile_definitions(io_tests PRIVATE
  FEMRAD_TEST_DATA_DIR="${PROJECT_SOURCE_DIR}/tests/data"
  FEMRAD_SCHEMA_DIR="${PROJECT_SOURCE_DIR}/schema")
gtest_discover_tests(io_tests PROPERTIES LABELS unit DISCOVERY_TIMEOUT 60)
