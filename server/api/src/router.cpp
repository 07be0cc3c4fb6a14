#include "router.hpp"

#include <stdexcept>
#include <utility>

#include "routes.hpp"

namespace agv::server {

std::string_view roleName(Access access) {
  switch (access) {
    case Access::Public: return "";
    case Access::Viewer: return "viewer";
    case Access::Operator: return "operator";
    case Access::Admin: return "admin";
  }
  return "";
}

std::vector<std::string> splitPath(const std::string& path) {
  std::vector<std::string> out;
  std::string part;
  for (char c : path) {
    if (c == '/') {
      if (!part.empty()) out.push_back(part);
      part.clear();
    } else {
      part += c;
    }
  }
  if (!part.empty()) out.push_back(part);
  return out;
}

Route& RouteTable::add(std::string method, std::string path, Access access, std::string summary, Handler handler) {
  Route r;
  r.segments = splitPath(path);
  r.method = std::move(method);
  r.path = std::move(path);
  r.access = access;
  r.summary = std::move(summary);
  r.handler = std::move(handler);
  for (const auto& existing : routes_) {
    if (existing.method == r.method && existing.path == r.path) throw std::logic_error("route table: " + r.label() + " twice");
  }
  routes_.push_back(std::move(r));
  return routes_.back();
}

std::string RouteTable::Match::allow() const {
  std::string out;
  for (const Route* r : at_path) {
    if (out.find(r->method) != std::string::npos) continue;
    out += (out.empty() ? "" : ", ") + r->method;
  }
  return out;
}

RouteTable::Match RouteTable::match(const std::string& method, const std::string& path) const {
  Match m;
  const auto parts = splitPath(path);
  for (const auto& r : routes_) {
    if (r.segments.size() != parts.size()) continue;
    std::map<std::string, std::string> params;
    bool same = true;
    for (std::size_t i = 0; i < parts.size() && same; ++i) {
      const std::string& s = r.segments[i];
      if (s.size() > 2 && s.front() == '{' && s.back() == '}') {
        params[s.substr(1, s.size() - 2)] = parts[i];
      } else {
        same = s == parts[i];
      }
    }
    if (!same) continue;
    m.at_path.push_back(&r);
    if (!m.route && r.method == method) {
      m.route = &r;
      m.params = std::move(params);
    }
  }
  return m;
}

const RouteTable& apiRoutes() {
  static const RouteTable table = [] {
    RouteTable t;
    addSystemRoutes(t);
    addVehicleRoutes(t);
    addMissionRoutes(t);
    addMapRoutes(t);
    addStationRoutes(t);
    addKeyRoutes(t);
    addSimRoutes(t);
    return t;
  }();
  return table;
}

}  // namespace agv::server
