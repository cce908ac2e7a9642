# Server tests (tests/server mirrors server/).
find_package(GTest REQUIRED)
find_package(HDF5 REQUIRED COMPONENTS C)
include(GoogleTest)

# store_tests: the HDF5 results store; the layout is checked with the raw HDF5 C API.
add_executable(store_tests store/results_store_test.cpp)
target_link_libraries(store_tests PRIVATE pelletdem_store HDF5::HDF5 GTest::gtest_main)
gtest_discover_tests(store_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 300)

# run_tests: server/run: run ids, timestamps, the record from an outcome, the end-of-run write,
# the one-file write of run --local.
if(TARGET pelletdem_run)
  add_executable(run_tests run/run_file_test.cpp run/run_record_test.cpp)
  target_link_libraries(run_tests PRIVATE pelletdem_run GTest::gtest_main)
  gtest_discover_tests(run_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 120)
endif()

# manager_tests: the units of server/manager without the gRPC service: the queue, the worker
# pool, the watch fan-out, persistence and the restart's recovery on MemoryRunStore, the
# watchdog one look at a time.
if(TARGET pelletdem_manager)
  add_executable(manager_tests
      manager/recovery_test.cpp
      manager/run_execution_test.cpp
      manager/run_persistence_test.cpp
      manager/run_queue_test.cpp
      manager/watch_fanout_test.cpp
      manager/watchdog_test.cpp
      manager/worker_pool_test.cpp)
  target_link_libraries(manager_tests PRIVATE pelletdem_manager GTest::gtest_main)
  gtest_discover_tests(manager_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 120)
endif()

# slurm_tests: server/slurm without a cluster (the sbatch argv, a refused sbatch, the job files,
# commands without a shell); python_slurm_test below runs the executor on a cluster.
if(TARGET pelletdem_slurm)
  add_executable(slurm_tests slurm/slurm_executor_test.cpp)
  target_link_libraries(slurm_tests PRIVATE pelletdem_slurm GTest::gtest_main)
  gtest_discover_tests(slurm_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 120)
endif()

# api_tests: validation and conversion (server/api): the table of bad requests, each refused
# with its field path; defaults; the comparison table.
if(TARGET pelletdem_api)
  add_executable(api_tests api/scenario_api_test.cpp api/sweep_api_test.cpp)
  target_link_libraries(api_tests PRIVATE pelletdem_api GTest::gtest_main)
  gtest_discover_tests(api_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 120)
endif()

# run_manager_tests: the run manager in process with the real solver. On the real store: the
# watchdog's memory stop, the journal at a restart. On MemoryRunStore: a run's life, cancels, a
# refused end-of-run write, what a restart finds.
if(TARGET pelletdem_server)
  add_executable(run_manager_tests run_manager_test.cpp run_manager_memory_test.cpp)
  target_link_libraries(run_manager_tests PRIVATE pelletdem_server GTest::gtest_main)
  gtest_discover_tests(run_manager_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 300)
endif()

