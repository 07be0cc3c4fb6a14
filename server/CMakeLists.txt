# server/: agv_server_core (vehicle agents, no Beast); the HTTP/WebSocket layer and agvd follow.
agv_add_library(agv_server_core
  src/core/vehicle_agent.cpp
)
target_link_libraries(agv_server_core PUBLIC agv_planner agv_devices)
