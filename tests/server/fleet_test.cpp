// The fleet manager with fake vehicles: round by round (tick), no threads of its own, a real
// SQLite file. Priority, deadline and age; assignment by path cost (or length) on the site map; step
// completion and failure; pause while offline; cancel; a restart requeues what was interrupted.
#include <catch2/catch.hpp>

#include <atomic>
#include <filesystem>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "agv/db/database.hpp"
#include "agv/db/mission_store.hpp"
#include "agv/server/fleet.hpp"
#include "agv/server/site_map.hpp"

namespace fs = std::filesystem;
using namespace agv;
using server::FleetManager;
using server::MissionStep;

namespace {

/// A vehicle that does what the test says: it stands where it is put, takes goals, and reports
/// a goal's end when told to.
class FakeVehicle final : public server::FleetVehicle {
 public:
  FakeVehicle(std::string id, planner::Pose2 pose) : id_(std::move(id)) {
    snap_.id = id_;
    snap_.state = "idle";
    snap_.localized = true;
    snap_.pose = pose;
    snap_.lms151 = snap_.nav200 = snap_.motor = "up";
  }
  const std::string& id() const override { return id_; }
  std::uint64_t goTo(const planner::Pose2& goal) override {
    std::lock_guard lock(mutex_);
    goals.push_back(goal);
    result_ = {++seq_, false, false, {}};
    snap_.state = "moving";
    return seq_;
  }
  void halt() override {
    std::lock_guard lock(mutex_);
    ++halts;
    result_ = {++seq_, false, false, {}};
    snap_.state = "idle";
  }
  void setPaused(bool p) override {
    std::lock_guard lock(mutex_);
    paused_ = p;
  }
  bool paused() const override {
    std::lock_guard lock(mutex_);
    return paused_;
  }
  std::optional<std::string> resetError() override { return std::nullopt; }
  server::GoalResult goalResult() const override {
    std::lock_guard lock(mutex_);
    return result_;
  }
  server::VehicleSnapshot snapshot() const override {
    std::lock_guard lock(mutex_);
    return snap_;
  }
  bool online() const override {
    std::lock_guard lock(mutex_);
    return snap_.state != "offline";
  }
  std::vector<planner::CellChange> takeChanges() override { return {}; }
  void setTraffic(std::optional<planner::Point2> stop_at, std::vector<planner::IgnoredBox> others,
                  std::vector<planner::Cell> /*obstacles*/) override {
    std::lock_guard lock(mutex_);
    stop_at_ = stop_at;
    others_ = std::move(others);
  }
  void setListener(std::function<void()> l) override {
    std::lock_guard lock(mutex_);
    listener_ = std::move(l);
  }

  /// The test's hands: the goal ends (arrived at its pose, or failed), the links go down or up.
  void arrive() {
    std::function<void()> l;
    {
      std::lock_guard lock(mutex_);
      result_.arrived = true;
      snap_.state = "idle";
      if (!goals.empty()) snap_.pose = goals.back();
      l = listener_;
    }
    if (l) l();
  }
  void fail(const std::string& why) {
    std::lock_guard lock(mutex_);
    result_.failed = true;
    result_.reason = why;
    snap_.state = "idle";
  }
  void setState(const std::string& s) {
    std::lock_guard lock(mutex_);
    snap_.state = s;
  }

  std::vector<planner::Pose2> goals;
  int halts = 0;
  std::optional<planner::Point2> stopAt() const {
    std::lock_guard lock(mutex_);
    return stop_at_;
  }
  std::size_t othersTold() const {
    std::lock_guard lock(mutex_);
    return others_.size();
  }
  void setPath(std::vector<planner::Point2> path) {
    std::lock_guard lock(mutex_);
    snap_.path = std::move(path);
  }
  void setPose(planner::Pose2 p) {
    std::lock_guard lock(mutex_);
    snap_.pose = p;
  }

