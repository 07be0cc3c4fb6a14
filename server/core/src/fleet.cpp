#include "agv/server/fleet.hpp"

#include "agv/planner/path_follower.hpp"

#include <algorithm>
#include <chrono>
#include <climits>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <nlohmann/json.hpp>

namespace agv::server {

using json = nlohmann::json;

namespace {

/// The calling thread's CPU time, in milliseconds.
double threadCpuMs() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) * 1e3 + static_cast<double>(ts.tv_nsec) / 1e6;
}

}  // namespace

FleetTrafficConfig trafficConfigFor(const SiteDescription& site, bool enabled) {
  FleetTrafficConfig c;
  c.enabled = enabled;
  for (const auto& p : site.parking) c.parking.push_back(p.pose);
  for (const auto& z : site.zones) {
    if (z.type == SiteZone::Type::OneWay) {
      c.options.one_way_aisles.push_back({z.name, z.min.x, z.min.y, z.max.x, z.max.y, z.direction.x, z.direction.y});
    } else if (z.type == SiteZone::Type::SameDirection) {
      c.options.same_direction_zones.push_back({z.name, z.min.x, z.min.y, z.max.x, z.max.y});
    } else {
      c.options.single_vehicle_zones.push_back({z.name, z.min.x, z.min.y, z.max.x, z.max.y});
    }
  }
  return c;
}

// --- FleetManager ------------------------------------------------------------------------------------

std::string FleetManager::encodeSteps(const std::vector<MissionStep>& steps) {
  json a = json::array();
  for (const auto& s : steps) {
    json j = {{"x", s.x}, {"y", s.y}, {"theta", s.theta}};
    if (s.station) j["station"] = *s.station;
    a.push_back(j);
  }
  return a.dump();
}

std::vector<MissionStep> FleetManager::decodeSteps(const std::string& text) {
  std::vector<MissionStep> out;
  const json a = json::parse(text, nullptr, false);
  if (!a.is_array()) return out;
  for (const auto& j : a) {
    if (!j.is_object()) continue;
    MissionStep s;
    s.x = j.value("x", 0.0);
    s.y = j.value("y", 0.0);
    s.theta = j.value("theta", 0.0);
    if (j.contains("station") && j["station"].is_string()) s.station = j["station"].get<std::string>();
    out.push_back(s);
  }
  return out;
}

FleetManager::FleetManager(db::MissionStore& store, SiteMap& site, std::vector<FleetVehicle*> vehicles, Clock now,
                           FleetTrafficConfig traffic)
    : store_(store), site_(site), vehicles_(std::move(vehicles)), now_(std::move(now)), traffic_config_(std::move(traffic)) {
  if (traffic_config_.enabled) traffic_.emplace(planner::OccupancyGrid{}, traffic_config_.options);
  for (auto* v : vehicles_) v->setListener([this] { wake(); });
}

TrafficView FleetManager::traffic(const std::string& vehicle_id) const {
  std::lock_guard lock(mutex_);
  const auto it = traffic_views_.find(vehicle_id);
  return it == traffic_views_.end() ? TrafficView{} : it->second;
}

TrafficCounters FleetManager::trafficCounters() const {
  std::lock_guard lock(mutex_);
  return counters_;
}

FleetManager::AssignTimes FleetManager::assignTimes() const {
  std::lock_guard lock(mutex_);
  return {assign_ms_.total(), assign_ms_.p50(), assign_ms_.p99(), assign_ms_.lifetimeMax(),
          assign_cpu_ms_.p50(), assign_cpu_ms_.p99(), assign_cpu_ms_.lifetimeMax()};
}

FleetManager::~FleetManager() {
  stop();
  for (auto* v : vehicles_) v->setListener({});
}

void FleetManager::onEvent(EventSink sink) {
  std::lock_guard lock(mutex_);
  sinks_.push_back(std::move(sink));
}

void FleetManager::onError(std::function<void(const std::string&)> log) {
  std::lock_guard lock(mutex_);
  error_log_ = std::move(log);
}

FleetVehicle* FleetManager::vehicle(const std::string& id) const {
  for (auto* v : vehicles_) {
    if (v->id() == id) return v;
  }
  return nullptr;
}

std::optional<std::int64_t> FleetManager::missionOf(const std::string& vehicle_id) const {
  std::lock_guard lock(mutex_);
  const auto it = active_.find(vehicle_id);
  if (it == active_.end()) return std::nullopt;
  return it->second.mission;
}

std::size_t FleetManager::queued() const {
  std::lock_guard lock(mutex_);
  return queue_.size();
}

std::vector<std::string> FleetManager::unfinished() const {
  std::lock_guard lock(mutex_);
  std::vector<std::string> out;
  for (const auto& [vid, a] : active_) out.push_back(vid + " (mission " + std::to_string(a.mission) + ")");
  for (const auto& q : queue_) {
    out.push_back("mission " + std::to_string(q.mission) + ", queued" + (q.requested_vehicle ? " for " + *q.requested_vehicle : ""));
  }
  return out;
}

std::uint64_t FleetManager::rounds() const {
  std::lock_guard lock(mutex_);
  return rounds_;
}

std::uint64_t FleetManager::failedRounds() const {
  std::lock_guard lock(mutex_);
  return failed_rounds_;
}

void FleetManager::wake() {
  {
    std::lock_guard lock(wake_mutex_);
    woken_ = true;
  }
  wake_cv_.notify_one();
}

