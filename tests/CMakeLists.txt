find_package(Catch2 2 REQUIRED)
include(Catch)

# Every discovered Catch2 entry must run a test case and every test case an assertion: Catch2 2.x
# exits 0 when a name matches no test case (catch_discover_tests splits names at ';', say) and
# passes a case that asserts nothing. Our main turns both into failures (support/catch_main.cpp);
# "ctest: an entry that runs nothing is red" proves it (tools/catch_guard_test.sh).
add_library(agv_catch_main STATIC support/catch_main.cpp)
target_link_libraries(agv_catch_main PUBLIC Catch2::Catch2 PRIVATE agv_options)
add_executable(catch_guard_probe support/catch_guard_probe.cpp)
target_link_libraries(catch_guard_probe PRIVATE agv_catch_main agv_warnings agv_options)
add_test(NAME "ctest: an entry that runs nothing is red"
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/tools/catch_guard_test.sh $<TARGET_FILE:catch_guard_probe> ${PROJECT_SOURCE_DIR})

# One executable per library (shared/STYLE.md 3.6). Tests read the public data from ../shared/data.
set(AGV_SHARED_DATA "${PROJECT_SOURCE_DIR}/../shared/data" CACHE PATH "shared test data (Moving AI maps, SICK recordings)")

add_executable(planner_tests
  planner/astar_test.cpp
  planner/bucket_queue_test.cpp
  planner/clearance_test.cpp
  planner/dstar_lite_test.cpp
  planner/dstar_test.cpp
  planner/grid_graph_test.cpp
  planner/indexed_heap_test.cpp
  planner/key_heap_test.cpp
  planner/inflation_test.cpp
  planner/localization_test.cpp
  planner/map_io_test.cpp
  planner/movingai_benchmark_test.cpp
  planner/occupancy_grid_test.cpp
  planner/planner_test.cpp
  planner/path_follower_test.cpp
  planner/path_join_test.cpp
  planner/planner_property_test.cpp
  planner/running_stats_test.cpp
  planner/scan_mapper_test.cpp
  planner/scenario_runner_test.cpp
)
target_link_libraries(planner_tests PRIVATE agv_planner agv_catch_main agv_warnings agv_options)
target_compile_definitions(planner_tests PRIVATE AGV_SHARED_DATA="${AGV_SHARED_DATA}")
catch_discover_tests(planner_tests TEST_PREFIX "planner: " PROPERTIES TIMEOUT 600)

# The planner tool driven the way a user drives it.
if(AGV_BUILD_TOOLS)
  add_test(NAME "tool: agv-plan end to end"
           COMMAND ${CMAKE_COMMAND} -E env AGV_PLAN=$<TARGET_FILE:agv-plan> AGV_SHARED_DATA=${AGV_SHARED_DATA}
                   bash ${CMAKE_CURRENT_SOURCE_DIR}/tools/agv_plan_cli_test.sh)
  set_tests_properties("tool: agv-plan end to end" PROPERTIES TIMEOUT 900)
endif()

# The Moving AI maps in shared/data, every algorithm, through agv-plan bench: a spread sample of
# 1000 queries of each map (every query of the small ones; 100 under the sanitizers). Every query
# of every map, the way the benchmark runs: -DAGV_MOVINGAI_LIMIT=0 (about 15 minutes more on two
# cores), then ctest -R movingai.
if(AGV_BUILD_TOOLS)
  if(AGV_SANITIZE)
    set(movingai_default_limit 100)
  else()
    set(movingai_default_limit 1000)
  endif()
  set(AGV_MOVINGAI_LIMIT ${movingai_default_limit} CACHE STRING "Moving AI queries per map in the tests (0: every one)")
  set(movingai_limit ${AGV_MOVINGAI_LIMIT})
  set(movingai "${AGV_SHARED_DATA}/movingai")
  foreach(pair "arena.map|arena.map.scen" "ht_chantry.map|ht_chantry.map.scen" "maze512-1-0.map|maze512-1-0.map.scen"
               "random512-10-0.map|random512-10-0.map.scen" "Berlin_0_1024.map|Berlin_0_1024.map.scen"
               "warehouse-10-20-10-2-1.map|warehouse-10-20-10-2-1-even-1.scen")
    string(REPLACE "|" ";" parts "${pair}")
    list(GET parts 0 map)
    list(GET parts 1 scen)
    foreach(algo astar dstarlite dstar)
      add_test(NAME "movingai: ${map} ${algo}"
               COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/tools/movingai_bench_test.sh $<TARGET_FILE:agv-plan>
                       ${movingai}/${map} ${movingai}/${scen} ${algo} ${movingai_limit})
      set_tests_properties("movingai: ${map} ${algo}" PROPERTIES TIMEOUT 1200)
    endforeach()
  endforeach()
endif()

