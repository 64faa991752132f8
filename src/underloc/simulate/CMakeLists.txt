# Synthetic underwater survey with exact ground truth (docs/simulator.md).
underloc_add_library(simulate
  SOURCES options.cc survey.cc seafloor.cc render.cc distortion.cc simulator.cc truth.cc
  PUBLIC_DEPS underloc_core ${OpenCV_LIBS} nlohmann_json::nlohmann_json
  PRIVATE_DEPS yaml-cpp OpenMP::OpenMP_CXX)

underloc_add_test(simulate/options_test SOURCES options_test.cc DEPS underloc_simulate)
underloc_add_test(simulate/survey_test SOURCES survey_test.cc DEPS underloc_simulate)
underloc_add_test(simulate/simulator_test COST 60 SOURCES simulator_test.cc
  DEPS underloc_simulate OpenMP::OpenMP_CXX)
# Links the datasets reader to check that calibration.yaml reads back.
underloc_add_test(simulate/distortion_test SOURCES distortion_test.cc
  DEPS underloc_simulate underloc_datasets OpenMP::OpenMP_CXX)
underloc_add_test(simulate/cli_simulate_test SOURCES cli_simulate_test.cc DEPS underloc_simulate)
if(TARGET simulate_cli_simulate_test)
  # The CLI test runs the built binary.
  add_dependencies(simulate_cli_simulate_test underloc_cli)
endif()
# The footprint ground truth of eval/ checked against the simulator's exact homographies.
underloc_add_test(simulate/footprint_truth_test SOURCES footprint_truth_test.cc
  DEPS underloc_simulate underloc_eval OpenMP::OpenMP_CXX)
