# agvd: arguments, signals and composition.
find_package(CLI11 CONFIG REQUIRED)  # Debian libcli11-dev; header-only
add_executable(agvd agvd.cpp)
target_compile_definitions(agvd PRIVATE AGV_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
target_link_libraries(agvd PRIVATE agv_server_net agv_server_api agv_server_core agv_sim agv_vda5050 agv_cli CLI11::CLI11 agv_warnings agv_options)