bool FleetManager::transition(std::int64_t id, db::MissionState state, const std::string& reason,
                              const std::optional<std::string>& vehicle, std::optional<std::int64_t> step) {
  const std::int64_t at = now_();
  if (!store_.transition(id, state, reason, at, vehicle, step)) return false;
  // The event as written (not the store's last one, which a concurrent transition may have
  // followed already), and the mission as it is now.
  db::MissionEvent e;
  e.mission_id = id;
  e.time_ms = at;
  e.state = std::string(db::toString(state));
  e.reason = reason;
  const auto m = store_.get(id);
  if (!m) return true;
  std::vector<EventSink> sinks;
  std::function<void(const std::string&)> log;
  {
    std::lock_guard lock(mutex_);
    sinks = sinks_;
    log = error_log_;
  }
  // A sink is told, no more: one that throws must not undo what the fleet does next.
  for (const auto& sink : sinks) {
    try {
      sink(e, *m);
    } catch (const std::exception& ex) {
      const std::string line = "fleet: an event sink failed for mission " + std::to_string(id) + ": " + ex.what();
      if (log) {
        log(line);
      } else {
        std::fprintf(stderr, "agvd: %s\n", line.c_str());
      }
    }
  }
  return true;
}

void FleetManager::enqueue(const db::Mission& m) {
  Queued q;
  q.mission = m.id;
  q.priority = m.priority;
  q.deadline_ms = m.deadline_ms;
  q.requested_vehicle = m.requested_vehicle;
  q.steps = decodeSteps(m.steps);
  if (!q.steps.empty()) {
    q.step = static_cast<std::size_t>(std::clamp<std::int64_t>(m.current_step, 0, static_cast<std::int64_t>(q.steps.size()) - 1));
  }
  std::lock_guard lock(mutex_);
  // The order of service: priority, then deadline, then age (ids grow with age).
  const auto before = [](const Queued& a, const Queued& b) {
    if (a.priority != b.priority) return a.priority > b.priority;
    const auto da = a.deadline_ms.value_or(INT64_MAX), db = b.deadline_ms.value_or(INT64_MAX);
    if (da != db) return da < db;
    return a.mission < b.mission;
  };
  queue_.insert(std::upper_bound(queue_.begin(), queue_.end(), q, before), std::move(q));
}

std::pair<db::Mission, db::CreateOutcome> FleetManager::submit(db::Mission m, const std::optional<std::string>& idempotency_key,
                                                                std::string_view request_hash) {
  auto created = store_.create(std::move(m), now_(), idempotency_key, request_hash);
  if (created.second == db::CreateOutcome::Created) {
    enqueue(created.first);
    wake();
  }
  return created;
}

void FleetManager::recover() {
  // Interrupted missions: queued again, keeping their vehicle and step, with an event saying so.
  for (const auto& m : store_.unfinished()) {
    if (m.state != "queued") {
      transition(m.id, db::MissionState::Queued,
                 "agvd restarted: interrupted at step " + std::to_string(m.current_step + 1) + ", queued again");
    } else {
      store_.note(m.id, "agvd restarted: still queued", now_());
    }
    enqueue(m);
  }
}

void FleetManager::start() {
  recover();
  worker_ = devices::io::Worker("fleet", [this](std::stop_token stop) { run(stop); });
}

void FleetManager::stop() {
  if (!worker_.running()) return;
  worker_.requestStop();  // the wait below ends on the token
  worker_.stop();
}

void FleetManager::run(std::stop_token stop) {
  while (!stop.stop_requested()) {
    try {
      tick();
    } catch (const std::exception& e) {
      // A database that refused a write (a full disk): this round's change is not made (the
      // database is written first) and the next round tries again. Logged and counted.
      std::function<void(const std::string&)> log;
      {
        std::lock_guard lock(mutex_);
        ++failed_rounds_;
        log = error_log_;
      }
      const std::string line = std::string("fleet: a round failed: ") + e.what();
      if (log) {
        log(line);
      } else {
        std::fprintf(stderr, "agvd: %s\n", line.c_str());
      }
    }
    std::unique_lock lock(wake_mutex_);
    wake_cv_.wait_for(lock, stop, std::chrono::milliseconds(100), [this] { return woken_; });
    woken_ = false;
  }
}

void FleetManager::tick() {
  std::lock_guard round(round_mutex_);
  {
    std::lock_guard lock(mutex_);
    ++rounds_;
  }
  driveActive();
  handOver();
  assign();
  settleTraffic();
}

