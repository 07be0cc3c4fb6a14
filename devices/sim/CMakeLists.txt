# agv_sim: the simulated world (ground truth, hidden obstacles, vehicles, sensors by ray casting)
# that feeds the device emulators. Uses the planner's OccupancyGrid type and map files only.
agv_add_library(agv_sim
  src/scenario.cpp
  src/site.cpp
  src/world.cpp
)
target_link_libraries(agv_sim PUBLIC agv_planner agv_devices)
