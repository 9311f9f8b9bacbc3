# Fails when clang-format would change any C++ file under engine/, server/ or tests/.
file(GLOB_RECURSE files
  ${ROOT}/engine/*.cpp ${ROOT}/engine/*.hpp
  ${ROOT}/server/*.cpp ${ROOT}/server/*.hpp
  ${ROOT}/tests/*.cpp ${ROOT}/tests/*.hpp)
execute_process(COMMAND ${CLANG_FORMAT} --dry-run -Werror ${files}
  RESULT_VARIABLE rc)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "clang-format: files above need `make format`")
endif()
