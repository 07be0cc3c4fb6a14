cmake_minimum_required(VERSION 3.25)
project(agvd VERSION 0.1.0 LANGUAGES CXX)

# Top-level build of agvd. One static library per folder (see shared/STYLE.md); folders are added
# in dependency order. Executables land in build/bin/.

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)
set(CMAKE_ARCHIVE_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)

option(AGV_WARNINGS_AS_ERRORS "Treat compiler warnings as errors" ${PROJECT_IS_TOP_LEVEL})
set(AGV_SANITIZE "" CACHE STRING "Sanitizers to build with: empty, address,undefined or thread")
option(AGV_ENABLE_CCACHE "Use ccache when it is installed" ON)
option(AGV_BUILD_TESTS "Build the Catch2 test executables" ON)
option(AGV_BUILD_TOOLS "Build the command-line tools (agv-plan, agv-devtool)" ON)
option(AGV_BUILD_FUZZERS "Build the libFuzzer targets (needs clang)" OFF)

include(cmake/AgvOptions.cmake)

add_subdirectory(planner)
add_subdirectory(devices)
add_subdirectory(db)
add_subdirectory(server)

if(AGV_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()

if(AGV_BUILD_FUZZERS)
  add_subdirectory(tests/fuzz)
endif()
