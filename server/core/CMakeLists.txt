# agv_server_core: the fleet manager, the stream hub, the site map and the periodic workers.
agv_add_library(agv_server_core
  src/fleet.cpp
  src/json_codec.cpp
  src/stream.cpp
)
find_package(nlohmann_json 3 REQUIRED)
find_package(Threads REQUIRED)
target_link_libraries(agv_server_core PUBLIC agv_vehicle agv_db Threads::Threads PRIVATE nlohmann_json::nlohmann_json)
