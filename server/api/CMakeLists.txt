# pelletdem_api: the one place of validation and proto <-> solver conversion.
add_library(pelletdem_api scenario_api.cpp sweep_api.cpp endpoint.cpp)
target_include_directories(pelletdem_api PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(pelletdem_api PUBLIC pelletdem_proto pelletdem_solver pelletdem_store)
