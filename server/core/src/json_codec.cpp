#include "agv/server/json_codec.hpp"

#include <chrono>
#include <cstdio>
#include <ctime>
#include <iomanip>
#include <nlohmann/json.hpp>
#include <sstream>

#include "agv/server/fleet.hpp"

namespace agv::server {

std::int64_t nowMs() {
  return std::chrono::duration_cast<std::chrono::milliseconds>(std::chrono::system_clock::now().time_since_epoch()).count();
}

std::string iso(std::int64_t ms) {
  const std::time_t t = static_cast<std::time_t>(ms / 1000);
  std::tm tm{};
  gmtime_r(&t, &tm);
  char buf[40];
  std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%S", &tm);
  char out[48];
  std::snprintf(out, sizeof out, "%s.%03dZ", buf, static_cast<int>(ms % 1000));
  return out;
}

std::optional<std::int64_t> parseIso(const std::string& s) {
  std::tm tm{};
  std::istringstream in(s);
  in >> std::get_time(&tm, "%Y-%m-%dT%H:%M:%S");
  if (in.fail()) return std::nullopt;
  return static_cast<std::int64_t>(timegm(&tm)) * 1000;
}

json missionJson(const db::Mission& m, const std::vector<db::MissionEvent>* events) {
  json steps = json::array();
  for (const auto& s : FleetManager::decodeSteps(m.steps)) {
    json j = {{"x", s.x}, {"y", s.y}, {"theta", s.theta}};
    if (s.station) j["station"] = *s.station;
    steps.push_back(j);
  }
  json j = {{"id", m.id},
            {"state", m.state},
            {"vehicleId", m.vehicle_id ? json(*m.vehicle_id) : json(nullptr)},
            {"requestedVehicleId", m.requested_vehicle ? json(*m.requested_vehicle) : json(nullptr)},
            {"priority", m.priority},
            {"deadline", m.deadline_ms ? json(iso(*m.deadline_ms)) : json(nullptr)},
            {"steps", steps},
            {"currentStep", m.current_step},
            {"failureReason", m.failure_reason ? json(*m.failure_reason) : json(nullptr)},
            {"createdAt", iso(m.created_ms)},
            {"updatedAt", iso(m.updated_ms)}};
  if (events) {
    json ev = json::array();
    for (const auto& e : *events) ev.push_back({{"time", iso(e.time_ms)}, {"state", e.state}, {"reason", e.reason}});
    j["events"] = ev;
  }
  return j;
}

json vehicleJson(const FleetManager& fleet, const FleetVehicle& v, bool detail) {
  return vehicleJson(v.snapshot(), fleet.missionOf(v.id()), fleet.traffic(v.id()), detail);
}

json vehicleJson(const VehicleSnapshot& s, const std::optional<std::int64_t>& mission, const TrafficView& traffic, bool detail) {
  json j = {{"id", s.id},
            {"state", s.state},
            {"pose", {{"x", s.pose.x}, {"y", s.pose.y}, {"theta", s.pose.theta}}},
            {"speed", s.speed_m_s},
            {"missionId", mission ? json(*mission) : json(nullptr)},
            {"links", {{"lms151", s.lms151}, {"nav200", s.nav200}, {"motor", s.motor}}},
            {"localization",
             {{"localized", s.localized}, {"deadReckoning", s.dead_reckoning}, {"positionSigmaM", s.position_sigma_m}}},
            {"replans", s.replans},
            {"lastReplanUs", s.last_replan_us},
            {"size", {{"lengthM", s.length_m}, {"widthM", s.width_m}}},
            {"tracking", {{"errorM", s.tracking_error_m}, {"maxM", s.tracking_max_m}, {"rmsM", s.tracking_rms_m}}}};
  json cells = json::array();
  for (const auto& c : traffic.claimed_cells) cells.push_back({c.x, c.y});
  j["traffic"] = {{"state", std::string(toString(traffic.state))},
                  {"waitingFor", traffic.waiting_for ? json(*traffic.waiting_for) : json(nullptr)},
                  {"claimedCells", cells}};
  if (!s.error.empty()) j["error"] = s.error;
  json alarms = json::array();
  for (const auto& a : s.alarms) {
    alarms.push_back({{"code", a.code}, {"device", a.device.empty() ? json(nullptr) : json(a.device)}, {"message", a.message}});
  }
  j["alarms"] = alarms;
  if (s.sim) {
    j["sim"] = {{"contacts",
                 {{"static", s.sim->static_objects},
                  {"people", s.sim->people},
                  {"vehicles", s.sim->vehicles},
                  {"whileDriving", s.sim->while_driving}}},
                {"truePose", {{"x", s.sim->true_pose.x}, {"y", s.sim->true_pose.y}, {"theta", s.sim->true_pose.theta}}}};
  }
  if (detail) {
    json path = json::array();
    for (const auto& p : s.path) path.push_back({p.x, p.y});
    j["path"] = path;
  }
  return j;
}

}  // namespace agv::server
