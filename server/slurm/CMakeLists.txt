# pelletdem_slurm: the Slurm executor (a run is a batch job; sbatch, squeue, scancel started
# without a shell) and the files a job shares with the server in the store. No gRPC.
add_library(pelletdem_slurm command.cpp job_files.cpp slurm_executor.cpp)
target_include_directories(pelletdem_slurm PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(pelletdem_slurm PUBLIC pelletdem_manager pelletdem_run pelletdem_store spdlog::spdlog)
