#pragma once

// The JSON codecs of the server's records, in one place: what the REST API answers and the
// stream sends are written by these functions alone (docs/api.md describes the keys).
#include <cstdint>
#include <nlohmann/json_fwd.hpp>
#include <optional>
#include <string>
#include <vector>

#include "agv/db/mission_store.hpp"
#include "agv/server/fleet.hpp"
#include "agv/vehicle/runtime.hpp"

namespace agv::server {

using json = nlohmann::ordered_json;

/// Unix time now, in ms.
std::int64_t nowMs();
/// ISO 8601 UTC with milliseconds ("2026-12-17T05:25:29.123Z").
std::string iso(std::int64_t ms);
/// The seconds part of an ISO 8601 UTC time; nullopt when it is not one.
std::optional<std::int64_t> parseIso(const std::string& s);

/// A mission as the API shows it; with its history when `events` is given.
json missionJson(const db::Mission& m, const std::vector<db::MissionEvent>* events);
/// A vehicle as the API and the stream show it, with traffic control's view of it; `detail`
/// adds its path.
json vehicleJson(const VehicleSnapshot& s, const std::optional<std::int64_t>& mission, const TrafficView& traffic, bool detail);
/// A vehicle of `fleet` as vehicleJson shows it.
json vehicleJson(const FleetManager& fleet, const FleetVehicle& v, bool detail);

}  // namespace agv::server
