# pelletdem_solver: pure C++ (Eigen, spdlog, OpenMP); no gRPC, no HDF5, no I/O but observers.
add_library(pelletdem_solver
  materials.cpp
  normal_impact.cpp
  clump_template.cpp
  pellet_models.cpp
  walls/mesh.cpp
  bonds/bonds.cpp
  simulation.cpp
  core/world_builder.cpp
  core/reorder.cpp
  core/checkpoint.cpp
  neighbour/neighbour_search.cpp
  neighbour/pair_search_kernel.cpp
  contact/pair_stage.cpp
  contact/pair_contact_batch.cpp
  walls/wall_stage.cpp
  bonds/bond_stage.cpp
  integrate/integrate.cpp
  integrate/body_drift_batch.cpp
  parallel/force_pass.cpp
  probe.cpp
  force_statistics.cpp
  scenarios/scenario.cpp
  scenarios/world_setup.cpp
  scenarios/pellet_sample.cpp
  scenarios/tumbling_can.cpp
  scenarios/scenario_run.cpp
  scenarios/angle_of_repose.cpp
  scenarios/calibration.cpp
  scenarios/calibration_scenarios.cpp
  scenarios/chute_layout.cpp
  scenarios/chutes.cpp
  scenarios/fidelity.cpp
  bench_cases.cpp
)
target_include_directories(pelletdem_solver PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(pelletdem_solver PUBLIC Eigen3::Eigen spdlog::spdlog OpenMP::OpenMP_CXX)
target_compile_definitions(pelletdem_solver PUBLIC PELLETDEM_VERSION="${PROJECT_VERSION}")
# sqrt without the errno branch (the solver never reads errno): the bond and contact loops are
# bound by sqrt/div latency
target_compile_options(pelletdem_solver PRIVATE -fno-math-errno)
# the batched contact kernel computes every lane's divisions and roots and then selects: without
# -fno-trapping-math the compiler may not hoist them out of the selects, and the loop would not
# be vectorised (no result changes: the IEEE operations are the same, only their exceptions'
# flags are not kept)
set_source_files_properties(contact/pair_contact_batch.cpp integrate/body_drift_batch.cpp neighbour/pair_search_kernel.cpp PROPERTIES COMPILE_OPTIONS "-fno-trapping-math;-ffp-contract=off")
