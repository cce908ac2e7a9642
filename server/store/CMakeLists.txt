# pelletdem_store: the HDF5 results store (the only HDF5 user in pelletdem), the run states,
# the timestamp format and MemoryRunStore (the run manager's store interface in memory, for
# tests).
find_package(HDF5 REQUIRED COMPONENTS C CXX)
add_library(pelletdem_store results_store.cpp run_state.cpp timestamp.cpp memory_run_store.cpp)
target_include_directories(pelletdem_store PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(pelletdem_store PUBLIC pelletdem_solver PRIVATE HDF5::HDF5)
