# server/: the libraries above the planner, devices and db floors, arrows pointing down
# (shared/DESIGN.md, "The server floor"):
#   vehicle/  agv_vehicle      one vehicle's loop (agent + runtime): planner + devices, no server, no database
#   sim/      agv_sim          world, site with emulators, scenario files, the lockstep runner, agv-sim
#   core/     agv_server_core  fleet manager, stream hub, site map, workers
#   api/      agv_server_api   the route table and one file per resource, problem+json, JSON codecs
#   net/      agv_server_net   the only Beast code: listener, HTTP and WebSocket sessions, static files
#   fleetsim/ agv_sim_fleet    the lockstep fleet simulation (agv-sim fleet): core over sim
#   vda5050/  agv_vda5050      VDA 5050 over MQTT: the client, the messages, the AGV and master sides; agv-vehicle
#   app/      agvd             arguments, signals, composition (with fleetsim/, the only places that know both sim/ and core/)
add_subdirectory(vehicle)
add_subdirectory(sim)
add_subdirectory(core)
add_subdirectory(fleetsim)
add_subdirectory(vda5050)
add_subdirectory(api)
add_subdirectory(net)
add_subdirectory(app)
