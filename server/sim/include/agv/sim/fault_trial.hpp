#pragma once

#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "agv/sim/runner.hpp"

namespace agv::server {

/// A device fault as the fault API names it.
struct FaultSpec {
  std::string name;  ///< "lms151 stall 2 s"
  sim::Device device = sim::Device::Lms151;
  devices::emulators::Fault fault = devices::emulators::Fault::Stall;
  double seconds = 2.0;
};

struct FaultTrialOptions {
  std::optional<FaultSpec> fault;     ///< none: the run without a fault
  bool drop_box = true;               ///< a box 2.4 m wide, 1.2 m ahead of the bumper, with the fault
  std::vector<double> nav200_blips_s; ///< NAV200 disconnects of 0.1 s at these times
  bool realtime = false;
  std::uint32_t seed = 3;
  /// The loop's fault reactions and link changes (SimRunOptions::log).
  std::function<void(std::size_t vehicle, double t_s, const std::string& line)> log;
};

/// What a trial measured, all of it in the simulated world's truth (the loop's own view only
/// for when it commanded the stop).
struct FaultTrial {
  VehicleRunResult run;
  double fault_at_s = -1.0;
  double fault_x_m = 0.0;          ///< the true x where the fault began
  double speed_at_fault_m_s = 0.0;
  double stop_commanded_s = -1.0;  ///< after the fault: the loop's commanded speed at zero
  double standstill_s = -1.0;      ///< after the fault: the true speed under 1 cm/s
  double driven_m = 0.0;           ///< from the fault to the standstill (to 3 s, if it drove on)
  double braking_m = 0.0;          ///< the braking distance from that speed at the board's ramp
  std::vector<std::string> alarm_order;  ///< alarm codes in the order they first appeared
  std::string describe() const;
};

/// The trial's site: a corridor 26 m x 6 m with reflectors every 3 m on both walls; one vehicle
/// from x = 1.5 to x = 24 along its middle at 1 m/s.
sim::Scenario faultCorridor();
/// Drives the corridor; once the vehicle passes x = 6 at full speed, the box is dropped and the
/// fault injected.
FaultTrial runFaultTrial(const FaultTrialOptions& options);
/// Every device with every fault (2 s for link faults, 1 s for bad telegrams).
std::vector<FaultSpec> standardFaults();

}  // namespace agv::server
