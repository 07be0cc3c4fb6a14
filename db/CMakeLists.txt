# db/: agv_db, the SQLite persistence of agvd (schema migrations, missions and their history,
# API keys, maps, stations, settings): all of agvd's SQL lives here.
# Knows nothing of the server, the devices or the planner.
find_package(SQLite3 REQUIRED)
agv_add_library(agv_db
  src/database.cpp
  src/key_store.cpp
  src/map_store.cpp
  src/mission_store.cpp
  src/station_store.cpp
)
target_link_libraries(agv_db PUBLIC SQLite::SQLite3)
