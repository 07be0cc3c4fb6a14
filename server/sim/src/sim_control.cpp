// The server's SimControl on a simulated site (agvd --sim): the world and its emulators.
#include "agv/sim/sim_control.hpp"

#include <chrono>
#include <utility>

#include "agv/devices/emulators/fault.hpp"
#include "agv/sim/site.hpp"

namespace agv::sim {

namespace {

planner::Pose2 pose2(const SimPose& p) { return {p.x, p.y, p.theta}; }

class SiteControl final : public server::SimControl {
 public:
  SiteControl(const Scenario& scenario, SiteOptions options)
      : site_(buildWorld(scenario), std::move(options)), subdivision_(scenario.truth_subdivision) {
    for (const auto& v : scenario.vehicles) names_.push_back(v.name);
  }
  ~SiteControl() override = default;
  SiteControl(const SiteControl&) = delete;
  SiteControl& operator=(const SiteControl&) = delete;

  const std::vector<VehicleEndpoints>& start() { return site_.start(); }

  void setMap(const planner::OccupancyGrid& known) override {
    OccupancyGrid truth = truthGrid(known, subdivision_);
    site_.withWorld([&](World& w) { w.replaceTruth(std::move(truth)); });
  }

  void dropBox(double x, double y, double size) override {
    site_.withWorld([&](World& w) { w.addBox({{x - size / 2, y - size / 2}, {x + size / 2, y + size / 2}}); });
  }

  void addWalker(const std::vector<std::pair<double, double>>& waypoints, double radius, double speed) override {
    MovingObstacle o;
    o.radius_m = radius;
    o.speed_m_s = speed;
    for (const auto& [x, y] : waypoints) o.waypoints.push_back({x, y});
    site_.withWorld([&](World& w) { w.addMovingObstacle(std::move(o)); });
  }

  std::optional<std::string> injectFault(const std::string& vehicle, const std::string& device, const std::string& fault,
                                         double seconds) override {
    std::size_t i = 0;
    while (i < names_.size() && names_[i] != vehicle) ++i;
    if (i == names_.size()) return "no vehicle '" + vehicle + "'";
    const auto d = parseDevice(device);
    if (!d) return "unknown device '" + device + "' (lms151, nav200, motor)";
    const auto ms = std::chrono::milliseconds(static_cast<long>(seconds * 1000));
    if (fault == "overcurrent" && *d == Device::Motor) {
      site_.overcurrent(i, ms);
      return std::nullopt;
    }
    const auto f = devices::emulators::parseFault(fault);
    if (!f) return "unknown fault '" + fault + "' (disconnect, stall, garbage, corrupt; overcurrent for the motor)";
    site_.inject(i, *d, *f, ms);
    return std::nullopt;
  }

  server::SimContacts truth(std::size_t i) override {
    const ContactCounts c = site_.contacts(i);
    const SimPose p = site_.withWorld([i](const World& w) { return w.vehicles()[i].pose; });
    return server::SimContacts{c.static_objects, c.people, c.vehicles, c.while_driving, pose2(p)};
  }

  void stop() override { site_.stop(); }

 private:
  Site site_;
  int subdivision_;
  std::vector<std::string> names_;
};

}  // namespace

server::SiteDescription siteDescription(const Scenario& sc, const std::string& name) {
  server::SiteDescription site;
  site.name = name;
  site.description = sc.description;
  site.map = sc.known;
  site.blocked_timeout_s = sc.blocked_timeout_s;
  for (const auto& st : sc.stations) site.stations.push_back({st.name, pose2(st.pose)});
  site.parking = sc.parking;
  site.zones = sc.zones;
  for (const auto& v : sc.vehicles) site.vehicles.push_back({v.name, pose2(v.start), vehicleBody(v), {}, std::nullopt});
  return site;
}

SimulatedSite startSimulatedSite(const Scenario& sc, const std::string& name, std::uint32_t seed) {
  auto control = std::make_unique<SiteControl>(sc, siteOptions(sc, seed, false));
  SimulatedSite out;
  out.site = siteDescription(sc, name);
  const auto& endpoints = control->start();
  for (std::size_t i = 0; i < endpoints.size() && i < out.site.vehicles.size(); ++i) {
    out.site.vehicles[i].devices = {endpoints[i].lms151, endpoints[i].nav200, endpoints[i].motor};
  }
  out.control = std::move(control);
  return out;
}

}  // namespace agv::sim
