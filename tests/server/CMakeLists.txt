# The HTTP job service, run as a client would (docs/service.md). Each file starts its
# own `femrad serve` on temporary stores. Python 3 with python3-jsonschema; a file
# exits 77 (skipped) without it.
find_program(FEMRAD_SERVICE_PYTHON3 NAMES python3 PATHS /usr/bin NO_DEFAULT_PATH)
if(FEMRAD_SERVICE_PYTHON3)
  foreach(name lifecycle hardening durability concurrency schema_agreement client
      connections admission monte_carlo probe mpi)
    add_test(NAME service.${name}
      COMMAND ${FEMRAD_SERVICE_PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/test_${name}.py
              $<TARGET_FILE:femrad> ${PROJECT_SOURCE_DIR}/schema)
    set_tests_properties(service.${name} PROPERTIES
      LABELS service SKIP_RETURN_CODE 77 TIMEOUT 300 RUN_SERIAL TRUE)
  endforeach()
endif()
