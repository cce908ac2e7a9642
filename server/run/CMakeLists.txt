# pelletdem_run: what the server's workers and `pelletdem run --local` share to execute a run:
# run ids, timestamps, the run's record built from the solver's result and the end-of-run
# write. Depends on the store and the solver only (no gRPC, no protobuf).
add_library(pelletdem_run run_record.cpp end_of_run.cpp)
target_include_directories(pelletdem_run PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(pelletdem_run PUBLIC pelletdem_store pelletdem_solver)
