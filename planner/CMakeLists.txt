# agv_planner: grid map, cost model, inflation, A*, D*, D* Lite, map file formats.
# Depends on std only (no I/O beyond map files, no threads, no logging).
agv_add_library(agv_planner
  src/astar.cpp
  src/bucket_queue.cpp
  src/clearance.cpp
  src/dstar.cpp
  src/dstar_lite.cpp
  src/grid_graph.cpp
  src/inflation.cpp
  src/localization.cpp
  src/map_generator.cpp
  src/map_io.cpp
  src/occupancy_grid.cpp
  src/path_follower.cpp
  src/path_join.cpp
  src/planner.cpp
  src/running_stats.cpp
  src/scan_mapper.cpp
  src/scenario_runner.cpp
)

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
target_link_libraries(agv_planner PUBLIC Eigen3::Eigen)

# agv_cli: how the tools (agv-plan, agv-devtool, agv-sim, agvd) word a command-line error;
# header-only on CLI11 (Debian libcli11-dev). Consumers find CLI11 themselves too (its imported
# target is seen only where it was found).
find_package(CLI11 CONFIG REQUIRED)
add_library(agv_cli INTERFACE)
target_include_directories(agv_cli INTERFACE ${CMAKE_CURRENT_SOURCE_DIR}/tools/cli)
target_link_libraries(agv_cli INTERFACE CLI11::CLI11)

if(AGV_BUILD_TOOLS)
  find_package(ZLIB REQUIRED)
  find_package(CLI11 CONFIG REQUIRED)  # Debian libcli11-dev; header-only, used by agv_plan.cpp alone
  add_executable(agv-plan tools/agv_plan.cpp tools/render.cpp tools/json_writer.cpp)
  target_link_libraries(agv-plan PRIVATE agv_planner ZLIB::ZLIB agv_cli CLI11::CLI11 agv_warnings agv_options)
endif()
