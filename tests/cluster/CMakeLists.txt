# `femrad solve` under mpirun (docs/cluster.md): two processes on this machine
# (--oversubscribe), against one; a bad job; a process killed mid-solve.
find_program(FEMRAD_MPIRUN NAMES mpirun mpiexec)
find_program(FEMRAD_CLUSTER_PYTHON3 NAMES python3 PATHS /usr/bin NO_DEFAULT_PATH)
if(FEMRAD_MPI AND FEMRAD_MPIRUN AND FEMRAD_CLUSTER_PYTHON3)
  add_test(NAME cluster.mpirun
    COMMAND ${FEMRAD_CLUSTER_PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/test_mpirun.py
            $<TARGET_FILE:femrad> ${FEMRAD_MPIRUN})
  set_tests_properties(cluster.mpirun PROPERTIES LABELS cluster TIMEOUT 600 RUN_SERIAL TRUE)
endif()
