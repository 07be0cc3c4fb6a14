# libFuzzer targets for every wire decoder: cmake -DAGV_BUILD_FUZZERS=ON with clang (scripts/test.sh
# builds them in build-fuzz/ and runs each for a bounded time, seeded with the real recordings).
if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang" OR NOT AGV_SANITIZE MATCHES "fuzzer-no-link")
  message(FATAL_ERROR "AGV_BUILD_FUZZERS needs CXX=clang++ and AGV_SANITIZE=address,undefined,fuzzer-no-link")
endif()
foreach(target sopas_fuzz nav200_fuzz)
  add_executable(${target} ${target}.cpp)
  target_link_libraries(${target} PRIVATE agv_device_codecs agv_warnings agv_options)
  # The libraries are instrumented through AGV_SANITIZE=address,undefined,fuzzer-no-link.
  target_link_options(${target} PRIVATE -fsanitize=fuzzer)
endforeach()
