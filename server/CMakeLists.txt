add_subdirectory(store)
add_subdirectory(run)
add_subdirectory(api)
add_subdirectory(manager)
add_subdirectory(slurm)

# pelletdem_server: the run manager (coordinating server/manager), the gRPC service and a
# Slurm job's run (run_job); pelletdemd: the daemon.
find_package(gRPC CONFIG REQUIRED)
add_library(pelletdem_server run_manager.cpp simulation_service.cpp sweeps.cpp run_job.cpp)
target_include_directories(pelletdem_server PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(pelletdem_server PUBLIC pelletdem_api pelletdem_slurm pelletdem_manager pelletdem_run pelletdem_store pelletdem_solver
                                              pelletdem_proto gRPC::grpc++ spdlog::spdlog)

add_executable(pelletdemd main.cpp)
target_link_libraries(pelletdemd PRIVATE pelletdem_server gRPC::grpc++_reflection CLI11::CLI11)
install(TARGETS pelletdemd RUNTIME DESTINATION bin)
