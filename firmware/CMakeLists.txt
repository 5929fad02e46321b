# hhr robot firmware: the protocol codec generated from protocol/schema.toml,
# the hardware-independent core (standard headers only), the simulated
# hardware, hhr-fw-sim (the core as a device on a pty), and the LPC1768 image.
find_package(Python3 3.11 REQUIRED COMPONENTS Interpreter)

set(HHR_FW_GEN ${CMAKE_CURRENT_BINARY_DIR}/gen)
set(HHR_FW_SCHEMA ${CMAKE_CURRENT_SOURCE_DIR}/protocol/schema.toml)
set(HHR_FW_GENERATOR ${CMAKE_CURRENT_SOURCE_DIR}/protocol/generate.py)
add_custom_command(
  OUTPUT ${HHR_FW_GEN}/hhr_proto.h ${HHR_FW_GEN}/hhr_proto.c
  COMMAND Python3::Interpreter ${HHR_FW_GENERATOR} c --schema ${HHR_FW_SCHEMA} --out ${HHR_FW_GEN}
  DEPENDS ${HHR_FW_SCHEMA} ${HHR_FW_GENERATOR}
  COMMENT "Generating the serial protocol's C codec from schema.toml")
add_custom_target(hhr_fw_proto_gen DEPENDS ${HHR_FW_GEN}/hhr_proto.h ${HHR_FW_GEN}/hhr_proto.c)
# The message reference, from the same schema: build/firmware/protocol.md
add_custom_command(
  OUTPUT ${CMAKE_CURRENT_BINARY_DIR}/protocol.md
  COMMAND ${Python3_EXECUTABLE} ${HHR_FW_GENERATOR} md --schema ${HHR_FW_SCHEMA} --out ${CMAKE_CURRENT_BINARY_DIR}/protocol.md
  DEPENDS ${HHR_FW_SCHEMA} ${HHR_FW_GENERATOR}
  COMMENT "Writing the serial protocol reference")
add_custom_target(hhr_fw_proto_doc ALL DEPENDS ${CMAKE_CURRENT_BINARY_DIR}/protocol.md)

set(HHR_FW_CORE_SOURCES
  ${CMAKE_CURRENT_SOURCE_DIR}/core/src/frame.c
  ${CMAKE_CURRENT_SOURCE_DIR}/core/src/schedule.c
  ${CMAKE_CURRENT_SOURCE_DIR}/core/src/debounce.c
  ${CMAKE_CURRENT_SOURCE_DIR}/core/src/motion.c
  ${CMAKE_CURRENT_SOURCE_DIR}/core/src/fw.c
  ${HHR_FW_GEN}/hhr_proto.c)
set(HHR_FW_CORE_INCLUDES ${CMAKE_CURRENT_SOURCE_DIR}/core/include ${HHR_FW_GEN})
set(HHR_FW_WARNINGS -Wall -Wextra -Wshadow -Wconversion -Wno-sign-conversion -Wdouble-promotion)
# Exposed to tests/firmware/CMakeLists.txt.
set(HHR_FW_CORE_SOURCES ${HHR_FW_CORE_SOURCES} PARENT_SCOPE)
set(HHR_FW_CORE_INCLUDES ${HHR_FW_CORE_INCLUDES} PARENT_SCOPE)
set(HHR_FW_WARNINGS ${HHR_FW_WARNINGS} PARENT_SCOPE)
set(HHR_FW_GENERATOR ${HHR_FW_GENERATOR} PARENT_SCOPE)
set(HHR_FW_PYTHON ${Python3_EXECUTABLE} PARENT_SCOPE)
set(HHR_FW_SCHEMA ${HHR_FW_SCHEMA} PARENT_SCOPE)
set(HHR_FW_SIM_DIR ${CMAKE_CURRENT_SOURCE_DIR}/sim PARENT_SCOPE)

# The core plus simulated hardware, built twice: plain for hhr-fw-sim, with
# address and undefined-behaviour sanitizers for the host unit tests.
foreach(_variant plain san)
  add_library(hhr_fw_core_${_variant} STATIC ${HHR_FW_CORE_SOURCES} ${CMAKE_CURRENT_SOURCE_DIR}/sim/simhw.c)
  add_dependencies(hhr_fw_core_${_variant} hhr_fw_proto_gen)
  target_include_directories(hhr_fw_core_${_variant} PUBLIC ${HHR_FW_CORE_INCLUDES} ${CMAKE_CURRENT_SOURCE_DIR}/sim)
  target_compile_options(hhr_fw_core_${_variant} PRIVATE ${HHR_FW_WARNINGS})
  target_link_libraries(hhr_fw_core_${_variant} PUBLIC m)
