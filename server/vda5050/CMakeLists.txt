# agv_vda5050: VDA 5050 2.0.0 over MQTT (issue 17): the MQTT client (libmosquitto), the messages,
# the vehicle side (one vehicle's loop as a VDA 5050 AGV: agv-vehicle) and the master side
# (a VDA 5050 AGV as one of the fleet's vehicles).
find_package(PkgConfig REQUIRED)
pkg_check_modules(MOSQUITTO REQUIRED IMPORTED_TARGET libmosquitto)
find_package(nlohmann_json 3 REQUIRED)
find_package(Threads REQUIRED)
agv_add_library(agv_vda5050
  src/agv.cpp
  src/master.cpp
  src/messages.cpp
  src/mqtt.cpp
)
target_link_libraries(agv_vda5050 PUBLIC agv_vehicle nlohmann_json::nlohmann_json Threads::Threads PRIVATE PkgConfig::MOSQUITTO)

# agv-vehicle: one vehicle's loop as a VDA 5050 AGV (with --sim, over its own simulated world).
if(AGV_BUILD_TOOLS)
  find_package(CLI11 CONFIG REQUIRED)
  add_executable(agv-vehicle tools/agv_vehicle.cpp)
  target_compile_definitions(agv-vehicle PRIVATE AGV_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  target_link_libraries(agv-vehicle PRIVATE agv_vda5050 agv_sim agv_server_site agv_cli CLI11::CLI11 agv_warnings agv_options)
endif()