void FleetManager::driveActive() {
  std::vector<std::pair<std::string, Active>> active;
  {
    std::lock_guard lock(mutex_);
    active.assign(active_.begin(), active_.end());
  }
  for (auto& [vid, a] : active) {
    FleetVehicle* v = vehicle(vid);
    if (!v) continue;
    const bool online = v->online();
    bool finished = false;
    // A goal goes out only while the mission is still this vehicle's, checked and sent under the
    // fleet's lock: a cancel between this round's copy and the send erases it first (and halts
    // after), so a cancelled mission's next step never sets a vehicle moving without a mission.
    const auto sendIfStillActive = [&] {
      std::lock_guard lock(mutex_);
      const auto it = active_.find(vid);
      if (it == active_.end() || it->second.mission != a.mission) return false;
      const MissionStep& s = a.steps.at(a.step);
      a.goal = v->goTo({s.x, s.y, s.theta});
      a.yield.reset();
      it->second.goal = a.goal;
      it->second.step = a.step;
      it->second.yield.reset();
      return true;
    };
    if (!online && !a.paused_offline) {
      // Name the links that are not up, and what the loop says of them.
      const auto snap = v->snapshot();
      std::string which;
      for (const auto& [name, state] : {std::pair{"lms151", snap.lms151}, std::pair{"nav200", snap.nav200}, std::pair{"motor", snap.motor}}) {
        if (state != "up") which += std::string(which.empty() ? "" : ", ") + name + " " + state;
      }
      std::string why;
      for (const auto& al : snap.alarms) {
        if (!al.device.empty()) why += std::string(why.empty() ? "" : "; ") + al.device + ": " + al.message;
      }
      v->halt();
      a.paused_offline = true;
      a.offline_since_ms = now_();
      transition(a.mission, db::MissionState::Paused,
                 "device link of " + vid + " lost" + (which.empty() ? "" : " (" + which + ")") + (why.empty() ? "" : ": " + why));
    } else if (!online && a.paused_offline && traffic_config_.reassign_offline_after_s > 0 &&
               now_() - a.offline_since_ms > static_cast<std::int64_t>(traffic_config_.reassign_offline_after_s * 1000)) {
      // Offline too long: the mission goes back to the queue at its step, for any vehicle (one it
      // named waits for that one).
      char why[200];
      std::snprintf(why, sizeof why, "vehicle %s offline for %.0f s: queued again at step %zu", vid.c_str(),
                    traffic_config_.reassign_offline_after_s, a.step + 1);
      if (!transition(a.mission, db::MissionState::Queued, why)) continue;
      Queued q;
      q.mission = a.mission;
      q.priority = a.priority;
      q.deadline_ms = a.deadline_ms;
      q.requested_vehicle = a.requested_vehicle;
      q.steps = a.steps;
      q.step = a.step;
      {
        std::lock_guard lock(mutex_);
        queue_.insert(queue_.begin(), std::move(q));  // it waited longest
      }
      finished = true;
    } else if (online && a.paused_offline && !v->paused()) {
      a.paused_offline = false;
      if (!sendIfStillActive()) continue;  // cancelled meanwhile
      transition(a.mission, db::MissionState::Active, "device link of " + vid + " back; resuming step " + std::to_string(a.step + 1));
    } else if (const auto snap = v->snapshot(); online && !a.paused_offline && (snap.state == "error") != a.paused_error) {
      // The vehicle stands in error (its loop keeps the goal): the mission says so, and goes on
      // once the error is cleared.
      a.paused_error = snap.state == "error";
      if (a.paused_error) {
        transition(a.mission, db::MissionState::Paused, "vehicle " + vid + " in error: " + snap.error);
      } else {
        transition(a.mission, db::MissionState::Active, "vehicle " + vid + " error cleared; resuming step " + std::to_string(a.step + 1));
      }
    } else if (a.yield) {
      // Out of another's way: its step resumes when traffic control says (settleTraffic).
    } else if (!a.paused_offline && !a.paused_operator && !a.paused_error) {
      const auto r = v->goalResult();
      if (r.goal == a.goal && r.arrived) {
        if (a.step + 1 < a.steps.size()) {
          // Written first: a database that refuses it leaves the step as it was, to be tried again.
          if (!transition(a.mission, db::MissionState::Active,
                          "step " + std::to_string(a.step + 1) + " reached; driving to step " + std::to_string(a.step + 2),
                          std::nullopt, static_cast<std::int64_t>(a.step + 1))) {
            continue;  // final meanwhile (cancelled): its cancel takes it off the vehicle
          }
          ++a.step;
          if (!sendIfStillActive()) continue;  // cancelled meanwhile
        } else {
          transition(a.mission, db::MissionState::Completed, "goal reached");
          finished = true;
        }
      } else if (r.goal == a.goal && r.failed) {
        transition(a.mission, db::MissionState::Failed, r.reason.empty() ? "unreachable" : r.reason);
        finished = true;
      }
    }
    std::lock_guard lock(mutex_);
    const auto it = active_.find(vid);
    if (it == active_.end() || it->second.mission != a.mission) continue;  // cancelled meanwhile
    if (finished) {
      active_.erase(it);
    } else {
      it->second.step = a.step;
      it->second.goal = a.goal;
      it->second.paused_offline = a.paused_offline;
      it->second.offline_since_ms = a.offline_since_ms;
      it->second.paused_error = a.paused_error;
    }
  }
}

void FleetManager::handOver() {
  if (!traffic_) return;  // without traffic control the vehicles know of each other by laser only
  std::vector<std::pair<std::string, Active>> active;
  std::vector<std::string> free;  // neither a mission nor a move
  {
    std::lock_guard lock(mutex_);
    active.assign(active_.begin(), active_.end());
    for (auto* v : vehicles_) {
      if (!active_.count(v->id()) && !moves_.count(v->id())) free.push_back(v->id());
    }
  }
  if (free.empty()) return;
  std::vector<std::pair<FleetVehicle*, VehicleSnapshot>> standing;
  for (const auto& id : free) {
    FleetVehicle* w = vehicle(id);
    if (!w || !w->online()) continue;
    auto snap = w->snapshot();
    if (snap.state == "idle" && snap.localized) standing.emplace_back(w, std::move(snap));
  }
  for (const auto& [vid, a] : active) {
    if (a.yield || a.paused_offline || a.paused_operator || a.paused_error || a.requested_vehicle) continue;
    // Another stands idle where it is going: that one serves it at once (and would be in its way
    // there, in a dead end the whole way in and out).
    const MissionStep& s = a.steps.at(a.step);
    const auto at = std::find_if(standing.begin(), standing.end(), [&](const auto& w) {
      return std::hypot(w.second.pose.x - s.x, w.second.pose.y - s.y) < 0.5;
    });
    if (at == standing.end()) continue;
    FleetVehicle* w = at->first;
    char why[200];
    std::snprintf(why, sizeof why, "%s stands idle at step %zu's place: handed over from %s", w->id().c_str(), a.step + 1,
                  vid.c_str());
    if (!transition(a.mission, db::MissionState::Active, why, w->id())) continue;  // final meanwhile
    {
      std::lock_guard lock(mutex_);
      const auto it = active_.find(vid);
      // Cancelled since the copy above: its cancel has taken it off, nothing to hand over.
      if (it == active_.end() || it->second.mission != a.mission || active_.count(w->id()) || moves_.count(w->id())) continue;
      Active moved = it->second;
      active_.erase(it);
      moved.yield.reset();
      moved.goal = w->goTo({s.x, s.y, s.theta});
      active_[w->id()] = std::move(moved);
    }
    if (FleetVehicle* v = vehicle(vid)) v->halt();
    standing.erase(at);
    std::lock_guard lock(mutex_);
    ++counters_.handovers;
  }
}