endforeach()
set(_san -fsanitize=address,undefined -fno-sanitize-recover=undefined -fno-omit-frame-pointer)
target_compile_options(hhr_fw_core_san PUBLIC ${_san} -O1 -g)
target_link_options(hhr_fw_core_san PUBLIC ${_san})

if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/sim/fw_sim.c)
add_executable(hhr-fw-sim ${CMAKE_CURRENT_SOURCE_DIR}/sim/fw_sim.c)
target_compile_options(hhr-fw-sim PRIVATE ${HHR_FW_WARNINGS})
target_link_libraries(hhr-fw-sim PRIVATE hhr_fw_core_plain)
endif()

# --- LPC1768 (Cortex-M3) image with Debian's gcc-arm-none-eabi -------------
find_program(HHR_ARM_GCC arm-none-eabi-gcc)
find_program(HHR_ARM_SIZE arm-none-eabi-size)
find_program(HHR_ARM_OBJCOPY arm-none-eabi-objcopy)
if(HHR_ARM_GCC AND HHR_ARM_SIZE AND HHR_ARM_OBJCOPY AND EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/lpc1768/main.c)
  set(_mcu_dir ${CMAKE_CURRENT_SOURCE_DIR}/lpc1768)
  set(_mcu_out ${CMAKE_BINARY_DIR}/firmware/lpc1768)
  set(_mcu_sources ${HHR_FW_CORE_SOURCES} ${_mcu_dir}/startup.c ${_mcu_dir}/hal_lpc1768.c ${_mcu_dir}/main.c)
  foreach(_robot single_axis inkjet servos)
    set(_elf ${_mcu_out}/hhr-fw-${_robot}.elf)
    string(TOUPPER ${_robot} _ROBOT)
    add_custom_command(
      OUTPUT ${_elf} ${_mcu_out}/hhr-fw-${_robot}.bin ${_mcu_out}/hhr-fw-${_robot}.size
      COMMAND ${CMAKE_COMMAND} -E make_directory ${_mcu_out}
      COMMAND ${HHR_ARM_GCC} -mcpu=cortex-m3 -mthumb -Os -g -std=c11 ${HHR_FW_WARNINGS} -Werror
              -ffunction-sections -fdata-sections -ffreestanding -DHHR_FW_ROBOT=FW_ROBOT_${_ROBOT}
              -I${CMAKE_CURRENT_SOURCE_DIR}/core/include -I${HHR_FW_GEN} -I${_mcu_dir}
              ${_mcu_sources} -T ${_mcu_dir}/lpc1768.ld -nostartfiles --specs=nano.specs --specs=nosys.specs
              -Wl,--gc-sections -Wl,-Map=${_mcu_out}/hhr-fw-${_robot}.map -lm -o ${_elf}
      COMMAND ${HHR_ARM_OBJCOPY} -O binary ${_elf} ${_mcu_out}/hhr-fw-${_robot}.bin
      COMMAND ${Python3_EXECUTABLE} ${_mcu_dir}/checksum.py ${_mcu_out}/hhr-fw-${_robot}.bin
      COMMAND ${HHR_ARM_SIZE} ${_elf} > ${_mcu_out}/hhr-fw-${_robot}.size
      COMMAND ${HHR_ARM_SIZE} ${_elf}
      DEPENDS ${_mcu_sources} ${_mcu_dir}/lpc1768.ld ${_mcu_dir}/lpc1768.h ${_mcu_dir}/hal_lpc1768.h ${_mcu_dir}/checksum.py ${HHR_FW_GEN}/hhr_proto.h
              ${CMAKE_CURRENT_SOURCE_DIR}/core/include/hhr_fw/fw.h
      COMMENT "Building the LPC1768 firmware (${_robot})"
      VERBATIM)
    list(APPEND _mcu_outputs ${_elf})
  endforeach()
  # Part of the default build, so `make build` and CI compile the MCU image every time.
  add_custom_target(firmware-lpc1768 ALL DEPENDS ${_mcu_outputs})
  set(HHR_FW_MCU_OUT ${_mcu_out} PARENT_SCOPE)
else()
  message(WARNING "arm-none-eabi-gcc not found: the LPC1768 firmware is not built (apt install gcc-arm-none-eabi)")
endif()
