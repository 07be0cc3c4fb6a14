# server/: agv_server_core (vehicle agents, no Beast); the HTTP/WebSocket layer and agvd follow.
agv_add_library(agv_server_core
  src/core/scenario_file.cpp
  src/core/sim_runner.cpp
  src/core/vehicle_agent.cpp
)
find_package(nlohmann_json 3 REQUIRED)
target_link_libraries(agv_server_core PUBLIC agv_planner agv_devices agv_sim PRIVATE nlohmann_json::nlohmann_json)

if(AGV_BUILD_TOOLS)
  find_package(nlohmann_json 3 REQUIRED)
  add_executable(agv-sim tools/agv_sim.cpp)
  target_link_libraries(agv-sim PRIVATE agv_server_core agv_sim nlohmann_json::nlohmann_json agv_warnings agv_options)
endif()