# Layering: planner/ must not include the server, Beast or JSON (shared/DESIGN.md).
add_test(NAME "layering: planner depends on std only"
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/tools/check_layering.sh ${PROJECT_SOURCE_DIR})

add_executable(devices_tests
  devices/io_test.cpp
  devices/lms151_driver_test.cpp
  devices/lms_scan_test.cpp
  devices/motor_driver_test.cpp
  devices/nav200_codec_test.cpp
  devices/nav200_driver_test.cpp
  devices/sopas_test.cpp
  devices/worker_test.cpp
)
target_link_libraries(devices_tests PRIVATE agv_devices agv_emulators agv_device_codecs agv_capture agv_catch_main agv_warnings agv_options)
target_compile_definitions(devices_tests PRIVATE AGV_SHARED_DATA="${AGV_SHARED_DATA}")
catch_discover_tests(devices_tests TEST_PREFIX "devices: " PROPERTIES TIMEOUT 600)

if(AGV_BUILD_TOOLS)
  add_test(NAME "tool: agv-devtool end to end"
           COMMAND ${CMAKE_COMMAND} -E env AGV_DEVTOOL=$<TARGET_FILE:agv-devtool> AGV_SHARED_DATA=${AGV_SHARED_DATA}
                   bash ${CMAKE_CURRENT_SOURCE_DIR}/tools/agv_devtool_cli_test.sh)
endif()

add_executable(sim_tests
  sim/site_test.cpp
  sim/world_test.cpp
)
target_link_libraries(sim_tests PRIVATE agv_sim agv_catch_main agv_warnings agv_options)
catch_discover_tests(sim_tests TEST_PREFIX "sim: " PROPERTIES TIMEOUT 600)

