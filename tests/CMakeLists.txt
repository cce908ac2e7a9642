find_package(GTest REQUIRED)
include(GoogleTest)

# Solver tests: pure physics against closed forms (tests/solver/*_test.cpp).
add_executable(solver_tests
    solver/angle_of_repose_test.cpp
    solver/batch_test.cpp
    solver/bench_cases_test.cpp
    solver/body_drift_batch_test.cpp
    solver/bonds_test.cpp
    solver/bulk_test.cpp
    solver/checkpoint_test.cpp
    solver/chung_ooi_test.cpp
    solver/chutes_test.cpp
    solver/clumps_test.cpp
    solver/energy_test.cpp
    solver/force_statistics_test.cpp
    solver/golden_test.cpp
    solver/neighbor_list_test.cpp
    solver/pair_contact_batch_test.cpp
    solver/linear_spring_dashpot_test.cpp
    solver/pair_search_kernel_test.cpp
    solver/pellet_models_test.cpp
    solver/periodic_test.cpp
    solver/probe_test.cpp
    solver/reorder_test.cpp
    solver/smoke_test.cpp
    solver/snapshot_test.cpp
    solver/spin_barrier_test.cpp
    solver/team_trials_test.cpp
    solver/thread_balance_test.cpp
    solver/tumbling_can_test.cpp
    solver/vec_test.cpp
    solver/walls_test.cpp)
target_link_libraries(solver_tests PRIVATE pelletdem_solver GTest::gtest GTest::gtest_main)
# golden_test.cpp reads (and on request writes) tests/solver/golden/state_digests.txt
target_compile_definitions(solver_tests PRIVATE PELLETDEM_TEST_SOURCE_DIR="${CMAKE_CURRENT_SOURCE_DIR}")
gtest_discover_tests(solver_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600)

if(PELLETDEM_WITH_SERVER AND EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/server/CMakeLists.txt)
  add_subdirectory(server)
endif()

# CLI verification: the real `pelletdem probe impact|roll` and `pelletdem pellets` against Hertz
# theory, and one-line errors for bad probe arguments (tests/cli/probe_cli_test.py).
find_package(Python3 COMPONENTS Interpreter)
if(Python3_Interpreter_FOUND AND TARGET pelletdem)
  add_test(NAME cli_probe
           COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/cli/probe_cli_test.py
                   $<TARGET_FILE:pelletdem>)
  set_tests_properties(cli_probe PROPERTIES TIMEOUT 300)
endif()

# Hostile input: libFuzzer (clang, ASan + UBSan) over the scenario JSON parsing and validation,
# for a bounded time (tests/fuzz/run-fuzz.sh builds the target against this build's libraries).
# Checked here, at configure time, that clang links a libFuzzer program: a missing compiler or
# runtime stops the configure with one line naming it, never a silent skip
# (-DPELLETDEM_FUZZ=OFF leaves the test out on purpose).
option(PELLETDEM_FUZZ "Build and run the scenario_fuzz test (clang++ and libclang-rt-14-dev)" ON)
if(PELLETDEM_FUZZ AND PELLETDEM_WITH_SERVER)
  include(${CMAKE_CURRENT_SOURCE_DIR}/fuzz/check_libfuzzer.cmake)
  pelletdem_check_libfuzzer(PELLETDEM_CLANGXX)
  add_test(NAME scenario_fuzz
           COMMAND ${CMAKE_COMMAND} -E env FUZZ_CXX=${PELLETDEM_CLANGXX}
                   bash ${CMAKE_CURRENT_SOURCE_DIR}/fuzz/run-fuzz.sh ${CMAKE_BINARY_DIR} 30)
  set_tests_properties(scenario_fuzz PROPERTIES TIMEOUT 300 PROCESSORS 1)
  # SubmitRun requests in protobuf's wire format through validation and admission
  add_test(NAME submit_fuzz
           COMMAND ${CMAKE_COMMAND} -E env FUZZ_CXX=${PELLETDEM_CLANGXX}
                   bash ${CMAKE_CURRENT_SOURCE_DIR}/fuzz/run-fuzz.sh ${CMAKE_BINARY_DIR} 30 submit_fuzz)
  set_tests_properties(submit_fuzz PROPERTIES TIMEOUT 300 PROCESSORS 1)
endif()

# The paper's findings judged against a comparison table (examples/python/paper_verdict.py).
if(Python3_Interpreter_FOUND)
  add_test(NAME python_verdict_test COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/python/test_verdict.py)
  set_tests_properties(python_verdict_test PROPERTIES TIMEOUT 60)
endif()

# The manual names every scenario field and every CLI / pelletdemd command and option.
if(Python3_Interpreter_FOUND AND TARGET pelletdem AND TARGET pelletdemd)
  add_test(NAME docs_manual
           COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/docs/test_manual.py
                   ${PROJECT_SOURCE_DIR}/docs/manual.md ${PROJECT_SOURCE_DIR}/proto/pelletdem/v1/scenario.proto
                   $<TARGET_FILE:pelletdem> $<TARGET_FILE:pelletdemd>)
  set_tests_properties(docs_manual PROPERTIES TIMEOUT 120)
endif()
