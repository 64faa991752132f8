# Every cmd_<name>.cc registers one subcommand (see command.h); they are compiled straight into the
# executable so their static registrars are never dropped by the linker.
file(GLOB UNDERLOC_CMD_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/cmd_*.cc)
add_executable(underloc_cli main.cc ${UNDERLOC_CMD_SOURCES})
set_target_properties(underloc_cli PROPERTIES OUTPUT_NAME underloc)
target_include_directories(underloc_cli PRIVATE ${PROJECT_SOURCE_DIR}/src)
target_link_libraries(underloc_cli PRIVATE CLI11::CLI11 spdlog::spdlog underloc_core)
foreach(stage io features matching geometry retrieval simulate eval change onnx datasets report pipeline)
  if(TARGET underloc_${stage})
    target_link_libraries(underloc_cli PRIVATE underloc_${stage})
  endif()
endforeach()
install(TARGETS underloc_cli RUNTIME DESTINATION bin)
