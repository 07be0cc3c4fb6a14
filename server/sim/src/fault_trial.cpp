#include "agv/sim/fault_trial.hpp"

#include <algorithm>
#include <cmath>
#include <sstream>

namespace agv::server {

using devices::emulators::Fault;

namespace {

// The motor board ramps 1000 r/min per decel_ms (200 ms, simAgentConfig) at the motor: 1.047 m/s
// per 0.2 s at a wheel of 0.1 m behind a 10:1 gear.
constexpr double kBoardDecelM_s2 = 1.0472 / 0.2;

}  // namespace

sim::Scenario faultCorridor() {
  sim::Scenario sc;
  const double r = 0.3;
  sc.known = planner::OccupancyGrid(static_cast<int>(26.0 / r), static_cast<int>(6.0 / r), r);
  for (int x = 0; x < sc.known.width(); ++x) {
    sc.known.setCost({x, 0}, planner::kLethalCost);
    sc.known.setCost({x, sc.known.height() - 1}, planner::kLethalCost);
  }
  for (int y = 0; y < sc.known.height(); ++y) {
    sc.known.setCost({0, y}, planner::kLethalCost);
    sc.known.setCost({sc.known.width() - 1, y}, planner::kLethalCost);
  }
  for (double x = 0.5; x < 26.0; x += 3.0) {
    sc.reflectors.push_back({x, 0.32});
    sc.reflectors.push_back({x, 5.68});
  }
  sim::VehicleSpec v;
  v.name = "agv-1";
  v.start = {1.5, 3.0, 0.0};
  v.goal = sim::SimPose{24.0, 3.0, 0.0};
  v.max_speed_m_s = 1.0;
  sc.vehicles.push_back(v);
  sc.timeout_s = 90.0;
  return sc;
}

std::vector<FaultSpec> standardFaults() {
  std::vector<FaultSpec> out;
  for (const auto& [device, name] : {std::pair{sim::Device::Lms151, "lms151"}, std::pair{sim::Device::Nav200, "nav200"},
                                     std::pair{sim::Device::Motor, "motor"}}) {
    for (const Fault f : {Fault::Stall, Fault::CloseConnection, Fault::Garbage, Fault::CorruptChecksum}) {
      const bool link = f == Fault::Stall || f == Fault::CloseConnection;
      const double seconds = link ? 2.0 : 1.0;
      out.push_back({std::string(name) + " " + std::string(devices::emulators::toString(f)) + " " +
                         std::to_string(static_cast<int>(seconds)) + " s",
                     device, f, seconds});
    }
  }
  return out;
}

FaultTrial runFaultTrial(const FaultTrialOptions& options) {
  const sim::Scenario sc = faultCorridor();
  SimRunOptions o;
  o.seed = options.seed;
  o.realtime = options.realtime;
  o.log = options.log;
  FaultTrial out;
  bool started = false;
  std::size_t next_blip = 0;
  const bool blipping = !options.nav200_blips_s.empty();
  o.on_step = [&](double t, sim::Site& site) {
    if (next_blip < options.nav200_blips_s.size() && t >= options.nav200_blips_s[next_blip]) {
      site.inject(0, sim::Device::Nav200, Fault::CloseConnection, std::chrono::milliseconds(100));
      ++next_blip;
    }
    if (started || blipping || (!options.fault && !options.drop_box)) return;
    const auto [pose, speed] =
        site.withWorld([](sim::World& w) { return std::pair{w.vehicles()[0].pose, w.vehicles()[0].forwardSpeed()}; });
    if (pose.x < 6.0 || speed < 0.95) return;
    started = true;
    const double bumper = pose.x + 0.4;
    if (options.drop_box) {
      site.withWorld([&](sim::World& w) { w.addBox({{bumper + 1.2, pose.y - 1.2}, {bumper + 1.6, pose.y + 1.2}}); });
    }
    out.fault_at_s = t;
    out.fault_x_m = pose.x;
    out.speed_at_fault_m_s = speed;
    if (options.fault) {
      site.inject(0, options.fault->device, options.fault->fault,
                  std::chrono::milliseconds(static_cast<long>(std::lround(options.fault->seconds * 1000.0))));
    }
  };
  out.run = runScenario(sc, o).vehicles.at(0);
  out.braking_m = out.speed_at_fault_m_s * out.speed_at_fault_m_s / (2.0 * kBoardDecelM_s2);
  for (const auto& s : out.run.truth) {
    for (const auto& a : s.alarms) {
      if (std::find(out.alarm_order.begin(), out.alarm_order.end(), a) == out.alarm_order.end()) out.alarm_order.push_back(a);
    }
    if (out.fault_at_s < 0 || s.t_s < out.fault_at_s) continue;
    if (out.stop_commanded_s < 0 && s.commanded_m_s < 1e-6) out.stop_commanded_s = s.t_s - out.fault_at_s;
    if (out.standstill_s < 0 && std::abs(s.speed_m_s) < 0.01) out.standstill_s = s.t_s - out.fault_at_s;
    if (out.standstill_s < 0 && s.t_s - out.fault_at_s <= 3.0) out.driven_m = s.pose.x - out.fault_x_m;
  }
  return out;
}

std::string FaultTrial::describe() const {
  std::ostringstream s;
  s << "fault at " << fault_at_s << " s, x " << fault_x_m << " m, " << speed_at_fault_m_s << " m/s; stop commanded after "
    << stop_commanded_s << " s, standstill after " << standstill_s << " s, " << driven_m << " m driven (braking " << braking_m
    << " m); reached " << run.reached_goal << " (" << run.failure_reason << ") in " << run.duration_s << " s; alarms:";
  for (const auto& a : alarm_order) s << " " << a;
  s << "; contacts " << run.contacts.size();
  return s.str();
}

}  // namespace agv::server
