# agv_vehicle: one vehicle's navigation loop (the agent wiring the drivers to the planner) and the
# runtime that runs it in its own thread. Planner and devices only: no server, no database.
agv_add_library(agv_vehicle
  src/agent.cpp
  src/runtime.cpp
  src/vehicle_config.cpp
  src/vehicle_io.cpp
)
find_package(Threads REQUIRED)
target_link_libraries(agv_vehicle PUBLIC agv_planner agv_devices Threads::Threads)
