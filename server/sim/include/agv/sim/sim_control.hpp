#pragma once

#include <cstdint>
#include <memory>
#include <string>

#include "agv/server/sim_control.hpp"
#include "agv/server/site.hpp"
#include "agv/sim/scenario.hpp"

namespace agv::sim {

/// The site description of a scenario for the server: its map, stations and vehicles (no device
/// URIs), named `name`.
server::SiteDescription siteDescription(const Scenario& scenario, const std::string& name);

/// A simulated site running in this process: the world and one emulator per device on loopback.
struct SimulatedSite {
  std::unique_ptr<server::SimControl> control;
  /// What the server uses: the scenario's site with each vehicle's devices at its emulators.
  server::SiteDescription site;
};

/// Builds the world of `scenario`, starts its emulators (NAV200 noise from the scenario, seeded
/// with `seed`) and answers the server's SimControl calls on it.
SimulatedSite startSimulatedSite(const Scenario& scenario, const std::string& name, std::uint32_t seed);

}  // namespace agv::sim
