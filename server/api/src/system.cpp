// System routes: liveness, readiness, Prometheus metrics, the OpenAPI document, the session.
#include <algorithm>
#include <cctype>
#include <nlohmann/json.hpp>
#include <sstream>

#include "agv/devices/io/worker.hpp"
#include "problem.hpp"
#include "routes.hpp"

namespace agv::server {

json openApi(const RouteTable& table, const std::string& version) {
  json paths = json::object();
  for (const auto& r : table.routes()) {
    std::string method = r.method;
    std::transform(method.begin(), method.end(), method.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
    json op = {{"summary", r.summary},
               {"responses", {{"200", {{"description", "OK"}}}, {"default", {{"description", "application/problem+json"}}}}}};
    if (r.access != Access::Public) op["security"] = json::array({{{"bearer", json::array()}}});
    paths[r.path][method] = op;
  }
  return {{"openapi", "3.0.3"},
          {"info", {{"title", "agvd"}, {"version", version}}},
          {"components", {{"securitySchemes", {{"bearer", {{"type", "http"}, {"scheme", "bearer"}}}}}}},
          {"paths", paths}};
}

namespace {

HttpResponse healthz(Call&) { return ok({{"status", "ok"}}); }

HttpResponse readyz(Call& c) {
  json links = json::object();
  bool ready = true;
  for (auto* v : c.ctx.fleet->vehicles()) {
    const auto s = v->snapshot();
    links[v->id()] = s.state == "offline" ? "offline" : "up";
    ready = ready && s.state != "offline";
  }
  c.ctx.db->schemaVersion();  // throws when the database is gone
  json database = "ok";
  {
    std::lock_guard lock(c.state.metrics_mutex);
    if (!c.state.write_error.empty() && std::chrono::steady_clock::now() - c.state.write_error_at < std::chrono::seconds(10)) {
      // It reads, but the last write failed: not ready for a WMS that must write missions.
      const json e = json::parse(c.state.write_error, nullptr, false);
      database = "writes failing: " + (e.is_object() && e.contains("detail") && e["detail"].is_string()
                                           ? e["detail"].get<std::string>()
                                           : c.state.write_error);
      ready = false;
    }
  }
  return ok({{"ready", ready}, {"database", database}, {"vehicles", links}}, ready ? 200 : 503);
}

HttpResponse metrics(Call& c) {
  std::ostringstream out;
  out << "# HELP agvd_http_requests_total HTTP requests by route and status.\n# TYPE agvd_http_requests_total counter\n";
  {
    std::lock_guard lock(c.state.metrics_mutex);
    for (const auto& [k, n] : c.state.requests) {
      const auto sp = k.rfind(' ');
      out << "agvd_http_requests_total{route=\"" << k.substr(0, sp) << "\",status=\"" << k.substr(sp + 1) << "\"} " << n << '\n';
    }
    out << "# HELP agvd_http_request_seconds Time to answer, by route.\n# TYPE agvd_http_request_seconds summary\n";
    for (const auto& [k, l] : c.state.latency) {
      out << "agvd_http_request_seconds_sum{route=\"" << k << "\"} " << l.first << '\n';
      out << "agvd_http_request_seconds_count{route=\"" << k << "\"} " << l.second << '\n';
    }
  }
  out << "# HELP agvd_missions Missions by state.\n# TYPE agvd_missions gauge\n";
  for (const auto s : {db::MissionState::Queued, db::MissionState::Assigned, db::MissionState::Active, db::MissionState::Paused,
                       db::MissionState::Completed, db::MissionState::Failed, db::MissionState::Cancelled}) {
    out << "agvd_missions{state=\"" << db::toString(s) << "\"} " << c.ctx.missions->countByState(s) << '\n';
  }
  out << "# HELP agvd_replans_total Re-plans by vehicle.\n# TYPE agvd_replans_total counter\n";
  out << "# HELP agvd_last_replan_seconds The last re-plan's time by vehicle.\n# TYPE agvd_last_replan_seconds gauge\n";
  out << "# HELP agvd_scan_to_command_seconds From a scan's arrival to the wheel command it led to, by vehicle, over its "
         "last 4096 scans.\n# TYPE agvd_scan_to_command_seconds summary\n";
  for (auto* v : c.ctx.fleet->vehicles()) {
    const auto s = v->snapshot();
    out << "agvd_replans_total{vehicle=\"" << v->id() << "\"} " << s.replans << '\n';
    out << "agvd_last_replan_seconds{vehicle=\"" << v->id() << "\"} " << s.last_replan_us / 1e6 << '\n';
    // NaN before the first sample (a vehicle that has not driven yet), as Prometheus has it.
    const auto quantile = [&](double us) { return s.scan_to_command_samples == 0 ? std::string("NaN") : std::to_string(us / 1e6); };
    out << "agvd_scan_to_command_seconds{vehicle=\"" << v->id() << "\",quantile=\"0.5\"} " << quantile(s.scan_to_command_p50_us) << '\n';
    out << "agvd_scan_to_command_seconds{vehicle=\"" << v->id() << "\",quantile=\"0.99\"} " << quantile(s.scan_to_command_p99_us) << '\n';
    out << "agvd_scan_to_command_seconds_count{vehicle=\"" << v->id() << "\"} " << s.scan_to_command_samples << '\n';
  }
  if (c.ctx.simulation) {
    out << "# HELP agvd_sim_contacts_total Simulation: contacts of a vehicle's footprint with the world, by what.\n"
           "# TYPE agvd_sim_contacts_total counter\n"
           "# HELP agvd_sim_contacts_while_driving_total Simulation: those begun while the wheels turned.\n"
           "# TYPE agvd_sim_contacts_while_driving_total counter\n";
    for (auto* v : c.ctx.fleet->vehicles()) {
      const auto s = v->snapshot();
      if (!s.sim) continue;
      for (const auto& [with, n] : {std::pair{"static", s.sim->static_objects}, std::pair{"person", s.sim->people},
                                    std::pair{"vehicle", s.sim->vehicles}}) {
        out << "agvd_sim_contacts_total{vehicle=\"" << v->id() << "\",with=\"" << with << "\"} " << n << '\n';
      }
      out << "agvd_sim_contacts_while_driving_total{vehicle=\"" << v->id() << "\"} " << s.sim->while_driving << '\n';
    }
  }
  out << "# HELP agvd_stream_clients WebSocket clients.\n# TYPE agvd_stream_clients gauge\nagvd_stream_clients "
      << (c.ctx.stream ? c.ctx.stream->clients() : 0) << '\n';
  out << "# HELP agvd_stream_dropped_frames_total Frames dropped for slow clients.\n"
         "# TYPE agvd_stream_dropped_frames_total counter\nagvd_stream_dropped_frames_total "
      << (c.ctx.stream ? c.ctx.stream->droppedFrames() : std::uint64_t{0}) << '\n';
  out << "# HELP agvd_fleet_rounds_total Rounds of the fleet's worker.\n# TYPE agvd_fleet_rounds_total counter\n"
      << "agvd_fleet_rounds_total " << c.ctx.fleet->rounds() << '\n'
      << "# HELP agvd_fleet_failed_rounds_total Rounds whose work threw (logged; the next round retries).\n"
         "# TYPE agvd_fleet_failed_rounds_total counter\n"
      << "agvd_fleet_failed_rounds_total " << c.ctx.fleet->failedRounds() << '\n';
  out << "# HELP agvd_fleet_queued Missions waiting for a vehicle.\n# TYPE agvd_fleet_queued gauge\nagvd_fleet_queued "
      << c.ctx.fleet->queued() << '\n';
  {
    const auto a = c.ctx.fleet->assignTimes();
    out << "# HELP agvd_fleet_assign_seconds Choosing a vehicle for a mission (paths and expected waiting), over the last "
           "4096 missions assigned.\n# TYPE agvd_fleet_assign_seconds summary\n"
        << "agvd_fleet_assign_seconds{quantile=\"0.5\"} " << a.p50_ms / 1e3 << '\n'
        << "agvd_fleet_assign_seconds{quantile=\"0.99\"} " << a.p99_ms / 1e3 << '\n'
        << "agvd_fleet_assign_seconds_count " << a.count << '\n'
        << "# HELP agvd_fleet_assign_max_seconds The longest choice of a vehicle for a mission since start.\n"
           "# TYPE agvd_fleet_assign_max_seconds gauge\nagvd_fleet_assign_max_seconds "
        << a.max_ms / 1e3 << '\n'
        << "# HELP agvd_fleet_assign_cpu_seconds The fleet worker's CPU time for choosing a vehicle for a mission (the work, "
           "without the waits of a busy machine), over the last 4096 missions assigned.\n"
           "# TYPE agvd_fleet_assign_cpu_seconds summary\n"
        << "agvd_fleet_assign_cpu_seconds{quantile=\"0.5\"} " << a.cpu_p50_ms / 1e3 << '\n'
        << "agvd_fleet_assign_cpu_seconds{quantile=\"0.99\"} " << a.cpu_p99_ms / 1e3 << '\n'
        << "agvd_fleet_assign_cpu_seconds_count " << a.count << '\n';
  }
  {
    const server::TrafficCounters t = c.ctx.fleet->trafficCounters();
    const std::pair<const char*, std::pair<const char*, std::uint64_t>> counters[] = {
        {"agvd_traffic_waits_total", {"Times a vehicle stopped at its claim's end for another.", t.waits}},
        {"agvd_traffic_yields_total", {"Times a vehicle moved out of another's way.", t.yields}},
        {"agvd_traffic_parkings_total", {"Times an idle vehicle went to a parking spot.", t.parkings}},
        {"agvd_traffic_handovers_total", {"Missions handed over to a vehicle standing idle at their next stop.", t.handovers}},
        {"agvd_traffic_deadlocks_detected_total", {"Cycles found in the wait-for graph.", t.deadlocks_detected}},
        {"agvd_traffic_deadlocks_resolved_total", {"Cycles of the wait-for graph that ended.", t.deadlocks_resolved}}};
    for (const auto& [name, help] : counters) {
      out << "# HELP " << name << ' ' << help.first << "\n# TYPE " << name << " counter\n" << name << ' ' << help.second << '\n';
    }
    out << "# HELP agvd_traffic_max_wait_seconds The longest wait of a vehicle for another so far.\n"
           "# TYPE agvd_traffic_max_wait_seconds gauge\nagvd_traffic_max_wait_seconds "
        << t.max_wait_s << '\n';
  }
  if (c.ctx.extra_metrics) out << c.ctx.extra_metrics();
  out << "# HELP agvd_worker_exceptions_total Exceptions that escaped a worker (logged with its name), by worker.\n"
         "# TYPE agvd_worker_exceptions_total counter\n";
  for (const auto& [worker, n] : devices::io::workerExceptions()) out << "agvd_worker_exceptions_total{worker=\"" << worker << "\"} " << n << '\n';
  HttpResponse r;
  r.content_type = "text/plain; version=0.0.4";
  r.body = out.str();
  return r;
}

HttpResponse openapiDocument(Call& c) { return ok(openApi(c.table, c.ctx.version)); }

// Who the key is: what a client (the browser UI) shows and which controls it offers.
HttpResponse session(Call& c) {
  return ok({{"name", c.caller.name}, {"role", c.caller.role}, {"simulation", c.ctx.simulation}, {"version", c.ctx.version},
             {"mapId", c.ctx.activeMapId()}, {"activeMapId", c.ctx.activeMapId()}});
}

}  // namespace

void addSystemRoutes(RouteTable& t) {
  t.add("GET", "/healthz", Access::Public, "liveness: the process answers (no key)", healthz).from_memory = true;
  t.add("GET", "/readyz", Access::Viewer, "readiness: database open, vehicles' links", readyz);
  t.add("GET", "/metrics", Access::Viewer, "Prometheus text format", metrics);
  t.add("GET", "/api/v1/openapi.json", Access::Viewer, "this document", openapiDocument).from_memory = true;
  t.add("GET", "/api/v1/session", Access::Viewer, "the caller: key name, role; whether the site is simulated", session)
      .from_memory = true;
}

}  // namespace agv::server
