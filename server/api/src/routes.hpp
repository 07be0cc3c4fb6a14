#pragma once

// Each resource adds its routes to the table (one source file each). Private to agv_server_api.
#include <string>

#include "agv/server/json_codec.hpp"
#include "router.hpp"

namespace agv::server {

void addSystemRoutes(RouteTable& table);   ///< system.cpp: healthz, readyz, metrics, openapi, session
void addVehicleRoutes(RouteTable& table);  ///< vehicles.cpp
void addMissionRoutes(RouteTable& table);  ///< missions.cpp
void addMapRoutes(RouteTable& table);      ///< maps.cpp
void addStationRoutes(RouteTable& table);  ///< stations.cpp
void addKeyRoutes(RouteTable& table);      ///< keys.cpp
void addSimRoutes(RouteTable& table);      ///< sim.cpp: --sim only (409 on real devices)

/// The OpenAPI 3 document of the table (system.cpp).
json openApi(const RouteTable& table, const std::string& version);

}  // namespace agv::server