 private:
  std::optional<planner::Point2> stop_at_;
  std::vector<planner::IgnoredBox> others_;
  std::string id_;
  mutable std::mutex mutex_;
  server::VehicleSnapshot snap_;
  server::GoalResult result_;
  std::uint64_t seq_ = 0;
  bool paused_ = false;
  std::function<void()> listener_;
};

struct Site {
  fs::path dir;
  std::unique_ptr<db::Database> database;
  std::unique_ptr<db::MissionStore> store;
  server::SiteMap map{planner::OccupancyGrid(100, 40, 0.3), {1.0, true}};  // 30 m x 12 m, open
  std::int64_t clock = 1'700'000'000'000;

  Site() {
    dir = fs::temp_directory_path() / ("agv-fleet-test-" + std::to_string(::getpid()) + "-" + std::to_string(counter()++));
    fs::remove_all(dir);
    fs::create_directories(dir);
    open();
  }
  ~Site() { fs::remove_all(dir); }
  void open() {
    store.reset();
    database = std::make_unique<db::Database>(dir / "agvd.db");
    store = std::make_unique<db::MissionStore>(*database);
  }
  static int& counter() {
    static int n = 0;
    return n;
  }
  FleetManager::Clock now() {
    return [this] { return clock += 10; };
  }
};

db::Mission mission(std::vector<MissionStep> steps, std::int64_t priority = 0, std::optional<std::int64_t> deadline = std::nullopt,
                    std::optional<std::string> vehicle = std::nullopt) {
  db::Mission m;
  m.steps = FleetManager::encodeSteps(steps);
  m.priority = priority;
  m.deadline_ms = deadline;
  m.requested_vehicle = std::move(vehicle);
  return m;
}

std::string stateOf(Site& s, std::int64_t id) { return s.store->get(id)->state; }

}  // namespace

TEST_CASE("fleet: a submitted mission goes to the idle vehicle with the shortest path, step by step to completion") {
  Site site;
  FakeVehicle near("agv-1", {3, 3, 0}), far("agv-2", {27, 9, 0});
  FleetManager fleet(*site.store, site.map, {&far, &near}, site.now());
  std::vector<std::string> events;
  fleet.onEvent([&](const db::MissionEvent& e, const db::Mission&) { events.push_back(e.state); });

  const auto [m, outcome] = fleet.submit(mission({{6, 3, 0, std::string("A")}, {9, 6, 1.5, std::nullopt}}));
  CHECK(outcome == db::CreateOutcome::Created);
  CHECK(stateOf(site, m.id) == "queued");
  CHECK(fleet.queued() == 1);
  fleet.tick();
  CHECK(stateOf(site, m.id) == "active");
  CHECK(fleet.missionOf("agv-1") == m.id);
  CHECK_FALSE(fleet.missionOf("agv-2"));
  REQUIRE(near.goals.size() == 1);
  CHECK(near.goals[0].x == 6.0);
  CHECK(far.goals.empty());
  const auto assigned = site.store->events(m.id);
  CHECK(assigned[1].reason.find("assigned to agv-1 (planned path 3.0 m)") == 0);

  near.arrive();  // step 1 reached
  fleet.tick();
  REQUIRE(near.goals.size() == 2);
  CHECK(near.goals[1].theta == 1.5);
  CHECK(site.store->get(m.id)->current_step == 1);
  near.arrive();
  fleet.tick();
  CHECK(stateOf(site, m.id) == "completed");
  CHECK_FALSE(fleet.missionOf("agv-1"));
  CHECK(events == std::vector<std::string>{"assigned", "active", "active", "completed"});
}