# service_tests: the real pelletdemd (port 0, temporary store) driven by the real pelletdem.
if(TARGET pelletdemd)
  add_executable(service_tests service_integration_test.cpp)
  target_link_libraries(service_tests PRIVATE pelletdem_store GTest::gtest_main)
  target_include_directories(service_tests PRIVATE ${PROJECT_SOURCE_DIR})  # process_harness.hpp
  target_compile_definitions(service_tests PRIVATE PELLETDEMD_BIN="$<TARGET_FILE:pelletdemd>"
                                                   PELLETDEM_BIN="$<TARGET_FILE:pelletdem>")
  add_dependencies(service_tests pelletdemd pelletdem)
  gtest_discover_tests(service_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 300)

  # python_service_test (tests/python): stubs generated at test time with Debian's protoc and
  # grpc_python_plugin; health, reflection, SubmitRun and a streamed WatchRun.
  find_program(PELLETDEM_GRPC_PYTHON_PLUGIN grpc_python_plugin)
  find_program(PELLETDEM_PROTOC protoc)
  find_program(PELLETDEM_SYSTEM_PYTHON python3 PATHS /usr/bin NO_DEFAULT_PATH)
  if(NOT PELLETDEM_SYSTEM_PYTHON)
    find_program(PELLETDEM_SYSTEM_PYTHON python3)
  endif()
  if(PELLETDEM_GRPC_PYTHON_PLUGIN AND PELLETDEM_PROTOC AND PELLETDEM_SYSTEM_PYTHON)
    execute_process(COMMAND ${PELLETDEM_SYSTEM_PYTHON} -c "import grpc, google.protobuf"
                    RESULT_VARIABLE PELLETDEM_PY_GRPC OUTPUT_QUIET ERROR_QUIET)
    if(PELLETDEM_PY_GRPC EQUAL 0)
      add_test(NAME python_service_test
               COMMAND ${PELLETDEM_SYSTEM_PYTHON} ${PROJECT_SOURCE_DIR}/tests/python/test_service.py
                       --pelletdemd $<TARGET_FILE:pelletdemd>
                       --protoc ${PELLETDEM_PROTOC}
                       --grpc-python-plugin ${PELLETDEM_GRPC_PYTHON_PLUGIN}
                       --proto-dir ${PROJECT_SOURCE_DIR}/proto)
      set_tests_properties(python_service_test PROPERTIES TIMEOUT 300)
      # faults: a full store (a 16 MiB tmpfs) with the end states intact after a
      # restart, health and UNAVAILABLE; WatchRun streams shared fairly between two clients
      add_test(NAME python_fault_test
               COMMAND ${PELLETDEM_SYSTEM_PYTHON} ${PROJECT_SOURCE_DIR}/tests/python/test_faults.py
                       --pelletdemd $<TARGET_FILE:pelletdemd>
                       --protoc ${PELLETDEM_PROTOC}
                       --grpc-python-plugin ${PELLETDEM_GRPC_PYTHON_PLUGIN}
                       --proto-dir ${PROJECT_SOURCE_DIR}/proto)
      set_tests_properties(python_fault_test PROPERTIES TIMEOUT 300)
      # crash safety: 20 SIGKILLs at random moments while runs compute and files are written
      add_test(NAME python_kill_test
               COMMAND ${PELLETDEM_SYSTEM_PYTHON} ${PROJECT_SOURCE_DIR}/tests/python/test_kill.py
                       --pelletdemd $<TARGET_FILE:pelletdemd>
                       --protoc ${PELLETDEM_PROTOC}
                       --grpc-python-plugin ${PELLETDEM_GRPC_PYTHON_PLUGIN}
                       --proto-dir ${PROJECT_SOURCE_DIR}/proto --kills 20)
      set_tests_properties(python_kill_test PROPERTIES TIMEOUT 300)
      # --executor slurm against a one-machine cluster (deploy/slurm/local-cluster.sh), started
      # and stopped by a fixture; the test skips (77) without the Slurm packages
      if(TARGET pelletdem)
        set(PELLETDEM_SLURM_DIR ${CMAKE_BINARY_DIR}/slurm-cluster)
        add_test(NAME slurm_cluster_start
                 COMMAND bash ${PROJECT_SOURCE_DIR}/tests/slurm/cluster_fixture.sh start ${PELLETDEM_SLURM_DIR})
        add_test(NAME slurm_cluster_stop
                 COMMAND bash ${PROJECT_SOURCE_DIR}/tests/slurm/cluster_fixture.sh stop ${PELLETDEM_SLURM_DIR})
        set_tests_properties(slurm_cluster_start PROPERTIES FIXTURES_SETUP slurm_cluster TIMEOUT 60
                             RESOURCE_LOCK slurm_cluster)
        set_tests_properties(slurm_cluster_stop PROPERTIES FIXTURES_CLEANUP slurm_cluster TIMEOUT 60
                             RESOURCE_LOCK slurm_cluster)
        add_test(NAME python_slurm_test
                 COMMAND ${PELLETDEM_SYSTEM_PYTHON} ${PROJECT_SOURCE_DIR}/tests/python/test_slurm.py
                         --pelletdemd $<TARGET_FILE:pelletdemd> --pelletdem $<TARGET_FILE:pelletdem>
                         --protoc ${PELLETDEM_PROTOC}
                         --grpc-python-plugin ${PELLETDEM_GRPC_PYTHON_PLUGIN}
                         --proto-dir ${PROJECT_SOURCE_DIR}/proto)
        set_tests_properties(python_slurm_test PROPERTIES TIMEOUT 300 SKIP_RETURN_CODE 77
                             FIXTURES_REQUIRED slurm_cluster RESOURCE_LOCK slurm_cluster
                             ENVIRONMENT SLURM_CONF=${PELLETDEM_SLURM_DIR}/slurm.conf)
      endif()
      # the Python example (examples/python) against a real server
      add_test(NAME python_example_test
               COMMAND ${PELLETDEM_SYSTEM_PYTHON} ${PROJECT_SOURCE_DIR}/tests/python/test_example.py
                       --pelletdemd $<TARGET_FILE:pelletdemd>
                       --protoc ${PELLETDEM_PROTOC}
                       --grpc-python-plugin ${PELLETDEM_GRPC_PYTHON_PLUGIN}
                       --proto-dir ${PROJECT_SOURCE_DIR}/proto)
      set_tests_properties(python_example_test PROPERTIES TIMEOUT 300)
      # the Python package (python/): pip install ./python into a fresh virtual environment, then
      # submit, watch and read a quick can from the installed package
      execute_process(COMMAND ${PELLETDEM_SYSTEM_PYTHON} -c "import venv, setuptools, wheel, h5py, numpy"
                      RESULT_VARIABLE PELLETDEM_PY_PACKAGING OUTPUT_QUIET ERROR_QUIET)
      if(PELLETDEM_PY_PACKAGING EQUAL 0)
        add_test(NAME python_package_test
                 COMMAND ${PELLETDEM_SYSTEM_PYTHON} ${PROJECT_SOURCE_DIR}/tests/python/test_package.py
                         --pelletdemd $<TARGET_FILE:pelletdemd> --python ${PELLETDEM_SYSTEM_PYTHON})
        set_tests_properties(python_package_test PROPERTIES TIMEOUT 400
                             ENVIRONMENT "PROTOC=${PELLETDEM_PROTOC};GRPC_PYTHON_PLUGIN=${PELLETDEM_GRPC_PYTHON_PLUGIN}")
      else()
        message(WARNING "python3-venv, python3-setuptools, python3-wheel, python3-h5py or python3-numpy missing: python_package_test skipped")
      endif()
      # pelletdem report: the HTML page of three short runs, opened in headless Chromium
      # (screenshot checked; the test says SKIP for that part where chromium is missing)
      if(TARGET pelletdem)
        find_program(PELLETDEM_CHROMIUM chromium)
        add_test(NAME python_report_test
                 COMMAND ${PELLETDEM_SYSTEM_PYTHON} ${PROJECT_SOURCE_DIR}/tests/python/test_report.py
                         --pelletdem $<TARGET_FILE:pelletdem> --pelletdemd $<TARGET_FILE:pelletdemd>
                         --chromium "$<$<BOOL:${PELLETDEM_CHROMIUM}>:${PELLETDEM_CHROMIUM}>")
        set_tests_properties(python_report_test PROPERTIES TIMEOUT 400)
      endif()
      # particle snapshots: the XDMF sidecar read by meshio, the VTK export by VTK itself
      execute_process(COMMAND ${PELLETDEM_SYSTEM_PYTHON} -c "import meshio, vtk, h5py"
                      RESULT_VARIABLE PELLETDEM_PY_VIS OUTPUT_QUIET ERROR_QUIET)
      if(PELLETDEM_PY_VIS EQUAL 0 AND TARGET pelletdem)
        add_test(NAME python_snapshots_test
                 COMMAND ${PELLETDEM_SYSTEM_PYTHON} ${PROJECT_SOURCE_DIR}/tests/python/test_snapshots.py
                         --pelletdem $<TARGET_FILE:pelletdem> --pelletdemd $<TARGET_FILE:pelletdemd>)
        set_tests_properties(python_snapshots_test PROPERTIES TIMEOUT 300)
      else()
        message(WARNING "python3-meshio or the vtk module (python3-paraview) missing: python_snapshots_test skipped")
      endif()
    else()
      message(WARNING "python3-grpcio missing: python_service_test skipped")
    endif()
  else()
    message(WARNING "protoc, grpc_python_plugin or python3 missing: python_service_test skipped")
  endif()

  # ParaView itself opens the snapshots: pvpython reads the .pvd collections of `pelletdem
  # export` and the XDMF sidecar, pvbatch renders one (under xvfb-run). Without ParaView the test
  # reports itself skipped with a line saying so (pvpython is looked up when it runs, so a later
  # apt-get install needs no new configure).
  if(PELLETDEM_SYSTEM_PYTHON AND TARGET pelletdem)
    add_test(NAME python_paraview_test
             COMMAND ${PELLETDEM_SYSTEM_PYTHON} ${PROJECT_SOURCE_DIR}/tests/python/test_paraview.py
                     --pelletdem $<TARGET_FILE:pelletdem>)
    set_tests_properties(python_paraview_test PROPERTIES TIMEOUT 240 SKIP_RETURN_CODE 77)
  endif()
endif()

# report_html_tests: the report's page rendered from plain data (client/report_html.hpp)
if(TARGET pelletdem_report)
  add_executable(report_html_tests report_html_test.cpp)
  target_link_libraries(report_html_tests PRIVATE pelletdem_report GTest::gtest_main)
  gtest_discover_tests(report_html_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 60)
endif()

# calibrate_tests: `pelletdem calibrate` against the real pelletdemd (a two-point sweep of
# shrunken ledge-test / lifting-can runs) and its refused option values.
if(TARGET pelletdemd)
  add_executable(calibrate_tests calibrate_cli_test.cpp)
  target_link_libraries(calibrate_tests PRIVATE pelletdem_proto GTest::gtest_main)
  target_include_directories(calibrate_tests PRIVATE ${PROJECT_SOURCE_DIR})  # process_harness.hpp
  target_compile_definitions(calibrate_tests PRIVATE PELLETDEMD_BIN="$<TARGET_FILE:pelletdemd>"
                                                     PELLETDEM_BIN="$<TARGET_FILE:pelletdem>")
  add_dependencies(calibrate_tests pelletdemd pelletdem)
  gtest_discover_tests(calibrate_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 300)
endif()
