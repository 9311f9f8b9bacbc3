# The browser viewer (clients/web) end to end: headless Chromium with software WebGL
# against a real `femrad serve` (label `browser`). Needs node, /usr/bin/chromium and
# `npm ci` in clients/web; the test exits 77 (skipped) without Chromium or node_modules.
find_program(FEMRAD_NODE NAMES node nodejs)
if(FEMRAD_NODE)
  add_test(NAME browser.viewer
    COMMAND ${FEMRAD_NODE} ${CMAKE_CURRENT_SOURCE_DIR}/viewer.test.mjs
            $<TARGET_FILE:femrad> ${CMAKE_CURRENT_BINARY_DIR}/artifacts)
  set_tests_properties(browser.viewer PROPERTIES
    LABELS browser SKIP_RETURN_CODE 77 TIMEOUT 300 RUN_SERIAL TRUE)
  # The exported glTF against the Khronos validator (npm gltf-validator).
  add_test(NAME export.gltf_validator
    COMMAND ${FEMRAD_NODE} ${CMAKE_CURRENT_SOURCE_DIR}/gltf.test.mjs $<TARGET_FILE:femrad>)
  set_tests_properties(export.gltf_validator PROPERTIES
    LABELS unit SKIP_RETURN_CODE 77 TIMEOUT 120)
else()
  message(STATUS "node not found: the browser test browser.viewer is not added")
endif()
