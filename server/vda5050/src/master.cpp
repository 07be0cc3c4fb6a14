#include "agv/vda5050/master.hpp"

#include <algorithm>
#include <cmath>

#include "agv/planner/planner.hpp"

namespace agv::vda5050 {

namespace {

using Clock = std::chrono::steady_clock;

double seconds(Clock::duration d) { return std::chrono::duration<double>(d).count(); }

/// Arc length at each point of `path`.
std::vector<double> arcLengths(const std::vector<planner::Point2>& path) {
  std::vector<double> along(path.size(), 0.0);
  for (std::size_t i = 1; i < path.size(); ++i) along[i] = along[i - 1] + std::hypot(path[i].x - path[i - 1].x, path[i].y - path[i - 1].y);
  return along;
}

/// Where `p` projects onto `path`, as arc length.
double projectAlong(const std::vector<planner::Point2>& path, const std::vector<double>& along, planner::Point2 p) {
  double best = 0.0, best_d = INFINITY;
  for (std::size_t i = 1; i < path.size(); ++i) {
    const auto& a = path[i - 1];
    const auto& b = path[i];
    const double dx = b.x - a.x, dy = b.y - a.y, len2 = dx * dx + dy * dy;
    const double u = len2 > 1e-12 ? std::clamp(((p.x - a.x) * dx + (p.y - a.y) * dy) / len2, 0.0, 1.0) : 0.0;
    const double d = std::hypot(a.x + u * dx - p.x, a.y + u * dy - p.y);
    if (d < best_d) {
      best_d = d;
      best = along[i - 1] + u * (along[i] - along[i - 1]);
    }
  }
  return best;
}

bool refersTo(const Error& e, const std::string& order_id) {
  return std::any_of(e.references.begin(), e.references.end(), [&](const Reference& r) { return r.key == "orderId" && r.value == order_id; });
}

}  // namespace

// --- Vda5050Vehicle --------------------------------------------------------------------------------

Vda5050Vehicle::Vda5050Vehicle(MasterControl& master, std::string id, Identity identity, double length_m, double width_m)
    : master_(master), id_(std::move(id)), identity_(std::move(identity)), length_m_(length_m), width_m_(width_m) {}

std::uint64_t Vda5050Vehicle::goTo(const planner::Pose2& pose) {
  std::uint64_t seq = 0;
  {
    std::lock_guard lock(mutex_);
    seq = ++goal_seq_;
  }
  plan(seq, pose);
  return seq;
}

void Vda5050Vehicle::plan(std::uint64_t seq, const planner::Pose2& pose) {
  planner::Pose2 from = pose;
  {
    std::lock_guard lock(mutex_);
    if (state_ && state_->agv_position) from = {state_->agv_position->x, state_->agv_position->y, state_->agv_position->theta};
  }
  // The way, planned on the site's map and what vehicles found unreachable (straight when it
  // finds none: the vehicle may know better).
  std::vector<planner::Point2> path = master_.plan(from, pose);
  if (path.size() < 2) path = {{from.x, from.y}, {pose.x, pose.y}};
  path.front() = {from.x, from.y};
  path.back() = {pose.x, pose.y};
  const std::vector<double> along = arcLengths(path);
  std::lock_guard lock(mutex_);
  if (seq != goal_seq_) return;  // another goal meanwhile
  Goal g;
  g.seq = seq;
  g.pose = pose;
  g.order_id = id_ + "-" + master_.session() + "-" + std::to_string(g.seq) + "-" + std::to_string(++orders_);
  g.path = path;
  // Nodes: where it stands, then every node_spacing_m along the way, then the goal.
  const double spacing = master_.options().node_spacing_m, total = along.back();
  std::vector<double> at{0.0};
  for (double s = spacing; s < total - 0.5 * spacing; s += spacing) at.push_back(s);
  if (total > 1e-6) at.push_back(total);
  std::size_t seg = 1;
  for (std::size_t k = 0; k < at.size(); ++k) {
    while (seg + 1 < path.size() && along[seg] < at[k]) ++seg;
    const double len = along[seg] - along[seg - 1];
    const double u = len > 1e-9 ? std::clamp((at[k] - along[seg - 1]) / len, 0.0, 1.0) : 1.0;
    Node n;
    n.id = g.order_id + "-n" + std::to_string(k);
    n.sequence_id = static_cast<std::uint32_t>(2 * k);
    NodePosition p;
    p.x = path[seg - 1].x + u * (path[seg].x - path[seg - 1].x);
    p.y = path[seg - 1].y + u * (path[seg].y - path[seg - 1].y);
    p.map_id = master_.options().map_id;
    if (k == 0) p.allowed_deviation_xy = 1.0;  // where it stands, as its positioning has it
    if (k + 1 == at.size() && k > 0) {
      p.theta = std::remainder(pose.theta, 2 * M_PI);
      p.x = pose.x;
      p.y = pose.y;
    }
    n.position = p;
    g.nodes.push_back(n);
    g.along.push_back(at[k]);
  }
  // A goal while another order runs: that one is cancelled first.
  cancelRunningLocked();
  goal_ = std::move(g);
  // What traffic control last said was for no goal or the old way (nothing to hold an idle
  // vehicle to): the new way is released node by node once its next round has claimed it, not
  // all at once before.
  traffic_known_ = false;
  stop_at_.reset();
  result_ = {seq, false, false, ""};
}

void Vda5050Vehicle::halt() {
  std::lock_guard lock(mutex_);
  if (goal_) result_ = {goal_->seq, false, false, ""};
  cancelRunningLocked();
  goal_.reset();
}

void Vda5050Vehicle::cancelRunningLocked() {
  // The order its state shows running, or the one we sent that its state may not show yet (an
  // order and the next goal can follow each other faster than its state comes back: a new order
  // while one is active is refused, section 6.6.4).
  const bool shown = state_ && (!state_->node_states.empty() || !state_->edge_states.empty());
  const bool sent = goal_ && goal_->sent;
  if (!shown && !sent) return;
  cancel_due_ = true;
  cancel_order_ = sent ? goal_->order_id : state_->order_id;
}

void Vda5050Vehicle::setPaused(bool paused) {
  std::lock_guard lock(mutex_);
  if (paused_ == paused) return;
  paused_ = paused;
  pause_due_ = true;
}

bool Vda5050Vehicle::paused() const {
  std::lock_guard lock(mutex_);
  return paused_;
}

std::optional<std::string> Vda5050Vehicle::resetError() { return std::nullopt; }

server::GoalResult Vda5050Vehicle::goalResult() const {
  std::lock_guard lock(mutex_);
  return result_;
}

bool Vda5050Vehicle::online() const {
  std::lock_guard lock(mutex_);
  return connection_ != "CONNECTIONBROKEN" && connection_ != "OFFLINE" && state_.has_value() &&
         seconds(Clock::now() - last_seen_) < master_.options().offline_after_s;
}

server::VehicleSnapshot Vda5050Vehicle::snapshot() const {
  const bool up = online();
  std::lock_guard lock(mutex_);
  server::VehicleSnapshot s;
  s.id = id_;
  s.length_m = length_m_;
  s.width_m = width_m_;
  const std::string link = up ? "up" : "down";
  s.lms151 = s.nav200 = s.motor = link;
  if (!state_) return s;
  const State& st = *state_;
  if (st.agv_position) {
    s.pose = {st.agv_position->x, st.agv_position->y, st.agv_position->theta};
    s.localized = st.agv_position->initialized;
    s.position_sigma_m = st.agv_position->deviation_range_m;
  }
  s.speed_m_s = std::hypot(st.vx, st.vy);
  const auto fatal = std::find_if(st.errors.begin(), st.errors.end(), [](const Error& e) { return e.level == "FATAL"; });
  if (!up) {
    s.state = "offline";
  } else if (fatal != st.errors.end()) {
    s.state = "error";
    s.error = fatal->type + ": " + fatal->description;
  } else if (st.paused) {
    s.state = "paused";
  } else if (st.driving || (goal_ && !st.node_states.empty())) {
    s.state = "moving";
  } else {
    s.state = "idle";
  }
  for (const auto& e : st.errors) {
    if (e.level == "WARNING") s.alarms.push_back({e.type, "vda5050", e.description, 0.0});
  }
  // The way ahead, as planned: what traffic control claims along and the UI draws.
  if (goal_ && goal_->sent) {
    const auto along = arcLengths(goal_->path);
    const double here = projectAlong(goal_->path, along, {s.pose.x, s.pose.y});
    s.path.push_back({s.pose.x, s.pose.y});
    for (std::size_t i = 0; i < goal_->path.size(); ++i) {
      if (along[i] > here) s.path.push_back(goal_->path[i]);
    }
  }
  s.held_by_traffic = goal_ && goal_->released < goal_->nodes.size() && !st.driving;
  return s;
}

void Vda5050Vehicle::setListener(std::function<void()> listener) {
  std::lock_guard lock(mutex_);
  listener_ = std::move(listener);
}

void Vda5050Vehicle::setTraffic(std::optional<planner::Point2> stop_at, std::vector<planner::IgnoredBox>, std::vector<planner::Cell>) {
  std::lock_guard lock(mutex_);
  stop_at_ = stop_at;
  traffic_known_ = true;
}

void Vda5050Vehicle::notify() {
  std::function<void()> l;
  {
    std::lock_guard lock(mutex_);
    l = listener_;
  }
  if (l) l();
}

void Vda5050Vehicle::finishLocked(bool arrived, std::string reason) {
  result_ = {goal_->seq, arrived, !arrived, std::move(reason)};
  goal_.reset();
}

void Vda5050Vehicle::onState(const State& s) {
  bool changed = false;
  {
    std::lock_guard lock(mutex_);
    const bool was_driving = state_ && state_->driving;
    state_ = s;
    last_seen_ = Clock::now();
    connection_ = "ONLINE";
    changed = was_driving != s.driving;
    if (cancel_pending_) {
      // Done when its action state says so (FAILED too: noOrderToCancel, it had none), or when the
      // cancelled order shows no nodes and edges left; a state that still shows an older order
      // says nothing yet.
      const bool acted = std::any_of(s.action_states.begin(), s.action_states.end(), [&](const ActionState& a) {
        return a.id == *cancel_pending_ && (a.status == "FINISHED" || a.status == "FAILED");
      });
      const bool emptied = s.node_states.empty() && s.edge_states.empty() && s.order_id == cancel_order_;
      if (acted || emptied) cancel_pending_.reset();
    }
    if (goal_ && goal_->sent && s.order_id == goal_->order_id) {
      goal_->seen = true;
      // A node it could not reach: an obstacle the site map does not know. The master learns it
      // and plans the rest of the way again (a new order, the goal's number kept).
      for (const auto& e : s.errors) {
        if (e.type != "nodeSkipped") continue;
        for (const auto& r : e.references) {
          if (r.key != "nodeId" || !skipped_.insert(r.value).second) continue;
          for (std::size_t k = 0; k < goal_->nodes.size(); ++k) {
            const NodePosition& p = *goal_->nodes[k].position;
            if (goal_->nodes[k].id != r.value) continue;
            const planner::Point2 here = s.agv_position ? planner::Point2{s.agv_position->x, s.agv_position->y}
                                                        : planner::Point2{1e9, 1e9};  // (where, it did not say)
            const planner::Point2 from = k > 0 ? planner::Point2{goal_->nodes[k - 1].position->x, goal_->nodes[k - 1].position->y}
                                               : here;
            master_.learnObstacle({p.x, p.y}, from, here);
            replan_due_ = true;
          }
        }
      }
      const auto err = std::find_if(s.errors.begin(), s.errors.end(), [&](const Error& e) { return refersTo(e, goal_->order_id); });
      if (err != s.errors.end()) {
        finishLocked(false, "vehicle " + identity_.serial_number + ": " + err->type + ": " + err->description);
        master_.count(&MasterCounters::rejections);
        changed = true;
      } else if (s.node_states.empty() && s.last_node_id == goal_->nodes.back().id) {
        finishLocked(true, "");
        changed = true;
      }
    } else if (goal_ && goal_->sent && !goal_->seen) {
      // Refused before it was taken: the error names our order.
      const auto err = std::find_if(s.errors.begin(), s.errors.end(), [&](const Error& e) { return refersTo(e, goal_->order_id); });
      if (err != s.errors.end()) {
        finishLocked(false, "vehicle " + identity_.serial_number + " refused the order: " + err->type + ": " + err->description);
        master_.count(&MasterCounters::rejections);
        changed = true;
      }
    }
  }
  if (changed) notify();
}

void Vda5050Vehicle::onVisualization(const State& s) {
  std::lock_guard lock(mutex_);
  last_seen_ = Clock::now();
  heard_ = true;
  // It talks, so it is there, whatever the last connection message said (a will the broker sent
  // as it went down, and the vehicle not saying ONLINE again on reconnecting: section 6.5 calls
  // connection no health check).
  connection_ = "ONLINE";
  if (state_ && s.agv_position) {
    state_->agv_position = s.agv_position;
    state_->vx = s.vx;
    state_->vy = s.vy;
  }
}

void Vda5050Vehicle::onConnection(const std::string& state) {
  {
    std::lock_guard lock(mutex_);
    connection_ = state;
    heard_ = heard_ || state == "ONLINE";
  }
  notify();
}

std::size_t Vda5050Vehicle::releasableLocked() const {
  const Goal& g = *goal_;
  if (!traffic_known_ || !state_ || !state_->agv_position) return 1;
  if (!stop_at_) return g.nodes.size();  // no limit
  const double limit = projectAlong(g.path, arcLengths(g.path), *stop_at_);
  std::size_t n = 1;
  while (n < g.nodes.size() && g.along[n] <= limit + 0.05) ++n;
  return n;
}

Order Vda5050Vehicle::orderLocked(std::size_t first, std::size_t released) const {
  const Goal& g = *goal_;
  Order o;
  o.order_id = g.order_id;
  o.order_update_id = g.update_id;
  for (std::size_t k = first; k < g.nodes.size(); ++k) {
    Node n = g.nodes[k];
    n.released = k < released;
    o.nodes.push_back(n);
    if (k + 1 < g.nodes.size()) {
      Edge e;
      e.id = g.order_id + "-e" + std::to_string(k);
      e.sequence_id = n.sequence_id + 1;
      e.released = k + 1 < released;
      e.start_node_id = n.id;
      e.end_node_id = g.nodes[k + 1].id;
      o.edges.push_back(e);
    }
  }
  return o;
}

void Vda5050Vehicle::tick() {
  std::optional<std::pair<std::uint64_t, planner::Pose2>> replan;
  {
    std::lock_guard lock(mutex_);
    if (replan_due_ && goal_ && !cancel_pending_) {
      replan_due_ = false;
      replan = std::pair{goal_->seq, goal_->pose};
    }
  }
  if (replan) plan(replan->first, replan->second);
  std::optional<Order> order;
  bool update = false;
  std::optional<std::string> instant;
  std::size_t released_before = 0;
  {
    std::lock_guard lock(mutex_);
    if (!state_ && heard_ && seconds(Clock::now() - state_requested_) > 2.0) {
      // There, but its last state went out before we listened (states come on events and every
      // 30 s): ask for one.
      state_requested_ = Clock::now();
      instant = "stateRequest";
    } else if (pause_due_) {
      pause_due_ = false;
      instant = paused_ ? "startPause" : "stopPause";
    } else if (cancel_due_ || (cancel_pending_ && seconds(Clock::now() - cancel_sent_at_) > master_.options().resend_after_s)) {
      // A cancel, or one the state has not shown done by now: sent (again, under a new id).
      cancel_due_ = false;
      cancel_pending_ = id_ + "-cancel-" + std::to_string(++cancels_);
      cancel_sent_at_ = Clock::now();
      instant = "cancelOrder";
    } else if (goal_ && !cancel_pending_ && state_) {
      Goal& g = *goal_;
      const std::size_t can = releasableLocked();
      if (!g.sent) {
        g.released = can;
        order = orderLocked(0, g.released);
        g.sent = true;
        g.sent_at = Clock::now();
      } else if (g.seen && can > g.released) {
        // Extend the base: from the last base node on, the next orderUpdateId.
        const std::size_t stitch = g.released - 1;
        released_before = g.released;
        g.released = can;
        ++g.update_id;
        order = orderLocked(stitch, g.released);
        update = true;
        g.sent_at = Clock::now();
      } else if (!g.seen && seconds(Clock::now() - g.sent_at) > master_.options().resend_after_s) {
        order = orderLocked(0, g.released);  // not shown by its state: sent again (it ignores a copy)
        g.sent_at = Clock::now();
      }
    }
  }
  if (instant) {
    const std::string action_id = *instant == "cancelOrder" ? *cancel_pending_ : id_ + "-" + *instant + "-" + std::to_string(++instants_);
    if (!master_.publishInstant(identity_, *instant, action_id)) {
      // No broker now: due again next round (a cancel keeps its pending id and is resent).
      std::lock_guard lock(mutex_);
      if (*instant == "startPause" || *instant == "stopPause") pause_due_ = true;
      if (*instant == "cancelOrder") cancel_due_ = true;
    }
  }
  if (order && !master_.publishOrder(identity_, *order, update)) {
    std::lock_guard lock(mutex_);
    if (goal_ && goal_->order_id == order->order_id) {
      if (update) {
        --goal_->update_id;  // the same update again next round
        goal_->released = released_before;
      } else {
        goal_->sent = false;
      }
    }
  }
}

// --- MasterControl -------------------------------------------------------------------------------

namespace {

/// The wall clock in milliseconds, base 36: a token of this run that a later run does not repeat.
std::string sessionToken() {
  auto ms = static_cast<std::uint64_t>(
      std::chrono::duration_cast<std::chrono::milliseconds>(std::chrono::system_clock::now().time_since_epoch()).count());
  std::string out;
  do {
    out.insert(out.begin(), "0123456789abcdefghijklmnopqrstuvwxyz"[ms % 36]);
    ms /= 36;
  } while (ms > 0);
  return out;
}

}  // namespace

MasterControl::MasterControl(MqttOptions mqtt, MasterOptions options)
    : options_(std::move(options)), session_(sessionToken()), mqtt_(std::move(mqtt)), grid_(options_.grid) {
  mqtt_.onMessage([this](const std::string& t, const std::string& p) { onMessage(t, p); });
  const std::string base = options_.interface_name + "/v2/+/+/";
  mqtt_.subscribe(base + "state", 0);
  mqtt_.subscribe(base + "visualization", 0);
  mqtt_.subscribe(base + "connection", 1);
}

MasterControl::~MasterControl() { stop(); }

Vda5050Vehicle& MasterControl::add(std::string id, Identity identity, double length_m, double width_m) {
  identity.interface_name = options_.interface_name;
  auto v = std::make_unique<Vda5050Vehicle>(*this, std::move(id), std::move(identity), length_m, width_m);
  std::lock_guard lock(mutex_);
  by_topic_[v->identity().manufacturer + "/" + v->identity().serial_number] = v.get();
  vehicles_.push_back(std::move(v));
  return *vehicles_.back();
}

void MasterControl::start() {
  mqtt_.start();
  thread_ = std::jthread([this](const std::stop_token& st) {
    while (!st.stop_requested()) {
      for (auto& v : vehicles_) v->tick();
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
  });
}

void MasterControl::stop() {
  thread_ = {};
  mqtt_.stop();
}

MasterCounters MasterControl::counters() const {
  std::lock_guard lock(mutex_);
  return counters_;
}

void MasterControl::count(std::uint64_t MasterCounters::*field) {
  std::lock_guard lock(mutex_);
  ++(counters_.*field);
}

void MasterControl::onMessage(const std::string& topic, const std::string& payload) {
  // interface/v2/manufacturer/serial/leaf
  std::vector<std::string> levels;
  std::size_t at = 0;
  while (true) {
    const std::size_t slash = topic.find('/', at);
    levels.push_back(topic.substr(at, slash == std::string::npos ? std::string::npos : slash - at));
    if (slash == std::string::npos) break;
    at = slash + 1;
  }
  if (levels.size() != 5) return;
  Vda5050Vehicle* v = nullptr;
  {
    std::lock_guard lock(mutex_);
    const auto it = by_topic_.find(levels[2] + "/" + levels[3]);
    if (it != by_topic_.end()) v = it->second;
  }
  if (!v) return;  // a vehicle of another site
  const std::string& leaf = levels[4];
  if (leaf == "state") {
    auto d = decodeState(payload);
    if (d.error) {
      count(&MasterCounters::invalid_messages);
      return;
    }
    count(&MasterCounters::states);
    v->onState(*d.value);
  } else if (leaf == "visualization") {
    count(&MasterCounters::visualizations);
    v->onVisualization(decodeVisualization(payload));
  } else if (leaf == "connection") {
    auto d = decodeConnection(payload);
    if (d.error) {
      count(&MasterCounters::invalid_messages);
      return;
    }
    v->onConnection(*d.value);
  }
}

bool MasterControl::publishOrder(const Identity& id, Order order, bool update) {
  if (!mqtt_.connected()) return false;
  {
    std::lock_guard lock(mutex_);
    order.header_id = headers_[id.serial_number + "/order"]++;
    ++(update ? counters_.order_updates_sent : counters_.orders_sent);
  }
  return mqtt_.publish(id.topic("order"), encodeOrder(id, order, std::chrono::system_clock::now()), 0, false);
}

bool MasterControl::publishInstant(const Identity& id, const std::string& type, const std::string& action_id) {
  if (!mqtt_.connected()) return false;
  InstantActions ia;
  ia.actions.push_back({action_id, type, "HARD", {}});
  {
    std::lock_guard lock(mutex_);
    ia.header_id = headers_[id.serial_number + "/instantActions"]++;
    ++counters_.instant_actions_sent;
  }
  return mqtt_.publish(id.topic("instantActions"), encodeInstantActions(id, ia, std::chrono::system_clock::now()), 0, false);
}

void MasterControl::learnObstacle(planner::Point2 at, planner::Point2 from, planner::Point2 vehicle) {
  std::lock_guard lock(mutex_);
  // Never where the vehicle that reported it stands (it is there, so that is free: a start walled
  // in would leave the next plan no way out).
  const double own = 0.5;
  const auto block = [&](planner::Cell c) {
    const planner::Point2 m = grid_.cellCenter(c);
    if (std::hypot(m.x - vehicle.x, m.y - vehicle.y) > own) grid_.setCost(c, planner::kLethalCost);
  };
  // A disc of 0.6 m: the node and what blocked it, as the vehicles' inflation sees it. (Rows count
  // down from the map's top: the corners' cells, not their order, bound the loop.)
  const double r = 0.6;
  const auto a = grid_.worldToCellClamped({at.x - r, at.y - r}), b = grid_.worldToCellClamped({at.x + r, at.y + r});
  for (int y = std::min(a.y, b.y); y <= std::max(a.y, b.y); ++y) {
    for (int x = std::min(a.x, b.x); x <= std::max(a.x, b.x); ++x) {
      const planner::Point2 c = grid_.cellCenter({x, y});
      if (std::hypot(c.x - at.x, c.y - at.y) <= r) block({x, y});
    }
  }
  // And the way across it, square to the way there, out to the site's walls on either side (at
  // most 1.5 m): the way is blocked here, as a graph master would take the edge out. A disc alone
  // let the next way pass just beside it, into what the vehicle had found (a pallet across an
  // aisle took a new order per 0.6 m).
  const double dx = at.x - from.x, dy = at.y - from.y, len = std::hypot(dx, dy);
  if (len > 1e-6) {
    const double nx = -dy / len, ny = dx / len, step = grid_.resolution() / 2;
    for (const double side : {1.0, -1.0}) {
      for (double d = 0.0; d <= 1.5; d += step) {
        const auto c = grid_.worldToCell({at.x + side * d * nx, at.y + side * d * ny});
        if (!c || options_.grid.cost(*c) >= planner::kInscribedCost) break;
        block(*c);
      }
    }
  }
  ++counters_.obstacles_learned;
}

std::vector<planner::Point2> MasterControl::plan(const planner::Pose2& from, const planner::Pose2& to) const {
  planner::OccupancyGrid g;
  {
    std::lock_guard lock(mutex_);
    g = grid_;
  }
  if (g.width() <= 0) return {};
  const auto a = g.worldToCell({from.x, from.y}), b = g.worldToCell({to.x, to.y});
  if (!a || !b) return {};
  // The vehicle stands where it is: its cell is free whatever was learned or drawn there.
  if (g.cost(*a) != planner::kUnknownCost) g.setCost(*a, planner::kFreeCost);
  planner::PlannerOptions po;
  po.cost.unknown_is_free = true;
  auto p = planner::makePlanner(planner::Algorithm::AStar, g, po);
  p->setGoal(*b);
  p->setStart(*a);
  const planner::PlanResult r = p->plan();
  if (r.status != planner::PlanStatus::Found) return {};
  return planner::toWorld(g, r.path);
}

}  // namespace agv::vda5050
