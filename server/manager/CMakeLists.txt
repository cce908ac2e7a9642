# pelletdem_manager: the units the run manager coordinates: the queue and its admission, the
# worker pool and its thread lending, a run's execution, the watch fan-out, persistence
# through a RunStore, the restart's recovery and the watchdog. No gRPC, no protobuf: each is
# tested on MemoryRunStore (tests/server/manager).
add_library(pelletdem_manager live_run.cpp run_queue.cpp worker_pool.cpp run_execution.cpp watch_fanout.cpp
                              run_persistence.cpp recovery.cpp watchdog.cpp)
target_include_directories(pelletdem_manager PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(pelletdem_manager PUBLIC pelletdem_run pelletdem_store pelletdem_solver spdlog::spdlog)
