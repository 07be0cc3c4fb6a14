# agv_server_api: REST API v1 (one route table, one file per resource), problem+json, the JSON
# codecs, API keys. No sockets: the network layer hands it requests.
find_package(nlohmann_json 3 REQUIRED)
find_package(OpenSSL REQUIRED)
agv_add_library(agv_server_api
  src/api.cpp
  src/auth.cpp
  src/keys.cpp
  src/maps.cpp
  src/missions.cpp
  src/problem.cpp
  src/router.cpp
  src/sim.cpp
  src/stream.cpp
  src/stations.cpp
  src/system.cpp
  src/vehicles.cpp
)
target_link_libraries(agv_server_api PUBLIC agv_server_core PRIVATE OpenSSL::Crypto nlohmann_json::nlohmann_json)
