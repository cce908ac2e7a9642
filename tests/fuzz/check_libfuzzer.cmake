# pelletdem_check_libfuzzer(OUT_VAR): finds clang++ and checks that it links a libFuzzer program
# with the sanitizers run-fuzz.sh uses (-fsanitize=fuzzer,address,undefined). Sets OUT_VAR to the
# compiler's path; otherwise stops the configure with one line that names what is missing.
function(pelletdem_check_libfuzzer out_var)
  set(hint "install clang and libclang-rt-14-dev (deploy/install-deps.sh), or configure with -DPELLETDEM_FUZZ=OFF")
  find_program(PELLETDEM_CLANGXX NAMES clang++ clang++-14)
  if(NOT PELLETDEM_CLANGXX)
    message(FATAL_ERROR " scenario_fuzz: clang++ not found: ${hint}")
  endif()
  set(dir ${CMAKE_CURRENT_BINARY_DIR}/libfuzzer_check)
  file(MAKE_DIRECTORY ${dir})
  file(WRITE ${dir}/probe.cpp
       "#include <cstddef>\n#include <cstdint>\n"
       "extern \"C\" int LLVMFuzzerTestOneInput(const uint8_t*, size_t) { return 0; }\n")
  execute_process(COMMAND ${PELLETDEM_CLANGXX} -fsanitize=fuzzer,address,undefined probe.cpp -o probe
                  WORKING_DIRECTORY ${dir} RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
  if(NOT rc EQUAL 0)
    # the linker names each missing runtime archive ("cannot find .../libclang_rt.fuzzer-x86_64.a")
    string(REGEX MATCHALL "cannot find [^ \n:]+" found "${err}")
    set(missing "")
    foreach(line IN LISTS found)
      string(REGEX REPLACE "^cannot find " "" path "${line}")
      get_filename_component(name "${path}" NAME)
      list(APPEND missing "${name}")
    endforeach()
    list(JOIN missing ", " missing)
    if(missing)
      set(missing "missing ${missing}")
    else()
      string(REGEX MATCH "[^\n]*error[^\n]*" missing "${err}")
    endif()
    # indented: CMake prints the message as it is, on one line
    message(FATAL_ERROR " scenario_fuzz: ${PELLETDEM_CLANGXX} cannot link a libFuzzer program (${missing}): ${hint}")
  endif()
  set(${out_var} ${PELLETDEM_CLANGXX} PARENT_SCOPE)
endfunction()