add_executable(db_tests
  db/database_test.cpp
)
target_link_libraries(db_tests PRIVATE agv_db agv_catch_main agv_warnings agv_options)
target_compile_definitions(db_tests PRIVATE AGV_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
catch_discover_tests(db_tests TEST_PREFIX "db: " PROPERTIES TIMEOUT 300)

# The server core without sockets: the fleet manager with fake vehicles, the site map.
add_executable(core_tests
  server/fleet_test.cpp
  server/site_map_test.cpp
  server/traffic_test.cpp
)
target_link_libraries(core_tests PRIVATE agv_server_core agv_catch_main agv_warnings agv_options)
catch_discover_tests(core_tests TEST_PREFIX "core: " PROPERTIES TIMEOUT 120)

add_executable(server_tests
  server/api_routes_test.cpp
  server/auth_test.cpp
  server/static_files_test.cpp
  server/stream_test.cpp
  server/vehicle_io_test.cpp
)
target_link_libraries(server_tests PRIVATE agv_server_net agv_server_api agv_server_core agv_emulators agv_catch_main agv_warnings agv_options)
catch_discover_tests(server_tests TEST_PREFIX "server: " PROPERTIES TIMEOUT 120)

# VDA 5050 over MQTT against a real Mosquitto (started by each test on a free loopback port).
add_executable(vda5050_tests
  vda5050/messages_test.cpp
  vda5050/mqtt_test.cpp
)
target_link_libraries(vda5050_tests PRIVATE agv_vda5050 agv_catch_main agv_warnings agv_options)
catch_discover_tests(vda5050_tests TEST_PREFIX "vda5050: " PROPERTIES TIMEOUT 120)
# agv-vehicle against vda-5050-lib's master controller, every message checked against the
# 2.0.0 schemas (real time: run alone).
# agvd as master control of vda-5050-lib's virtual AGVs; and agvd --sim --vda5050 with three
# agv-vehicle processes (real time, minutes: in the Release suite only).
if(AGV_BUILD_TOOLS)
  set(vda_node bash ${CMAKE_CURRENT_SOURCE_DIR}/tools/vda5050_node_test.sh $<TARGET_FILE:agv-vehicle> $<TARGET_FILE:agvd>)
  add_test(NAME "vda5050: agv-vehicle with vda-5050-lib's master controller, every message schema-valid"
           COMMAND ${vda_node} agv_vehicle.test.mjs)
  add_test(NAME "vda5050: agvd as master of vda-5050-lib's virtual AGVs: missions, broker restart, killed vehicle, garbage"
           COMMAND ${vda_node} agvd_master.test.mjs "virtual AGVs")
  set_tests_properties("vda5050: agv-vehicle with vda-5050-lib's master controller, every message schema-valid"
                       "vda5050: agvd as master of vda-5050-lib's virtual AGVs: missions, broker restart, killed vehicle, garbage"
                       PROPERTIES TIMEOUT 600 RUN_SERIAL TRUE)
  if(NOT AGV_SANITIZE)
    add_test(NAME "vda5050: agvd --sim --vda5050: three agv-vehicle processes, agvd and Mosquitto apart, missions completed"
             COMMAND ${vda_node} agvd_master.test.mjs "three agv-vehicle")
    set_tests_properties("vda5050: agvd --sim --vda5050: three agv-vehicle processes, agvd and Mosquitto apart, missions completed"
                         PROPERTIES TIMEOUT 900 RUN_SERIAL TRUE)
  endif()
endif()

add_executable(integration_tests
  integration/fault_policy_test.cpp
  integration/navigation_test.cpp
  integration/random_scenarios_test.cpp
)
target_link_libraries(integration_tests PRIVATE agv_server_core agv_sim agv_catch_main agv_warnings agv_options)
target_compile_definitions(integration_tests PRIVATE AGV_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
catch_discover_tests(integration_tests TEST_PREFIX "integration: " PROPERTIES TIMEOUT 600 RUN_SERIAL TRUE)

if(AGV_BUILD_TOOLS)
  add_test(NAME "tool: agv-sim end to end"
           COMMAND ${CMAKE_COMMAND} -E env AGV_SIM=$<TARGET_FILE:agv-sim> AGV_DEVTOOL=$<TARGET_FILE:agv-devtool>
                   bash ${CMAKE_CURRENT_SOURCE_DIR}/tools/agv_sim_cli_test.sh ${PROJECT_SOURCE_DIR})
  # Real time: run alone, so that a loaded machine does not starve the loop.
  set_tests_properties("tool: agv-sim end to end" PROPERTIES TIMEOUT 600 RUN_SERIAL TRUE)
endif()

# Fleet simulations on the lockstep clock (agv-sim fleet, issue 16): small scripted scenarios that
# each end with every mission completed and no contact, and the 3-vehicle warehouse with random
# missions (fewer under the sanitizers, which run the same loops several times slower).
if(AGV_BUILD_TOOLS)
  set(fleet_data ${CMAKE_CURRENT_SOURCE_DIR}/data/fleet)
  set(fleet_runner python3 ${CMAKE_CURRENT_SOURCE_DIR}/tools/fleet_scenario_test.py $<TARGET_FILE:agv-sim>)
  foreach(scenario IN ITEMS
      "head_on|two vehicles head-on in a one-lane aisle|--expect-deadlock"
      "column|two columns of two head-on in a one-lane aisle|--expect-deadlock"
      "wide_aisle|two vehicles head-on in an aisle wide enough for two pass each other there (--pass on)|--expect-deadlock,--max-mission-s,35|--pass,on"
      "crossing|four vehicles at a crossing in a cycle|--expect-wait"
      "station_held|a station held by a parked vehicle|--expect-wait"
      "dead_end|a dead end with a vehicle inside|--expect-wait"
      "dead_end_boxed|a dead end with an idle vehicle boxed in by the one at its mouth that waits for it|--expect-wait,--max-mission-s,120"
      "dead_end_handover|a mission to the end of a dead end where another stands idle is handed over to that one|--expect-wait,--expect-handover,--max-mission-s,20"
      "offline|a vehicle going offline in an aisle|--expect-wait"
      "person|a person standing in an aisle|"
      "one_way|a one-way aisle driven one way only, the way back round by the other|")
    string(REPLACE "|" ";" parts "${scenario}")
    list(GET parts 0 file)
    list(GET parts 1 what)
    list(GET parts 2 expect)
    string(REPLACE "," ";" expect "${expect}")  # several flags
    set(extra)  # more arguments for agv-sim fleet, if a fourth field gives them
    list(LENGTH parts fields)
    if(fields GREATER 3)
      list(GET parts 3 extra)
      string(REPLACE "," ";" extra "${extra}")
    endif()
    add_test(NAME "fleet: ${what}: every mission completed, no contact"
             COMMAND ${fleet_runner} ${CMAKE_CURRENT_BINARY_DIR}/fleet/${file} ${expect} --
                     --site ${fleet_data}/${file}.json --time-limit 400 ${extra})
    set_tests_properties("fleet: ${what}: every mission completed, no contact" PROPERTIES TIMEOUT 900)
  endforeach()
  # The control of the one-way check: without traffic control the shortest way is against it.
  add_test(NAME "fleet: a one-way aisle with --traffic off: the truth check sees it driven against"
           COMMAND ${fleet_runner} ${CMAKE_CURRENT_BINARY_DIR}/fleet/one_way_off --expect-against-one-way --
                   --site ${fleet_data}/one_way.json --time-limit 400 --traffic off)
  set_tests_properties("fleet: a one-way aisle with --traffic off: the truth check sees it driven against" PROPERTIES TIMEOUT 900)
  # The vehicles' loops of a step run side by side: the run must not depend on it.
  # Assignment by path length from a field of the whole map (--assign length; cost is the default).
  add_test(NAME "fleet: four vehicles at a crossing, assigned by path length: every mission completed, no contact"
           COMMAND ${fleet_runner} ${CMAKE_CURRENT_BINARY_DIR}/fleet/crossing_length --
                   --site ${fleet_data}/crossing.json --time-limit 400 --assign length)
  set_tests_properties("fleet: four vehicles at a crossing, assigned by path length: every mission completed, no contact" PROPERTIES TIMEOUT 900)
  add_test(NAME "fleet: the same run on 1 and 2 threads (four vehicles at a crossing)"
           COMMAND python3 ${CMAKE_CURRENT_SOURCE_DIR}/tools/fleet_threads_test.py $<TARGET_FILE:agv-sim>
                   ${CMAKE_CURRENT_BINARY_DIR}/fleet/threads -- --site ${fleet_data}/crossing.json --time-limit 400)
  set_tests_properties("fleet: the same run on 1 and 2 threads (four vehicles at a crossing)" PROPERTIES TIMEOUT 900)
  if(AGV_SANITIZE)
    set(fleet_missions 10)
  else()
    set(fleet_missions 30)
  endif()
  add_test(NAME "fleet: agv-sim fleet on the 3-vehicle warehouse, ${fleet_missions} missions at 12 per minute"
           COMMAND ${fleet_runner} ${CMAKE_CURRENT_BINARY_DIR}/fleet/warehouse --expect-wait --
                   --site ${PROJECT_SOURCE_DIR}/docker/scenarios/warehouse.json --missions ${fleet_missions} --rate 12 --seed 1)
  set_tests_properties("fleet: agv-sim fleet on the 3-vehicle warehouse, ${fleet_missions} missions at 12 per minute"
                       PROPERTIES TIMEOUT 1800)
endif()

# agvd's REST API over real sockets against agvd --sim (a plain HTTP client in Python).
add_test(NAME "api: agvd REST end to end"
         COMMAND python3 ${CMAKE_CURRENT_SOURCE_DIR}/api/agvd_api_test.py $<TARGET_FILE:agvd>)
set_tests_properties("api: agvd REST end to end" PROPERTIES TIMEOUT 600 RUN_SERIAL TRUE)
# A map imported and activated: refusals (403, 404, 409, 422 listing what it blocks), force, the
# stream's fresh snapshot, the session and the map list, a mission on it, and a restart.
add_test(NAME "api: a map imported and activated, driven, and kept across a restart"
         COMMAND python3 ${CMAKE_CURRENT_SOURCE_DIR}/api/agvd_map_activation_test.py $<TARGET_FILE:agvd>)
set_tests_properties("api: a map imported and activated, driven, and kept across a restart" PROPERTIES TIMEOUT 400 RUN_SERIAL TRUE)
# Every acknowledged mission and cancel across 12 kill -9 cycles under concurrent writers.
add_test(NAME "api: agvd durable across kill -9, again and again"
         COMMAND python3 ${CMAKE_CURRENT_SOURCE_DIR}/api/agvd_durability_test.py $<TARGET_FILE:agvd>)
set_tests_properties("api: agvd durable across kill -9, again and again" PROPERTIES TIMEOUT 300 RUN_SERIAL TRUE)
# A full and a read-only data directory (tmpfs and ext4 on a loop device, as root): 503, a log
# line, nothing half-written, and back once there is room.
add_test(NAME "api: agvd on a full or read-only data directory"
         COMMAND python3 ${CMAKE_CURRENT_SOURCE_DIR}/api/agvd_disk_full_test.py $<TARGET_FILE:agvd>)
set_tests_properties("api: agvd on a full or read-only data directory" PROPERTIES TIMEOUT 180 RUN_SERIAL TRUE)
# agvd's network layer as a client and an attacker would drive it (real sockets on loopback).
add_test(NAME "net: agvd network layer end to end"
         COMMAND python3 ${CMAKE_CURRENT_SOURCE_DIR}/net/agvd_net_test.py $<TARGET_FILE:agvd>)
set_tests_properties("net: agvd network layer end to end" PROPERTIES TIMEOUT 600 RUN_SERIAL TRUE)
# docker/compose.yaml checked with docker-compose (no engine) and its topology run as processes.
add_test(NAME "compose: the docker-compose topology on loopback"
         COMMAND python3 ${CMAKE_CURRENT_SOURCE_DIR}/compose/compose_topology_test.py $<TARGET_FILE_DIR:agvd>)
set_tests_properties("compose: the docker-compose topology on loopback" PROPERTIES TIMEOUT 900 RUN_SERIAL TRUE)
# The WMS load generator's command line: bad usage refused in words.
add_test(NAME "tool: agv-wms usage" COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/tools/agv_wms_cli_test.sh
         ${CMAKE_SOURCE_DIR}/scripts/agv-wms.py)
