# pelletdem (CLI). Local commands link the solver; remote ones the gRPC stubs.
add_executable(pelletdem main.cpp json.cpp cmd_local.cpp cmd_run_local.cpp cmd_remote.cpp cmd_calibrate.cpp cmd_bench.cpp
                         cmd_chute.cpp cmd_plot.cpp cmd_export.cpp cmd_report.cpp)
target_include_directories(pelletdem PRIVATE ${PROJECT_SOURCE_DIR})
find_package(nlohmann_json 3 REQUIRED)  # every --json (client/json.hpp)
target_link_libraries(pelletdem PRIVATE pelletdem_solver CLI11::CLI11 nlohmann_json::nlohmann_json)
# With the server built (PELLETDEM_WITH_SERVER): remote commands over gRPC and run --local
# (validation by pelletdem_api, the run's record and its file by pelletdem_run).
if(TARGET pelletdem_api)
  find_package(gRPC CONFIG REQUIRED)
  # the report's page (no gRPC, no files: its unit test renders it from plain data)
  add_library(pelletdem_report STATIC report_html.cpp)
  target_include_directories(pelletdem_report PUBLIC ${PROJECT_SOURCE_DIR})
  target_link_libraries(pelletdem_report PUBLIC pelletdem_proto pelletdem_solver)
  target_sources(pelletdem PRIVATE output.cpp remote_common.cpp)
  target_link_libraries(pelletdem PRIVATE pelletdem_report pelletdem_api pelletdem_proto pelletdem_run pelletdem_store gRPC::grpc++)
  target_compile_definitions(pelletdem PRIVATE PELLETDEM_WITH_SERVER=1)
endif()
install(TARGETS pelletdem RUNTIME DESTINATION bin)
