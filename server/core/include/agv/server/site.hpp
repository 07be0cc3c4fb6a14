#pragma once

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <stdexcept>
#include <optional>
#include <string>
#include <vector>

#include "agv/planner/localization.hpp"
#include "agv/planner/occupancy_grid.hpp"
#include "agv/planner/planner.hpp"
#include "agv/vehicle/agent.hpp"
#include "agv/vehicle/vehicle_config.hpp"

namespace agv::server {

/// A bad site file; the message names the file and the key.
struct SiteError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

/// Where a vehicle's devices are (URIs as the drivers take them: tcp://HOST:PORT, serial:///dev/...).
struct DeviceUris {
  std::string lms151, nav200, motor;
};

/// A named pose on the site (where missions go).
struct SiteStation {
  std::string name;
  planner::Pose2 pose;
};

/// A vehicle reached over VDA 5050 (site file "interface": "vda5050"): its topic levels.
struct Vda5050Link {
  std::string manufacturer, serial_number;
};

struct SiteVehicle {
  std::string name;
  planner::Pose2 start;
  VehicleBody body;
  DeviceUris devices;  ///< empty until known (a real site's file, a simulation's emulators)
  /// Set for a VDA 5050 vehicle: agvd is its master control and runs no loop of its own for it.
  std::optional<Vda5050Link> vda5050;
};

/// A zone of the site that traffic control honours: a single-vehicle zone (a narrow aisle, a
/// dead end: one vehicle in it at a time) or a one-way aisle (driven only along `direction`; its
/// rectangle spans the aisle from wall to wall, its mouths are its two ends across `direction`).
struct SiteZone {
  enum class Type { SingleVehicle, OneWay, SameDirection };
  std::string name;
  planner::Point2 min, max;  ///< opposite corners (metres)
  Type type = Type::SingleVehicle;
  planner::Point2 direction{1.0, 0.0};  ///< one-way: the unit axis it is driven along (+x, -x, +y or -y)
};

/// The description of a site, real or simulated, as the server uses it: the known map, the
/// stations and the vehicles with their devices. No simulator types.
struct SiteDescription {
  std::string name;  ///< the site's map name in the database (the site file's stem)
  std::string description;
  planner::OccupancyGrid map;
  std::vector<SiteStation> stations;
  std::vector<SiteVehicle> vehicles;
  double blocked_timeout_s = 10.0;  ///< no path this long: a vehicle gives up
  /// Where idle vehicles wait (site file "parking": [{"name", "pose"}]), and the zones that
  /// traffic control honours ("zones": [{"name", "type": "singleVehicle", "min", "max"}] or
  /// {"name", "type": "oneWay", "direction": "+x" | "-x" | "+y" | "-y", "min", "max"} or
  /// {"name", "type": "sameDirection", "min", "max"}: a one-lane aisle driven one way at a time).
  std::vector<SiteStation> parking;
  std::vector<SiteZone> zones;
};

/// The site keys of a site or scenario file (docs/simulation.md): "map" (a Moving AI file
/// relative to `base_dir`) or "generate", "resolution", "description", "vehicle"/"vehicles"
/// (name, start, maxSpeed), "stations", "parking", "zones", "blockedTimeoutS"; other keys are left to the simulator.
/// `where` names the text in errors; `seed` feeds a "generate" without its own. Devices are not read.
SiteDescription parseSite(const std::string& json_text, const std::string& where, const std::filesystem::path& base_dir,
                          std::uint32_t seed = 1);

/// A site file for real devices (agvd --config): the site format, each vehicle with
/// "devices": {"lms151": URI, "nav200": URI, "motor": URI}, or "interface": "vda5050" with
/// "manufacturer" and "serialNumber" (default its name) for a VDA 5050 vehicle (no devices). Refused with the key when one is
/// missing or not a URI the drivers know.
SiteDescription loadSiteFile(const std::filesystem::path& file);

/// The loop's configuration for vehicle `vehicle` of `site`, its device endpoints filled in.
AgentConfig agentConfig(const SiteDescription& site, std::size_t vehicle, planner::Algorithm algorithm);

}  // namespace agv::server