TEST_CASE("fleet: the queue goes by priority, then deadline, then age, and a named vehicle waits for that vehicle") {
  Site site;
  FakeVehicle v("agv-1", {3, 3, 0}), w("agv-2", {20, 3, 0});
  w.setState("moving");  // busy with something else: not idle
  FleetManager fleet(*site.store, site.map, {&v, &w}, site.now());
  const auto old_low = fleet.submit(mission({{5, 5, 0, {}}}, 0)).first;
  const auto late_high = fleet.submit(mission({{6, 5, 0, {}}}, 5, site.clock + 90'000)).first;
  const auto soon_high = fleet.submit(mission({{7, 5, 0, {}}}, 5, site.clock + 60'000)).first;
  const auto for_w = fleet.submit(mission({{8, 5, 0, {}}}, 9, std::nullopt, std::string("agv-2"))).first;
  fleet.tick();
  // agv-2 is busy: its mission waits; agv-1 takes the most urgent of the rest.
  CHECK(stateOf(site, for_w.id) == "queued");
  CHECK(fleet.missionOf("agv-1") == soon_high.id);
  v.arrive();
  fleet.tick();
  CHECK(fleet.missionOf("agv-1") == late_high.id);
  v.arrive();
  fleet.tick();
  CHECK(fleet.missionOf("agv-1") == old_low.id);
  w.setState("idle");
  fleet.tick();
  CHECK(fleet.missionOf("agv-2") == for_w.id);
}

TEST_CASE("fleet: a failed step fails the mission with the vehicle's reason, and offline pauses while back resumes") {
  Site site;
  FakeVehicle v("agv-1", {3, 3, 0});
  FleetManager fleet(*site.store, site.map, {&v}, site.now());
  const auto a = fleet.submit(mission({{10, 3, 0, {}}})).first;
  fleet.tick();
  v.setState("offline");
  fleet.tick();
  CHECK(stateOf(site, a.id) == "paused");
  CHECK(v.halts == 1);
  CHECK(site.store->events(a.id).back().reason.find("device link of agv-1 lost") == 0);
  v.setState("idle");
  fleet.tick();
  CHECK(stateOf(site, a.id) == "active");
  CHECK(v.goals.size() == 2);  // the step sent again
  v.fail("goal unreachable: blocked");
  fleet.tick();
  CHECK(stateOf(site, a.id) == "failed");
  CHECK(site.store->get(a.id)->failure_reason == std::optional<std::string>("goal unreachable: blocked"));
  CHECK_FALSE(fleet.missionOf("agv-1"));
}

TEST_CASE("fleet: cancel takes a mission out of the queue or off its vehicle, and never twice") {
  Site site;
  FakeVehicle v("agv-1", {3, 3, 0});
  FleetManager fleet(*site.store, site.map, {&v}, site.now());
  const auto driving = fleet.submit(mission({{10, 3, 0, {}}})).first;
  fleet.tick();
  const auto waiting = fleet.submit(mission({{12, 3, 0, {}}})).first;
  CHECK(fleet.cancel(waiting.id, "not needed"));
  CHECK(fleet.queued() == 0);
  CHECK(fleet.cancel(driving.id, "cancelled by the test"));
  CHECK(v.halts == 1);
  CHECK_FALSE(fleet.missionOf("agv-1"));
  CHECK_FALSE(fleet.cancel(driving.id, "again"));
  CHECK_FALSE(fleet.cancel(9999, "unknown"));
  // The vehicle's late arrival changes nothing.
  v.arrive();
  fleet.tick();
  CHECK(stateOf(site, driving.id) == "cancelled");
  CHECK(stateOf(site, waiting.id) == "cancelled");
}

TEST_CASE("fleet: a mission is unfinished in every instant until final, the instant of its assignment too") {
  Site site;
  FakeVehicle v("agv-1", {3, 3, 0}), w("agv-2", {27, 9, 0});
  FleetManager fleet(*site.store, site.map, {&v, &w}, site.now());
  // What a map switch asks at the instant the assignment is written (the mission's "assigned"
  // event), before the vehicle drives it: agvd refused a switch on missionOf alone, and let one
  // through in that instant under load.
  std::vector<std::string> at_assignment;
  bool driven_then = true;
  fleet.onEvent([&](const db::MissionEvent& e, const db::Mission&) {
    if (e.state != "assigned") return;
    at_assignment = fleet.unfinished();
    driven_then = fleet.missionOf("agv-1").has_value();
  });
  const auto driving = fleet.submit(mission({{6, 3, 0, {}}}, 0, std::nullopt, std::string("agv-1"))).first;
  CHECK(fleet.unfinished() == std::vector<std::string>{"mission " + std::to_string(driving.id) + ", queued for agv-1"});
  fleet.tick();
  CHECK_FALSE(driven_then);
  CHECK(at_assignment == std::vector<std::string>{"mission " + std::to_string(driving.id) + ", queued for agv-1"});
  CHECK(fleet.unfinished() == std::vector<std::string>{"agv-1 (mission " + std::to_string(driving.id) + ")"});
  v.arrive();
  fleet.tick();
  CHECK(stateOf(site, driving.id) == "completed");
  CHECK(fleet.unfinished().empty());
}

TEST_CASE("fleet: an idempotent replay queues nothing twice") {
  Site site;
  FakeVehicle v("agv-1", {3, 3, 0});
  FleetManager fleet(*site.store, site.map, {&v}, site.now());
  const auto first = fleet.submit(mission({{10, 3, 0, {}}}), std::string("key-1"), "hash-a");
  const auto again = fleet.submit(mission({{10, 3, 0, {}}}), std::string("key-1"), "hash-a");
  const auto other = fleet.submit(mission({{11, 3, 0, {}}}), std::string("key-1"), "hash-b");
  CHECK(again.second == db::CreateOutcome::Replayed);
  CHECK(other.second == db::CreateOutcome::KeyConflict);
  CHECK(again.first.id == first.first.id);
  CHECK(fleet.queued() == 1);
}

TEST_CASE("fleet: after a restart, interrupted missions are queued again at their step and driven on") {
  Site site;
  std::int64_t id = 0;
  {
    FakeVehicle v("agv-1", {3, 3, 0});
    FleetManager fleet(*site.store, site.map, {&v}, site.now());
    id = fleet.submit(mission({{6, 3, 0, {}}, {9, 3, 0, {}}, {12, 3, 0, {}}})).first.id;
    fleet.tick();
    v.arrive();
    fleet.tick();  // at step 2 of 3
    REQUIRE(site.store->get(id)->current_step == 1);
  }
  site.open();  // agvd killed and started again on the same file
  FakeVehicle v("agv-1", {6, 3, 0});
  FleetManager fleet(*site.store, site.map, {&v}, site.now());
  fleet.recover();
  CHECK(stateOf(site, id) == "queued");
  CHECK(site.store->events(id).back().reason == "agvd restarted: interrupted at step 2, queued again");
  fleet.tick();
  REQUIRE(v.goals.size() == 1);
  CHECK(v.goals[0].x == 9.0);  // step 2, not step 1 again
  v.arrive();
  fleet.tick();
  v.arrive();
  fleet.tick();
  CHECK(stateOf(site, id) == "completed");
}

TEST_CASE("fleet: the worker is woken by a submit and by a vehicle's news, and a round that throws is counted") {
  Site site;
  FakeVehicle v("agv-1", {3, 3, 0});
  FleetManager fleet(*site.store, site.map, {&v}, site.now());
  fleet.start();
  const auto m = fleet.submit(mission({{10, 3, 0, {}}})).first;
  for (int i = 0; i < 200 && !fleet.missionOf("agv-1"); ++i) std::this_thread::sleep_for(std::chrono::milliseconds(10));
  CHECK(fleet.missionOf("agv-1") == m.id);
  v.arrive();
  for (int i = 0; i < 200 && stateOf(site, m.id) != "completed"; ++i) std::this_thread::sleep_for(std::chrono::milliseconds(10));
  CHECK(stateOf(site, m.id) == "completed");
  fleet.stop();
  CHECK(fleet.rounds() > 0);
  CHECK(fleet.failedRounds() == 0);
}

TEST_CASE("fleet: a cancel while the mission is being assigned leaves the vehicle free and drives nothing") {
  Site site;
  FakeVehicle v("agv-1", {3, 3, 0});
  FleetManager fleet(*site.store, site.map, {&v}, site.now());
  // The cancel lands between the fleet's write of "assigned" and its goal to the vehicle (an
  // event sink runs right there, as the API's cancel can).
  std::int64_t doomed = 0;
  fleet.onEvent([&](const db::MissionEvent& e, const db::Mission& m) {
    if (e.state == "assigned" && m.id == doomed) fleet.cancel(m.id, "cancelled by the WMS");
  });
  const auto m = fleet.submit(mission({{10, 3, 0, {}}, {12, 3, 0, {}}})).first;
  doomed = m.id;
  fleet.tick();
  CHECK(stateOf(site, m.id) == "cancelled");
  CHECK(v.goals.empty());
  CHECK_FALSE(fleet.missionOf("agv-1"));
  CHECK(fleet.queued() == 0);
  // The vehicle takes the next mission.
  const auto next = fleet.submit(mission({{5, 3, 0, {}}})).first;
  fleet.tick();
  CHECK(fleet.missionOf("agv-1") == next.id);
}

TEST_CASE("fleet: an event sink that throws is logged and the fleet goes on") {
  Site site;
  FakeVehicle v("agv-1", {3, 3, 0});
  FleetManager fleet(*site.store, site.map, {&v}, site.now());
  std::vector<std::string> logged;
  fleet.onError([&](const std::string& line) { logged.push_back(line); });
  fleet.onEvent([](const db::MissionEvent&, const db::Mission&) { throw std::runtime_error("stream gone"); });
  const auto m = fleet.submit(mission({{10, 3, 0, {}}})).first;
  fleet.tick();
  CHECK(fleet.missionOf("agv-1") == m.id);
  REQUIRE(fleet.cancel(m.id, "cancelled by the test"));
  CHECK(v.halts == 1);
  CHECK_FALSE(fleet.missionOf("agv-1"));
  REQUIRE_FALSE(logged.empty());
  CHECK(logged.front().find("stream gone") != std::string::npos);
}

namespace {

std::vector<planner::Point2> straight(planner::Point2 a, planner::Point2 b) {
  std::vector<planner::Point2> out;
  for (int i = 0; i <= 100; ++i) {
    const double u = i / 100.0;
    out.push_back({a.x + u * (b.x - a.x), a.y + u * (b.y - a.y)});
  }
  return out;
}

}  // namespace

TEST_CASE("fleet: traffic: head-on, the newer mission's vehicle yields out of the way and resumes once passed") {
  Site site;
  FakeVehicle east("agv-1", {8, 6, 0}), west("agv-2", {11, 6, 3.14159});
  FleetManager fleet(*site.store, site.map, {&east, &west}, site.now());
  const auto first = fleet.submit(mission({{25, 6, 0, {}}}, 0, std::nullopt, std::string("agv-1"))).first;
  const auto second = fleet.submit(mission({{2, 6, 3.14159, {}}}, 0, std::nullopt, std::string("agv-2"))).first;
  fleet.tick();
  REQUIRE(fleet.missionOf("agv-1") == first.id);
  REQUIRE(fleet.missionOf("agv-2") == second.id);
  // Both drive towards each other on one line.
  east.setPath(straight({8, 6}, {25, 6}));
  west.setPath(straight({11, 6}, {2, 6}));
  fleet.tick();
  // Traffic control told each vehicle where to stop and where the other is.
  REQUIRE(east.stopAt());
  CHECK(east.stopAt()->x < 11.0 - 0.8);
  CHECK(east.othersTold() == 1);
  const auto te = fleet.traffic("agv-1"), tw = fleet.traffic("agv-2");
  CHECK(te.waiting_for == std::optional<std::string>("agv-2"));
  CHECK(tw.state == server::TrafficState::Yielding);
  CHECK(fleet.trafficCounters().deadlocks_detected == 1);
  CHECK(fleet.trafficCounters().yields == 1);
  CHECK_FALSE(te.claimed_cells.empty());
  // agv-2 was sent aside, off agv-1's way (the line y = 6).
  REQUIRE(west.goals.size() == 2);
  const planner::Pose2 aside = west.goals.back();
  CHECK(std::abs(aside.y - 6.0) > 1.0);
  const auto notes = site.store->events(second.id);
  CHECK(notes.back().reason.find("yielding to agv-1 (deadlock)") == 0);
  // It gets there; agv-1 drives past: the mission of agv-2 resumes towards its goal.
  west.setPose(aside);
  west.setPath({});
  west.arrive();
  east.setPose({20, 6, 0});
  east.setPath(straight({20, 6}, {25, 6}));
  fleet.tick();
  REQUIRE(west.goals.size() == 3);
  CHECK(west.goals.back().x == 2.0);
  CHECK(fleet.traffic("agv-2").state == server::TrafficState::Free);
  CHECK(stateOf(site, second.id) == "active");
  CHECK(fleet.trafficCounters().deadlocks_resolved == 1);
}

TEST_CASE("fleet: traffic: a mission to where another vehicle stands idle is handed over to it, unless it names its vehicle") {
  Site site;
  FakeVehicle near("agv-1", {5, 6, 0}), far("agv-2", {14, 6, 0});
  FleetManager fleet(*site.store, site.map, {&near, &far}, site.now());
  // agv-2 is busy driving to (20, 6) when a mission to the same place comes: agv-1 gets it.
  const auto first = fleet.submit(mission({{20, 6, 0, {}}}, 0, std::nullopt, std::string("agv-2"))).first;
  fleet.tick();
  const auto second = fleet.submit(mission({{20, 6, 0, {}}})).first;
  fleet.tick();
  REQUIRE(fleet.missionOf("agv-1") == second.id);
  REQUIRE(near.goals.size() == 1);
  near.setPose({12, 6, 0});
  near.setPath(straight({12, 6}, {20, 6}));
  far.setPose({19.5, 6, 0});
  far.setPath(straight({19.5, 6}, {20, 6}));
  fleet.tick();
  CHECK(fleet.missionOf("agv-1") == second.id);  // agv-2 is not there yet
  // agv-2 arrives and stands idle there: the second mission is its now, and agv-1 stops.
  far.arrive();
  fleet.tick();
  CHECK(stateOf(site, first.id) == "completed");
  CHECK(fleet.missionOf("agv-2") == second.id);
  CHECK_FALSE(fleet.missionOf("agv-1"));
  CHECK(near.halts == 1);
  REQUIRE(far.goals.size() == 2);
  CHECK(far.goals.back().x == 20.0);
  const auto m = site.store->get(second.id);
  CHECK(m->vehicle_id == std::optional<std::string>("agv-2"));
  CHECK(m->state == "active");
  CHECK(site.store->events(second.id).back().reason == "agv-2 stands idle at step 1's place: handed over from agv-1");
  CHECK(fleet.trafficCounters().handovers == 1);
  far.arrive();
  fleet.tick();
  CHECK(stateOf(site, second.id) == "completed");
  // One that names its vehicle stays with it.
  const auto named = fleet.submit(mission({{20, 6, 0, {}}}, 0, std::nullopt, std::string("agv-1"))).first;
  fleet.tick();
  fleet.tick();
  CHECK(fleet.missionOf("agv-1") == named.id);
  CHECK_FALSE(fleet.missionOf("agv-2"));
  CHECK(near.halts == 1);
}

TEST_CASE("fleet: a mission whose vehicle stays offline is queued again after a while and driven by another") {
  Site site;
  FakeVehicle v1("agv-1", {3, 3, 0}), v2("agv-2", {20, 3, 0});
  server::FleetTrafficConfig tc;
  tc.enabled = false;
  tc.reassign_offline_after_s = 5.0;
  FleetManager fleet(*site.store, site.map, {&v1, &v2}, site.now(), tc);
  const auto a = fleet.submit(mission({{6, 3, 0, {}}, {10, 3, 0, {}}})).first;
  fleet.tick();
  REQUIRE(fleet.missionOf("agv-1") == a.id);
  v1.arrive();
  fleet.tick();  // step 2 now
  v1.setState("offline");
  fleet.tick();
  CHECK(stateOf(site, a.id) == "paused");
  v1.setState("offline");  // (the fake's halt made it idle)
  site.clock += 4000;
  fleet.tick();
  CHECK(stateOf(site, a.id) == "paused");  // not yet
  CHECK(fleet.missionOf("agv-1") == a.id);
  site.clock += 2000;
  fleet.tick();
  CHECK_FALSE(fleet.missionOf("agv-1"));
  REQUIRE(fleet.missionOf("agv-2") == a.id);
  CHECK(stateOf(site, a.id) == "active");
  REQUIRE_FALSE(v2.goals.empty());
  CHECK(v2.goals.back().x == 10.0);  // at the step it had reached
  bool requeued = false;
  for (const auto& e : site.store->events(a.id)) requeued = requeued || e.reason == "vehicle agv-1 offline for 5 s: queued again at step 2";
  CHECK(requeued);
  // Back online, agv-1 has nothing to do.
  v1.setState("idle");
  fleet.tick();
  CHECK_FALSE(fleet.missionOf("agv-1"));
}

TEST_CASE("fleet: traffic: an idle vehicle parks at the nearest free spot after its dwell, and serves from there") {
  Site site;
  FakeVehicle v("agv-1", {5, 5, 0});
  server::FleetTrafficConfig tc;
  tc.parking = {{20, 10, 0}, {8, 10, 0}};
  tc.park_after_s = 1.0;
  FleetManager fleet(*site.store, site.map, {&v}, site.now(), tc);
  fleet.tick();
  CHECK(v.goals.empty());  // not idle long enough yet
  site.clock += 1500;
  fleet.tick();
  REQUIRE(v.goals.size() == 1);
  CHECK(v.goals[0].x == 8.0);
  CHECK(fleet.traffic("agv-1").state == server::TrafficState::Parking);
  CHECK(fleet.trafficCounters().parkings == 1);
  // On its way there it may take a mission.
  const auto m = fleet.submit(mission({{3, 3, 0, {}}})).first;
  fleet.tick();
  CHECK(fleet.missionOf("agv-1") == m.id);
  REQUIRE(v.goals.size() == 2);
  CHECK(v.goals[1].x == 3.0);
}

TEST_CASE("fleet: assignment counts the expected waiting: the nearer vehicle whose way runs head-on into a busy one's is passed over") {
  // Both rankings: by cost from a search that stops at the best (the default), and by metres
  // from a field of the whole map.
  const bool by_cost = GENERATE(true, false);
  INFO((by_cost ? "--assign cost" : "--assign length"));
  server::FleetTrafficConfig tc;
  tc.assign_by_cost = by_cost;
  // Two lanes, 3 m wide, a wall between them from x = 0 to 24 m (open beyond): the upper lane at
  // y = 6, the lower at y = 2.
  planner::OccupancyGrid g(100, 40, 0.3);
  for (double x = 0.0; x <= 24.0; x += 0.1) {
    for (double y = 3.6; y <= 4.2; y += 0.1) {
      if (const auto c = g.worldToCell({x, y})) g.setCost(*c, planner::kLethalCost);
    }
  }
  Site site;
  server::SiteMap lanes(g, {1.0, true});
  // agv-3 is busy, driving west along the upper lane to x = 4; agv-1 stands at its west end,
  // agv-2 in the lower lane. The station is at x = 20 in the upper lane: agv-1's 18.5 m run
  // head-on into agv-3 for 16 m of them; agv-2's way round the wall is longer (about 24 m) but
  // follows agv-3's direction.
  FakeVehicle near("agv-1", {1.5, 6, 0}), round("agv-2", {8, 2, 0}), busy("agv-3", {23, 6, 3.14159});
  FleetManager fleet(*site.store, lanes, {&near, &round, &busy}, site.now(), tc);
  const auto first = fleet.submit(mission({{4, 6, 3.14159, {}}}, 0, std::nullopt, std::string("agv-3"))).first;
  fleet.tick();
  REQUIRE(fleet.missionOf("agv-3") == first.id);
  busy.setPath(straight({23, 6}, {4, 6}));
  const auto m = fleet.submit(mission({{20, 6, 0, {}}})).first;
  fleet.tick();
  CHECK(fleet.missionOf("agv-2") == m.id);
  CHECK_FALSE(fleet.missionOf("agv-1"));
  const auto events = site.store->events(m.id);
  REQUIRE(events.size() >= 2);
  CHECK(events[1].reason.find("assigned to agv-2 (planned path") == 0);

  // Without the busy vehicle's way (it has arrived), the nearer vehicle serves.
  Site quiet;
  FakeVehicle near2("agv-1", {1.5, 6, 0}), round2("agv-2", {8, 2, 0});
  FleetManager fleet2(*quiet.store, lanes, {&near2, &round2}, quiet.now(), tc);
  const auto m2 = fleet2.submit(mission({{20, 6, 0, {}}})).first;
  fleet2.tick();
  CHECK(fleet2.missionOf("agv-1") == m2.id);
  const auto events2 = quiet.store->events(m2.id);
  REQUIRE(events2.size() >= 2);
  CHECK(events2[1].reason.find("assigned to agv-1 (planned path 18.") == 0);
}
