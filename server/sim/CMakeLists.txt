# agv_sim: the simulated world (hidden static and moving obstacles), the site (the world with one
# emulator per device on loopback), scenario files and random scenarios, the lockstep runner and
# the fault trials; agv-sim. agvd reaches it only from its composition (app/) under --sim.
agv_add_library(agv_sim
  src/fault_trial.cpp
  src/runner.cpp
  src/scenario.cpp
  src/scenario_file.cpp
  src/sim_control.cpp
  src/site.cpp
  src/world.cpp
)
find_package(nlohmann_json 3 REQUIRED)
target_link_libraries(agv_sim PUBLIC agv_planner agv_emulators agv_vehicle agv_server_site PRIVATE nlohmann_json::nlohmann_json)

if(AGV_BUILD_TOOLS)
  find_package(CLI11 CONFIG REQUIRED)  # Debian libcli11-dev; header-only, used by agv_sim.cpp alone
  add_executable(agv-sim tools/agv_sim.cpp)
  target_link_libraries(agv-sim PRIVATE agv_sim agv_sim_fleet nlohmann_json::nlohmann_json agv_cli CLI11::CLI11 agv_warnings agv_options)
endif()
