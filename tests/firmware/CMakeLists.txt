# Host unit tests of the firmware core, with -fsanitize=address,undefined
# (the core is linked from hhr_fw_core_san, built with the same flags).
set(_vectors_h ${CMAKE_CURRENT_BINARY_DIR}/gen/hhr_vectors.h)
set(_vectors_toml ${CMAKE_SOURCE_DIR}/firmware/protocol/vectors.toml)
add_custom_command(
  OUTPUT ${_vectors_h}
  COMMAND ${HHR_FW_PYTHON} ${HHR_FW_GENERATOR} vectors --schema ${HHR_FW_SCHEMA} --vectors ${_vectors_toml} --out ${_vectors_h}
  DEPENDS ${_vectors_toml} ${HHR_FW_SCHEMA} ${HHR_FW_GENERATOR}
  COMMENT "Generating the shared protocol test vectors for C")
add_custom_target(hhr_fw_vectors_gen DEPENDS ${_vectors_h})

foreach(_t protocol core)
  add_executable(test_fw_${_t} ${CMAKE_CURRENT_SOURCE_DIR}/test_${_t}.c)
  add_dependencies(test_fw_${_t} hhr_fw_vectors_gen)
  target_include_directories(test_fw_${_t} PRIVATE ${CMAKE_CURRENT_BINARY_DIR}/gen ${CMAKE_CURRENT_SOURCE_DIR})
  target_compile_options(test_fw_${_t} PRIVATE ${HHR_FW_WARNINGS})
  target_link_libraries(test_fw_${_t} PRIVATE hhr_fw_core_san)
  set_target_properties(test_fw_${_t} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
  add_test(NAME firmware.${_t} COMMAND test_fw_${_t})
  set_tests_properties(firmware.${_t} PROPERTIES ENVIRONMENT "ASAN_OPTIONS=detect_leaks=1;UBSAN_OPTIONS=print_stacktrace=1")
endforeach()

if(HHR_FW_MCU_OUT)
  # The MCU image is part of the default build; this test fails if it did not
  # link or outgrew the LPC1768 (512 KiB flash, 32 KiB main SRAM), and shows the size.
  add_test(NAME firmware.mcu_size
           COMMAND ${CMAKE_COMMAND} -DSIZE_FILES=${HHR_FW_MCU_OUT}/hhr-fw-single_axis.size$<SEMICOLON>${HHR_FW_MCU_OUT}/hhr-fw-inkjet.size$<SEMICOLON>${HHR_FW_MCU_OUT}/hhr-fw-servos.size
                   -P ${CMAKE_CURRENT_SOURCE_DIR}/check_mcu_size.cmake)
endif()