FleetManager::Ways FleetManager::busyWays(const std::vector<FleetVehicle*>& idle) const {
  // Every cell within one of the rest of a busy vehicle's way, with the way's direction there.
  Ways ways;
  const double step = site_.resolution() / 2;
  for (auto* v : vehicles_) {
    if (std::find(idle.begin(), idle.end(), v) != idle.end()) continue;
    const VehicleSnapshot snap = v->snapshot();
    for (std::size_t k = 1; k < snap.path.size(); ++k) {
      const planner::Point2 a = snap.path[k - 1], b = snap.path[k];
      const double len = std::hypot(b.x - a.x, b.y - a.y);
      if (len < 1e-9) continue;
      const double dx = (b.x - a.x) / len, dy = (b.y - a.y) / len;
      for (double s = 0.0; s <= len; s += step) {
        const auto c = site_.cellAt({a.x + s * dx, a.y + s * dy});
        if (!c) continue;
        for (int oy = -1; oy <= 1; ++oy) {
          for (int ox = -1; ox <= 1; ++ox) ways.emplace(cellKey({c->x + ox, c->y + oy}), planner::Point2{dx, dy});
        }
      }
    }
  }
  return ways;
}

double FleetManager::headOnMetres(const std::vector<planner::Cell>& cells, const Ways& ways, double res) const {
  if (ways.empty()) return 0.0;
  double metres = 0.0;
  for (std::size_t k = 1; k < cells.size(); ++k) {
    const auto w = ways.find(cellKey(cells[k]));
    if (w == ways.end()) continue;
    // Grid rows count down: the move's world direction has y the other way round.
    const int dx = cells[k].x - cells[k - 1].x, dy = cells[k - 1].y - cells[k].y;
    if (dx * w->second.x + dy * w->second.y < 0.0) metres += (dx != 0 && dy != 0 ? std::sqrt(2.0) : 1.0) * res;
  }
  return metres;
}

void FleetManager::assign() {
  std::vector<Queued> queue;
  std::vector<FleetVehicle*> idle;
  {
    std::lock_guard lock(mutex_);
    if (queue_.empty()) return;
    queue = queue_;
    for (auto* v : vehicles_) {
      if (!active_.count(v->id())) idle.push_back(v);
    }
  }
  std::vector<std::pair<FleetVehicle*, VehicleSnapshot>> ready;
  for (auto* v : idle) {
    auto snap = v->snapshot();
    bool moving_aside = false;  // parking, or out of another's way without a mission: free to serve
    {
      std::lock_guard lock(mutex_);
      moving_aside = moves_.count(v->id()) > 0;
    }
    if ((snap.state == "idle" || (moving_aside && snap.state == "moving")) && snap.localized) ready.emplace_back(v, std::move(snap));
  }
  const auto dequeue = [this](std::int64_t id) {
    std::lock_guard lock(mutex_);
    queue_.erase(std::remove_if(queue_.begin(), queue_.end(), [id](const Queued& q) { return q.mission == id; }), queue_.end());
  };
  // The busy vehicles' ways matter only where there is a choice.
  const Ways ways = ready.size() > 1 ? busyWays(idle) : Ways{};
  const double res = site_.resolution();
  for (auto& q : queue) {
    if (q.steps.empty()) {
      transition(q.mission, db::MissionState::Failed, "the mission has no steps");
      dequeue(q.mission);
      continue;
    }
    if (ready.empty()) break;  // no idle vehicle now: the rest stay queued
    const auto chose_from = std::chrono::steady_clock::now();
    const double cpu_from = threadCpuMs();
    const MissionStep& target = q.steps[q.step];
    const planner::Pose2 goal{target.x, target.y, target.theta};
    std::size_t best = ready.size();
    double best_length = 0.0, best_head_on = 0.0;
    bool by_path = false;
    // The candidates' paths from one search back from the goal: the path plus the expected
    // waiting, the metres of it that run head-on into a busy vehicle's way (it waits there till
    // that one has passed). A vehicle with a path beats one without.
    std::vector<std::size_t> eligible;
    std::vector<planner::Pose2> from;
    for (std::size_t i = 0; i < ready.size(); ++i) {
      if (q.requested_vehicle && *q.requested_vehicle != ready[i].first->id()) continue;
      eligible.push_back(i);
      from.push_back(ready[i].second.pose);
    }
    std::optional<SiteMap::Choice> choice;
    if (traffic_config_.assign_by_cost) {
      // (Called under the site map's lock: nothing in it may ask the site map.)
      choice = site_.cheapestTo(goal, from, [&](std::size_t, const SiteMap::Route& r) { return headOnMetres(r.cells, ways, res); });
    } else {
      // Every candidate's path from one whole field, ranked by its metres plus the waiting.
      auto routes = site_.routesTo(goal, from);
      std::optional<std::size_t> pick;
      double pick_head_on = 0.0;
      for (std::size_t k = 0; k < routes.size(); ++k) {
        if (!routes[k]) continue;
        const double head_on = headOnMetres(routes[k]->cells, ways, res);
        if (!pick || routes[k]->length_m + head_on < routes[*pick]->length_m + pick_head_on) {
          pick = k;
          pick_head_on = head_on;
        }
      }
      if (pick) {
        const double length = routes[*pick]->length_m;
        choice = SiteMap::Choice{*pick, std::move(*routes[*pick]), length, pick_head_on, 0};
      }
    }
    if (choice) {
      best = eligible[choice->index];
      best_length = choice->route.length_m;
      best_head_on = choice->extra_m;
      by_path = true;
    } else {
      // No path for any: the nearest as the crow flies (what its scanners saw may be clutter
      // that its own planner will find a way around).
      double nearest = 0.0;
      for (const std::size_t i : eligible) {
        const planner::Pose2& at = ready[i].second.pose;
        const double l = std::hypot(goal.x - at.x, goal.y - at.y);
        if (best == ready.size() || l < nearest) {
          best = i;
          nearest = l;
        }
      }
      best_length = nearest;
    }
    if (best == ready.size()) continue;  // the vehicle it names is busy
    {
      // The CPU time's span lies inside the wall time's: never more than it.
      const double cpu_ms = threadCpuMs() - cpu_from;
      const double ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - chose_from).count();
      std::lock_guard lock(mutex_);
      assign_ms_.add(ms);
      assign_cpu_ms_.add(cpu_ms);
    }
    FleetVehicle* v = ready[best].first;
    char head_on[80] = "";
    if (best_head_on > 0.0) std::snprintf(head_on, sizeof head_on, ", %.1f m of it head-on on a busy vehicle's way", best_head_on);
    char why[200];
    std::snprintf(why, sizeof why, "assigned to %s (%s %.1f m%s)", v->id().c_str(), by_path ? "planned path" : "straight line", best_length,
                  head_on);
    if (!transition(q.mission, db::MissionState::Assigned, why, v->id())) {  // cancelled meanwhile
      dequeue(q.mission);
      continue;
    }
    Active a;
    a.mission = q.mission;
    a.priority = q.priority;
    a.deadline_ms = q.deadline_ms;
    a.requested_vehicle = q.requested_vehicle;
    a.steps = q.steps;
    a.step = q.step;
    {
      std::lock_guard lock(mutex_);
      // A cancel between the write above and here took it out of the queue: it is not driven.
      const auto it = std::find_if(queue_.begin(), queue_.end(), [&](const Queued& x) { return x.mission == q.mission; });
      if (it == queue_.end()) continue;
      queue_.erase(it);
      const MissionStep& s = a.steps[a.step];
      a.goal = v->goTo({s.x, s.y, s.theta});
      active_[v->id()] = a;
      moves_.erase(v->id());
    }
    ready.erase(ready.begin() + static_cast<std::ptrdiff_t>(best));
    transition(q.mission, db::MissionState::Active, "driving to step " + std::to_string(q.step + 1) + " of " + std::to_string(q.steps.size()));
  }
}

