# server/: agv_server_core (vehicle agents, the simulation runner, scenario files), agv_server
# (fleet manager, REST API, HTTP server: Beast in http_server.cpp only) and the agvd executable.
agv_add_library(agv_server_core
  src/core/fault_trial.cpp
  src/core/scenario_file.cpp
  src/core/sim_runner.cpp
  src/core/vehicle_agent.cpp
  src/core/vehicle_io.cpp
)
find_package(nlohmann_json 3 REQUIRED)
target_link_libraries(agv_server_core PUBLIC agv_planner agv_devices agv_sim PRIVATE nlohmann_json::nlohmann_json)

find_package(Boost 1.74 REQUIRED)
find_package(OpenSSL REQUIRED)
agv_add_library(agv_server
  src/api/api.cpp
  src/api/auth.cpp
  src/fleet/fleet.cpp
  src/net/static_files.cpp
)
# The network layer: the only Boost.Beast code, three translation units (builds run on two cores).
agv_add_library(agv_server_net
  src/net/listener.cpp
  src/net/http_session.cpp
  src/net/ws_session.cpp
)
target_link_libraries(agv_server PUBLIC agv_server_core agv_db PRIVATE OpenSSL::Crypto nlohmann_json::nlohmann_json)
target_link_libraries(agv_server_net PUBLIC agv_server PRIVATE Boost::headers OpenSSL::SSL OpenSSL::Crypto)
# Asio and Beast inlined into these files trip GCC 12 (-Wnull-dereference in the scheduler,
# -Wmaybe-uninitialized in the parser under -O2 and sanitizers): false positives in their headers.
set_source_files_properties(src/net/listener.cpp src/net/http_session.cpp src/net/ws_session.cpp
                            PROPERTIES COMPILE_OPTIONS "-Wno-null-dereference;-Wno-maybe-uninitialized")
find_package(Threads REQUIRED)
target_link_libraries(agv_server PUBLIC Threads::Threads)

add_executable(agvd tools/agvd.cpp)
target_compile_definitions(agvd PRIVATE AGV_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
target_link_libraries(agvd PRIVATE agv_server_net agv_server agv_warnings agv_options)

if(AGV_BUILD_TOOLS)
  find_package(nlohmann_json 3 REQUIRED)
  add_executable(agv-sim tools/agv_sim.cpp)
  target_link_libraries(agv-sim PRIVATE agv_server_core agv_sim nlohmann_json::nlohmann_json agv_warnings agv_options)
endif()
