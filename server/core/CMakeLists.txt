# agv_server_site: the description of a site (real or simulated: map, stations, vehicles with
# their devices) and the reader of site files, without simulator types; the simulator's scenario
# files build on it, so it knows no database (planner and vehicle only).
find_package(nlohmann_json 3 REQUIRED)
agv_add_library(agv_server_site
  src/site_file.cpp
)
target_link_libraries(agv_server_site PUBLIC agv_planner agv_vehicle nlohmann_json::nlohmann_json)

# agv_server_core: the fleet manager, the stream hub, the site map and the periodic workers.
agv_add_library(agv_server_core
  src/fleet.cpp
  src/json_codec.cpp
  src/log.cpp
  src/site_map.cpp
  src/stream.cpp
  src/traffic.cpp
)
find_package(nlohmann_json 3 REQUIRED)
find_package(Threads REQUIRED)
target_link_libraries(agv_server_core PUBLIC agv_server_site agv_vehicle agv_db Threads::Threads nlohmann_json::nlohmann_json)