namespace {

/// The part of `path` still ahead of `pose`: from the pose, on from its projection onto the
/// nearest segment (the rest of that segment kept, so no corner ahead is cut).
std::vector<planner::Point2> aheadOf(const planner::Pose2& pose, const std::vector<planner::Point2>& path) {
  if (path.size() < 2) return {};
  const planner::PathProjection p = planner::projectOnPath(path, {pose.x, pose.y});
  std::vector<planner::Point2> out{{pose.x, pose.y}};
  out.insert(out.end(), path.begin() + static_cast<std::ptrdiff_t>(std::min(p.segment + 1, path.size() - 1)), path.end());
  if (out.size() < 2) out.push_back(path.back());
  return out;
}

bool intersects(const std::vector<std::size_t>& a, const std::vector<std::size_t>& b) {
  std::size_t i = 0, j = 0;  // both ascending
  while (i < a.size() && j < b.size()) {
    if (a[i] == b[j]) return true;
    if (a[i] < b[j]) {
      ++i;
    } else {
      ++j;
    }
  }
  return false;
}

}  // namespace

void FleetManager::settleTraffic() {
  if (!traffic_) return;
  if (site_.version() != traffic_grid_version_ || traffic_->grid().width() == 0) {
    traffic_->setGrid(site_.grid());
    traffic_grid_version_ = site_.version();
  }
  const std::int64_t now = now_();
  std::map<std::string, Active> active;
  std::map<std::string, Move> moves;
  {
    std::lock_guard lock(mutex_);
    active = active_;
    moves = moves_;
  }
  const std::size_t n = vehicles_.size();
  std::vector<VehicleSnapshot> snaps(n);
  std::vector<TrafficInput> in(n);
  for (std::size_t i = 0; i < n; ++i) {
    FleetVehicle* v = vehicles_[i];
    snaps[i] = v->snapshot();
    const VehicleSnapshot& s = snaps[i];
    TrafficInput& t = in[i];
    t.id = v->id();
    t.pose = s.pose;
    t.speed_m_s = std::abs(s.speed_m_s);
    t.half_length_m = s.length_m / 2;
    t.half_width_m = s.width_m / 2;
    t.online = s.state != "offline";
    t.priority = INT64_MIN;
    t.age = INT64_MAX;
    const auto a = active.find(t.id);
    const auto m = moves.find(t.id);
    const bool has_goal = a != active.end() || m != moves.end();
    t.driving = has_goal && t.online && (s.state == "moving" || s.state == "blocked") && s.path.size() >= 2;
    if (t.driving) t.path = aheadOf(s.pose, s.path);
    if (a != active.end()) {
      t.priority = a->second.yield ? a->second.yield->priority : a->second.priority;
      t.age = a->second.mission;
    } else if (m != moves.end()) {
      t.priority = m->second.yield ? m->second.yield->priority : INT64_MIN + 1;
    }
  }
  const auto index = [&](const std::string& id) -> std::optional<std::size_t> {
    for (std::size_t i = 0; i < n; ++i) {
      if (in[i].id == id) return i;
    }
    return std::nullopt;
  };
  std::erase_if(failed_yields_, [&](const auto& f) { return f.second <= now; });
  // Who makes way for whom already (the inputs above do not know one another's indices yet).
  for (std::size_t i = 0; i < n; ++i) {
    const auto a = active.find(in[i].id);
    const auto m = moves.find(in[i].id);
    const std::optional<Yield>* y = a != active.end() ? &a->second.yield : m != moves.end() ? &m->second.yield : nullptr;
    in[i].yielding = y && *y;
    if (in[i].yielding) in[i].yielding_to = index((*y)->to);
  }
  for (const auto& [pair, until] : failed_yields_) {
    const auto y = index(pair.first), to = index(pair.second);
    if (y && to) in[*y].failed_to_yield_to.push_back(*to);
  }
  const TrafficRound round = traffic_->settle(in);

  // Deadlocks: each cycle counted when it appears, and as resolved when it is gone.
  std::vector<std::vector<std::string>> cycles;
  for (const auto& c : round.deadlocks) {
    std::vector<std::string> ids;
    for (const std::size_t k : c) ids.push_back(in[k].id);
    std::sort(ids.begin(), ids.end());
    cycles.push_back(std::move(ids));
  }
  std::uint64_t detected = 0, resolved = 0;
  for (const auto& c : cycles) detected += std::find(deadlocks_.begin(), deadlocks_.end(), c) == deadlocks_.end() ? 1 : 0;
  for (const auto& c : deadlocks_) resolved += std::find(cycles.begin(), cycles.end(), c) == cycles.end() ? 1 : 0;
  deadlocks_ = std::move(cycles);

  // Yields start: a vehicle with a mission leaves it for a while; one without moves aside.
  std::uint64_t yields = 0, parkings = 0;
  std::vector<std::pair<std::int64_t, std::string>> notes;
  for (std::size_t i = 0; i < n; ++i) {
    const TrafficDecision& d = round.vehicles[i];
    if (!d.yield_to || !d.aside || !in[i].online) continue;
    const std::string& vid = in[i].id;
    Yield y;
    y.to = in[*d.yield_to].id;
    y.priority = in[*d.yield_to].priority == INT64_MAX ? INT64_MAX : in[*d.yield_to].priority + 1;
    // One backing off for another to leave a dead end goes first (the other, making way for it,
    // gets its priority + 1): its claim away from the mouth comes before the other's way out.
    if (d.way_out) y.priority = in[i].priority >= INT64_MAX - 2 ? INT64_MAX : in[i].priority + 2;
    // Where it stands and where it was about to drive: it goes on once the other's way is clear of both.
    y.from_cells = traffic_->footprintCells(in[i].pose, in[i].half_length_m, in[i].half_width_m);
    const auto ahead = traffic_->sweptCells(in[i].path, 4.0, in[i].half_length_m, in[i].half_width_m);
    y.from_cells.insert(y.from_cells.end(), ahead.begin(), ahead.end());
    std::sort(y.from_cells.begin(), y.from_cells.end());
    y.from_cells.erase(std::unique(y.from_cells.begin(), y.from_cells.end()), y.from_cells.end());
    y.since_ms = now;
    y.placed_ms = now;
    y.through = d.aside_through;
    y.pass_cells = d.pass_cells;
    y.way_out = d.way_out;
    // Facing the way it drives there (no turn at the end), or as it stands when it stays; one
    // that stands for the other to pass it, as it stands (traffic control's heading).
    const double dx = d.aside->x - in[i].pose.x, dy = d.aside->y - in[i].pose.y;
    const double theta = d.aside_theta ? *d.aside_theta : std::hypot(dx, dy) > 0.3 ? std::atan2(dy, dx) : in[i].pose.theta;
    const planner::Pose2 target{d.aside->x, d.aside->y, theta};
    std::lock_guard lock(mutex_);
    // One that yields already goes on to a new place only once it stands at the last one (in
    // another's way there: a new waiter, or the same one further on).
    const GoalResult last = vehicles_[i]->goalResult();
    const bool here = std::hypot(dx, dy) < 0.3;  // the place it stands is out of the way already
    // ... or once it has been held on its way there for a while (another in its way aside).
    const auto standing = [&](const std::optional<Yield>& prev) {
      if (!prev) return true;
      if (here) return false;
      return (last.goal == prev->goal && (last.arrived || last.failed)) || (d.waiting && now - prev->placed_ms > 5000);
    };
    if (const auto it = active_.find(vid); it != active_.end()) {
      if (!standing(it->second.yield) || it->second.paused_offline || it->second.paused_operator || it->second.paused_error) continue;
      if (it->second.yield) y.since_ms = it->second.yield->since_ms;  // a yield re-placed still ends in time
      y.goal = vehicles_[i]->goTo(target);
      it->second.yield = y;
      notes.emplace_back(it->second.mission, "yielding to " + y.to + (d.in_deadlock ? " (deadlock)" : "") + ": out of its way");
    } else {
      const auto m = moves_.find(vid);
      if (m != moves_.end() && !standing(m->second.yield)) continue;
      Move mv;
      mv.target = target;
      mv.since_ms = m != moves_.end() && m->second.yield ? m->second.since_ms : now;
      y.goal = vehicles_[i]->goTo(target);
      mv.goal = y.goal;
      mv.yield = y;
      moves_[vid] = mv;
    }
    ++yields;
  }

  // Yields end: the one yielded to no longer needs the place (its way ahead clear of it), has
  // no goal any more, or the wait ran out. A move ends when its goal does.
  {
    std::lock_guard lock(mutex_);
    const std::int64_t timeout_ms = static_cast<std::int64_t>(traffic_config_.yield_timeout_s * 1000);
    const auto yieldOf = [&](const std::string& vid) -> const Yield* {
      if (const auto it = active_.find(vid); it != active_.end() && it->second.yield) return &*it->second.yield;
      if (const auto it = moves_.find(vid); it != moves_.end() && it->second.yield) return &*it->second.yield;
      return nullptr;
    };
    // A yield that did not get the yielder out of the way: it ran out of time, its way aside
    // could not be driven, or it stands held up by the very one it makes way for (unless that one
    // makes way for it meanwhile). Remembered, so that the other makes way first next time.
    const auto gaveUp = [&](const std::string& vid, const Yield& y, const GoalResult& r) {
      const auto self = index(vid), to = index(y.to);
      const Yield* back = yieldOf(y.to);
      const bool futile = self && to && round.vehicles[*self].waiting_for == *to && now - y.since_ms > 10000;
      const bool mutual = back && back->to == vid;  // the other makes way for it meanwhile: not futile yet
      const bool failed = now - y.since_ms > timeout_ms || (r.goal == y.goal && r.failed) || (futile && !mutual);
      if (failed) failed_yields_[{vid, y.to}] = now + timeout_ms;
      return failed;
    };
    for (auto& [vid, a] : active_) {
      if (!a.yield) continue;
      const auto to = index(a.yield->to);
      FleetVehicle* yv = vehicle(vid);
      const GoalResult yr = yv ? yv->goalResult() : GoalResult{};
      // A way aside that could not be driven ends the yield too: traffic control finds another
      // from where it is if it is still in the way.
      // One backing off for another to leave a dead end waits for it to find its way out.
      const bool awaited = to && !in[*to].driving && a.yield->way_out && in[*to].online &&
                           (active_.count(a.yield->to) > 0 || moves_.count(a.yield->to) > 0);
      bool done = !to || (!in[*to].driving && !awaited) || gaveUp(vid, *a.yield, yr);
      if (!done && !awaited) {
        const auto way = traffic_->sweptCells(in[*to].path, 1e9, in[*to].half_length_m, in[*to].half_width_m);
        done = !intersects(way, a.yield->from_cells);
      }
      FleetVehicle* v = vehicle(vid);
      if (!done || !v || a.paused_offline || a.paused_operator || a.paused_error) continue;
      const MissionStep& st = a.steps.at(a.step);
      a.goal = v->goTo({st.x, st.y, st.theta});
      notes.emplace_back(a.mission, "resuming step " + std::to_string(a.step + 1) + " after yielding to " + a.yield->to);
      a.yield.reset();
    }
    for (auto it = moves_.begin(); it != moves_.end();) {
      FleetVehicle* v = vehicle(it->first);
      const auto r = v ? v->goalResult() : GoalResult{};
      // A move held up longer than a yield may last is given up (the vehicle stops where it is;
      // traffic control sends it elsewhere if it is still in the way).
      const bool stale = it->second.yield && (now - it->second.since_ms > timeout_ms || gaveUp(it->first, *it->second.yield, r));
      const bool replaced = r.goal != it->second.goal;  // halted (a stop), or another goal since
      const bool ended = r.goal == it->second.goal && (r.arrived || r.failed);
      if (v && stale && !ended && !replaced) v->halt();
      if (!v || stale || replaced || ended) {
        it = moves_.erase(it);
      } else {
        ++it;
      }
    }
  }

  // Limits and the others' footprints to every vehicle, once this round's yields are settled. A
  // vehicle with a goal but no path reported yet may not move until its claim is known (fail
  // closed). One that yields plans round the others' places (obstacles for its planner), so that
  // its way aside does not lead through them.
  {
    // Vehicle with a goal -> whether it yields, to whom, and by a way through others.
    struct Giving {
      bool yields = false, through = false;
      std::string to;
    };
    std::map<std::string, Giving> goal_and_yield;
    std::map<std::string, std::vector<std::size_t>> pass_round;  // vehicle -> cells to keep its centre off
    {
      std::lock_guard lock(mutex_);
      const auto giving = [&](std::optional<Yield>& y) {
        if (!y) return Giving{};
        // The other finds no way round the place (its own map knows more than the site's): it
        // is let plan as before, and waits for the place to clear.
        const auto to = index(y->to);
        if (to && snaps[*to].state == "blocked") y->pass_cells.clear();
        if (!y->pass_cells.empty()) {
          auto& cells = pass_round[y->to];
          cells.insert(cells.end(), y->pass_cells.begin(), y->pass_cells.end());
        }
        return Giving{true, y->through, y->to};
      };
      for (auto& [vid, a] : active_) goal_and_yield[vid] = giving(a.yield);
      for (auto& [vid, m] : moves_) goal_and_yield[vid] = giving(m.yield);
    }
    for (std::size_t i = 0; i < n; ++i) {
      const auto gy = goal_and_yield.find(in[i].id);
      const bool has_goal = gy != goal_and_yield.end();
      const Giving give = has_goal ? gy->second : Giving{};
      const bool yielding = give.yields;
      std::vector<planner::IgnoredBox> others;
      std::vector<planner::Cell> obstacles;
      const auto own = traffic_->footprintCells(in[i].pose, in[i].half_length_m, in[i].half_width_m);
      for (const std::size_t c : traffic_->oneWayBarriers(in[i].pose, in[i].half_length_m, in[i].half_width_m)) {
        obstacles.push_back(traffic_->grid().cellAt(c));
      }
      // Round one that stands aside for it to pass.
      if (const auto p = pass_round.find(in[i].id); p != pass_round.end()) {
        for (const std::size_t c : p->second) {
          if (std::find(own.begin(), own.end(), c) == own.end()) obstacles.push_back(traffic_->grid().cellAt(c));
        }
      }
      for (std::size_t j = 0; j < n; ++j) {
        if (j == i) continue;
        others.push_back({in[j].pose, in[j].half_length_m + 0.2, in[j].half_width_m + 0.2});
        if (!yielding || (give.through && in[j].id != give.to)) continue;
        for (const std::size_t c : traffic_->footprintCells(in[j].pose, in[j].half_length_m, in[j].half_width_m)) {
          if (std::find(own.begin(), own.end(), c) == own.end()) obstacles.push_back(traffic_->grid().cellAt(c));
        }
      }
      std::optional<planner::Point2> stop_at;
      if (in[i].driving) {
        stop_at = round.vehicles[i].stop_at;
      } else if (has_goal) {
        stop_at = planner::Point2{in[i].pose.x, in[i].pose.y};
      }
      vehicles_[i]->setTraffic(stop_at, std::move(others), std::move(obstacles));
    }
  }

  // Parking: a vehicle idle for a while goes to the nearest free spot.
  if (!traffic_config_.parking.empty()) {
    for (std::size_t i = 0; i < n; ++i) {
      const std::string& vid = in[i].id;
      bool busy = false;
      {
        std::lock_guard lock(mutex_);
        busy = active_.count(vid) > 0 || moves_.count(vid) > 0;
      }
      if (busy || snaps[i].state != "idle" || !snaps[i].localized) {
        idle_since_ms_.erase(vid);
        continue;
      }
      const auto since = idle_since_ms_.emplace(vid, now).first->second;
      if (now - since < static_cast<std::int64_t>(traffic_config_.park_after_s * 1000)) continue;
      // At a spot already: stays. Else the nearest spot no vehicle stands at or drives to.
      const auto at = [&](const planner::Pose2& p, const planner::Pose2& q) { return std::hypot(p.x - q.x, p.y - q.y) < 0.5; };
      const auto& spots = traffic_config_.parking;
      if (std::any_of(spots.begin(), spots.end(), [&](const planner::Pose2& p) { return at(p, in[i].pose); })) continue;
      std::optional<planner::Pose2> best;
      double best_len = 0.0;
      for (const auto& p : spots) {
        bool taken = false;
        for (std::size_t j = 0; j < n && !taken; ++j) taken = j != i && at(p, in[j].pose);
        {
          std::lock_guard lock(mutex_);
          for (const auto& [other, mv] : moves_) taken = taken || at(mv.target, p);
        }
        if (taken) continue;
        const auto len = site_.pathLength(in[i].pose, p);
        if (len && (!best || *len < best_len)) {
          best = p;
          best_len = *len;
        }
      }
      if (!best) continue;
      std::lock_guard lock(mutex_);
      Move mv;
      mv.parking = true;
      mv.since_ms = now;
      mv.target = *best;
      mv.goal = vehicles_[i]->goTo(*best);
      moves_[vid] = mv;
      idle_since_ms_.erase(vid);
      ++parkings;
    }
  }

  // What the API shows, and the counters.
  {
  std::lock_guard lock(mutex_);
  counters_.deadlocks_detected += detected;
  counters_.deadlocks_resolved += resolved;
  counters_.yields += yields;
  counters_.parkings += parkings;
  for (std::size_t i = 0; i < n; ++i) {
    const TrafficDecision& d = round.vehicles[i];
    const std::string& vid = in[i].id;
    TrafficView view;
    for (const std::size_t c : d.cells) view.claimed_cells.push_back(traffic_->grid().cellAt(c));
    const auto a = active_.find(vid);
    const auto m = moves_.find(vid);
    const bool yielding = (a != active_.end() && a->second.yield) || (m != moves_.end() && m->second.yield);
    const bool waiting = in[i].driving && d.waiting && d.claimed_ahead_m < 0.5;
    if (yielding) {
      view.state = TrafficState::Yielding;
    } else if (waiting) {
      view.state = TrafficState::Waiting;
    } else if (m != moves_.end() && m->second.parking) {
      view.state = TrafficState::Parking;
    }
    if (d.waiting_for && d.waiting) view.waiting_for = in[*d.waiting_for].id;
    if (waiting) {
      const auto [since, began] = waiting_since_ms_.emplace(vid, now);
      if (began) {
        ++counters_.waits;
        waiting_for_at_start_[vid] = view.waiting_for.value_or("");
      }
      const double waited_s = static_cast<double>(now - since->second) / 1000.0;
      if (waited_s > counters_.max_wait_s) {
        counters_.max_wait_s = waited_s;
        counters_.longest_wait = {vid, waiting_for_at_start_[vid], static_cast<double>(since->second) / 1000.0,
                                  {in[i].pose.x, in[i].pose.y}};
      }
    } else {
      waiting_since_ms_.erase(vid);
      waiting_for_at_start_.erase(vid);
    }
    traffic_views_[vid] = std::move(view);
  }
  }
  // Written outside the fleet's lock (the database's lock comes first).
  for (const auto& [id, text] : notes) store_.note(id, text, now);
}

