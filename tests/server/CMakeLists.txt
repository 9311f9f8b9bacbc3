# The HTTP job service, run as a client would (docs/service.md). Each file starts its
# own `femrad serve` on temporary stores. Python 3 with python3-jsonschema; a file
# exits 77 (skipped) without it.
find_program(FEMRAD_SERVICE_PYTHON3 NAMES python3 PATHS /usr/bin NO_DEFAULT_PATH)
if(FEMRAD_SERVICE_PYTHON3)
  # Jobs through MPI (test_mpi.py) only where femrad is built with it.
  set(FEMRAD_SERVICE_MPI_TEST "")
  if(FEMRAD_MPI)
    set(FEMRAD_SERVICE_MPI_TEST mpi)
  endif()
  foreach(name lifecycle hardening durability concurrency schema_agreement client
      connections admission monte_carlo probe ${FEMRAD_SERVICE_MPI_TEST})
    add_test(NAME service.${name}
      COMMAND ${FEMRAD_SERVICE_PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/test_${name}.py
              $<TARGET_FILE:femrad> ${PROJECT_SOURCE_DIR}/schema)
    set_tests_properties(service.${name} PROPERTIES
      LABELS service SKIP_RETURN_CODE 77 TIMEOUT 300 RUN_SERIAL TRUE)
  endforeach()
endif()
