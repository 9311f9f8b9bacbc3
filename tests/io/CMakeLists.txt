add_executable(io_tests
  job_json_test.cpp
  model_export_test.cpp
  model_job_test.cpp
  obj_import_test.cpp
  reference_cache_test.cpp
  scene_json_test.cpp
)
target_link_libraries(io_tests PRIVATE femrad::io GTest::gtest_main femrad_warnings)
target_compile_definitions(io_tests PRIVATE
  FEMRAD_TEST_DATA_DIR="${PROJECT_SOURCE_DIR}/tests/data"
  FEMRAD_SCHEMA_DIR="${PROJECT_SOURCE_DIR}/schema"
  FEMRAD_OBJ_MODELS_DIR="${PROJECT_SOURCE_DIR}/../shared/data/obj")
gtest_discover_tests(io_tests PROPERTIES LABELS unit DISCOVERY_TIMEOUT 60)

# The scene schema against its examples (skips when python3-jsonschema is missing).
find_program(FEMRAD_PYTHON3 NAMES python3 PATHS /usr/bin NO_DEFAULT_PATH)
if(FEMRAD_PYTHON3)
  add_test(NAME schema.scene_examples
    COMMAND ${FEMRAD_PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/check_schema_examples.py
            ${PROJECT_SOURCE_DIR}/schema/scene.schema.json
            ${PROJECT_SOURCE_DIR}/schema/examples)
  set_tests_properties(schema.scene_examples PROPERTIES LABELS unit SKIP_RETURN_CODE 77)
  add_test(NAME schema.job_examples
    COMMAND ${FEMRAD_PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/check_job_schema.py
            ${PROJECT_SOURCE_DIR}/schema)
  set_tests_properties(schema.job_examples PROPERTIES LABELS unit SKIP_RETURN_CODE 77)
endif()