bool FleetManager::cancel(std::int64_t id, const std::string& reason) {
  const auto m = store_.get(id);
  // Written first: a database that refuses the write (a full disk) throws here, and the mission
  // stays what it was, driven on, instead of dropped by the fleet while the database keeps it.
  // A mission final already is not cancelled, but nothing of it is left queued or driven.
  const bool cancelled = m && !db::isFinalState(m->state) && transition(id, db::MissionState::Cancelled, reason);
  std::string driving;
  {
    std::lock_guard lock(mutex_);
    queue_.erase(std::remove_if(queue_.begin(), queue_.end(), [id](const Queued& q) { return q.mission == id; }), queue_.end());
    for (const auto& [vid, a] : active_) {
      if (a.mission == id) driving = vid;
    }
    if (!driving.empty()) active_.erase(driving);
  }
  if (!driving.empty()) {
    if (auto* v = vehicle(driving)) v->halt();
  }
  wake();
  return cancelled;
}

std::optional<std::string> FleetManager::vehicleAction(const std::string& vid, const std::string& action, const std::string& who) {
  FleetVehicle* v = vehicle(vid);
  if (!v) return "unknown vehicle";
  std::optional<std::int64_t> mission;
  {
    std::lock_guard lock(mutex_);
    if (const auto it = active_.find(vid); it != active_.end()) mission = it->second.mission;
  }
  const auto setOperatorPause = [&](bool paused) {
    std::lock_guard lock(mutex_);
    if (const auto it = active_.find(vid); it != active_.end()) it->second.paused_operator = paused;
  };
  if (action == "pause") {
    v->setPaused(true);
    if (mission) {
      setOperatorPause(true);
      transition(*mission, db::MissionState::Paused, "paused by " + who);
    }
  } else if (action == "resume") {
    v->setPaused(false);
    if (mission) {
      setOperatorPause(false);
      transition(*mission, db::MissionState::Active, "resumed by " + who);
    }
  } else if (action == "stop") {
    v->setPaused(false);
    v->halt();
    if (mission) cancel(*mission, "vehicle stopped by " + who);
  } else if (action == "resetError") {
    v->resetError();
  } else {
    return "unknown action '" + action + "' (pause, resume, stop, resetError)";
  }
  wake();
  return std::nullopt;
}

}  // namespace agv::server
