# agv_sim_fleet: the deterministic fleet simulation (agv-sim fleet): the real fleet manager with
# traffic control (server/core) over the simulator's lockstep site (server/sim). A composition of
# the two, as agvd's main is: the simulator library itself knows no fleet or database.
agv_add_library(agv_sim_fleet
  src/fleet_run.cpp
)
target_link_libraries(agv_sim_fleet PUBLIC agv_sim agv_server_core agv_db)
