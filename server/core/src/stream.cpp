#include "agv/server/stream.hpp"
#include "agv/server/json_codec.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <ctime>
#include <iomanip>
#include <nlohmann/json.hpp>
#include <fstream>
#include <sstream>

#include "agv/planner/map_io.hpp"

// --- the stream -----------------------------------------------------------------------------------

namespace agv::server {

bool StreamSubscriber::push(StreamFrame f, std::uint64_t& dropped) {
  std::function<void()> ready;
  bool accepted = true;
  {
    std::lock_guard lock(mutex_);
    if (closed_) return false;
    // Number the frame: text frames start with {"seq":N, binary ones carry it at bytes 4..7.
    ++seq_;
    if (f.binary) {
      for (int i = 0; i < 4; ++i) f.data[static_cast<std::size_t>(4 + i)] = static_cast<char>((seq_ >> (8 * i)) & 0xFF);
    } else {
      f.data = "{\"seq\":" + std::to_string(seq_) + "," + f.data.substr(1);
    }
    if (queue_.size() >= capacity_) {
      // Superseded frames first: an older frame of a topic whose newer frame is queued.
      for (auto it = queue_.begin(); it != queue_.end() && queue_.size() >= capacity_;) {
        if (it->supersedable) {
          it = queue_.erase(it);
          ++dropped;
        } else {
          ++it;
        }
      }
      if (queue_.size() >= capacity_) closed_ = true;  // still behind: closed, it reconnects and gets snapshots
    }
    if (closed_) {
      accepted = false;
    } else {
      queue_.push_back(std::move(f));
    }
    ready = ready_;
  }
  cv_.notify_all();
  if (ready) ready();
  return accepted;
}

std::vector<StreamFrame> StreamSubscriber::take(std::chrono::milliseconds wait) {
  std::unique_lock lock(mutex_);
  cv_.wait_for(lock, wait, [&] { return !queue_.empty() || closed_; });
  std::vector<StreamFrame> out(std::make_move_iterator(queue_.begin()), std::make_move_iterator(queue_.end()));
  queue_.clear();
  return out;
}

std::optional<StreamFrame> StreamSubscriber::pop() {
  std::lock_guard lock(mutex_);
  if (queue_.empty()) return std::nullopt;
  StreamFrame f = std::move(queue_.front());
  queue_.pop_front();
  return f;
}

void StreamSubscriber::onReady(std::function<void()> ready) {
  std::lock_guard lock(mutex_);
  ready_ = std::move(ready);
}

bool StreamSubscriber::wants(const std::string& topic) const {
  std::lock_guard lock(mutex_);
  return topics_.count(topic) > 0;
}

void StreamSubscriber::setTopics(std::set<std::string> topics) {
  std::lock_guard lock(mutex_);
  topics_ = std::move(topics);
}

void StreamSubscriber::close() {
  std::function<void()> ready;
  {
    std::lock_guard lock(mutex_);
    if (closed_) return;
    closed_ = true;
    ready = ready_;
  }
  cv_.notify_all();
  if (ready) ready();
}

bool StreamSubscriber::closed() const {
  std::lock_guard lock(mutex_);
  return closed_;
}

StreamHub::StreamHub(FleetManager& fleet, db::MissionStore& missions, std::int64_t map_id, std::size_t capacity)
    : fleet_(fleet), missions_(missions), map_id_(map_id), capacity_(capacity) {
  grid_ = fleet_.siteMap().grid();
  last_paths_.resize(fleet_.vehicles().size());
  last_states_.resize(fleet_.vehicles().size());
}

StreamHub::~StreamHub() { stop(); }

void StreamHub::start() {
  // A fixed rate (10 Hz), whatever a tick costs: with a thousand clients a tick takes
  // milliseconds, and sleeping 100 ms after it would give them 9 Hz. A tick that throws is
  // logged and counted by the worker, and the next one runs.
  worker_ = devices::io::Worker::periodic("stream hub", std::chrono::milliseconds(100), [this] { tick(ticks_++); });
}

void StreamHub::stop() {
  worker_.stop();
  std::lock_guard lock(mutex_);
  for (auto& s : subscribers_) s->close();
}

std::shared_ptr<StreamSubscriber> StreamHub::subscribe() {
  auto s = std::make_shared<StreamSubscriber>(capacity_);
  std::lock_guard lock(mutex_);
  subscribers_.push_back(s);
  return s;
}

void StreamHub::unsubscribe(const std::shared_ptr<StreamSubscriber>& s) {
  s->close();
  std::lock_guard lock(mutex_);
  subscribers_.erase(std::remove(subscribers_.begin(), subscribers_.end(), s), subscribers_.end());
}

std::shared_ptr<const std::string> StreamHub::vehiclesItems() const {
  std::lock_guard lock(mutex_);
  return vehicles_items_;
}

std::string StreamHub::errorMessage(const std::string& error) {
  return json{{"error", error}}.dump(-1, ' ', false, json::error_handler_t::replace);
}

int StreamHub::clients() const {
  std::lock_guard lock(mutex_);
  return static_cast<int>(subscribers_.size());
}

void StreamHub::publish(const StreamFrame& f) {
  std::vector<std::shared_ptr<StreamSubscriber>> subs;
  {
    std::lock_guard lock(mutex_);
    subs = subscribers_;
  }
  for (auto& s : subs) {
    if (!s->wants(f.topic)) continue;
    std::uint64_t dropped = 0;
    s->push(f, dropped);
    dropped_ += dropped;
  }
}

std::string StreamHub::gridFrame(int x0, int y0, int w, int h, bool snapshot) const {
  // "AGVG", seq u32, map id u32, x0 y0 w h u16, kind u8 (0 snapshot, 1 update), 3 spare, costs.
  std::string f(24 + static_cast<std::size_t>(w) * static_cast<std::size_t>(h), '\0');
  f[0] = 'A', f[1] = 'G', f[2] = 'V', f[3] = 'G';
  const auto put = [&f](std::size_t at, std::uint32_t v, int bytes) {
    for (int i = 0; i < bytes; ++i) f[at + static_cast<std::size_t>(i)] = static_cast<char>((v >> (8 * i)) & 0xFF);
  };
  put(8, static_cast<std::uint32_t>(map_id_), 4);
  put(12, static_cast<std::uint32_t>(x0), 2);
  put(14, static_cast<std::uint32_t>(y0), 2);
  put(16, static_cast<std::uint32_t>(w), 2);
  put(18, static_cast<std::uint32_t>(h), 2);
  f[20] = snapshot ? 0 : 1;
  std::size_t k = 24;
  for (int y = y0; y < y0 + h; ++y) {
    for (int x = x0; x < x0 + w; ++x) f[k++] = static_cast<char>(grid_.cost({x, y}));
  }
  return f;
}

namespace {

json vehiclesJson(FleetManager& fleet) {
  json items = json::array();
  for (auto* v : fleet.vehicles()) items.push_back(vehicleJson(fleet, *v, false));
  return items;
}

std::string textFrame(const std::string& topic, const std::string& type, const json& data) {
  json j = {{"seq", 0}, {"topic", topic}, {"type", type}, {"data", data}};
  std::string s = j.dump();
  // push() numbers the frame: drop the placeholder "seq":0, so that it can put its own first.
  constexpr std::string_view placeholder = "{\"seq\":0,";
  s.erase(1, placeholder.size() - 1);
  return s;
}

/// The vehicles frame around an already serialized array (as textFrame would write it).
std::string vehiclesFrame(const char* type, const std::string& items) {
  return std::string("{\"topic\":\"vehicles\",\"type\":\"") + type + "\",\"data\":" + items + "}";
}

}  // namespace

void StreamHub::sendSnapshot(StreamSubscriber& s, const std::string& topic) {
  std::uint64_t dropped = 0;
  if (topic == "vehicles") {
    // The tick's bytes when there are some (a thousand clients subscribing cost no serializing).
    const auto items = vehiclesItems();
    s.push({false, items ? vehiclesFrame("snapshot", *items) : textFrame("vehicles", "snapshot", vehiclesJson(fleet_)), "vehicles", false},
           dropped);
  } else if (topic == "paths") {
    json paths = json::array();
    for (auto* v : fleet_.vehicles()) {
      json pts = json::array();
      for (const auto& p : v->snapshot().path) pts.push_back({p.x, p.y});
      paths.push_back({{"vehicleId", v->id()}, {"path", pts}});
    }
    s.push({false, textFrame("paths", "snapshot", paths), "paths", false}, dropped);
  } else if (topic == "grid") {
    std::string f;
    json meta;
    {
      std::lock_guard lock(mutex_);
      f = gridFrame(0, 0, grid_.width(), grid_.height(), true);
      meta = {{"mapId", map_id_}, {"width", grid_.width()}, {"height", grid_.height()}, {"resolution", grid_.resolution()},
              {"origin", {grid_.origin().x, grid_.origin().y}}};
    }
    s.push({false, textFrame("grid", "snapshot", meta), "grid", false}, dropped);
    s.push({true, f, "grid", false}, dropped);
  } else if (topic == "scans") {
    json scans = json::array();
    for (auto* v : fleet_.vehicles()) {
      json pts = json::array();
      for (const auto& p : v->snapshot().scan) pts.push_back({std::round(p.x * 100) / 100, std::round(p.y * 100) / 100});
      scans.push_back({{"vehicleId", v->id()}, {"points", pts}});
    }
    s.push({false, textFrame("scans", "snapshot", scans), "scans", true}, dropped);
  } else if (topic == "missions") {
    const std::vector<db::Mission> list = missions_.list({std::nullopt, std::nullopt, 50, std::nullopt});
    json items = json::array();
    for (const auto& m : list) items.push_back(missionJson(m, nullptr));
    s.push({false, textFrame("missions", "snapshot", items), "missions", false}, dropped);
  } else if (topic == "events") {
    s.push({false, textFrame("events", "snapshot", json::array()), "events", false}, dropped);
  }
  dropped_ += dropped;
}

std::optional<std::string> StreamHub::onClientMessage(StreamSubscriber& s, const std::string& text) {
  const json j = json::parse(text, nullptr, false);
  if (!j.is_object()) return "expected a JSON object: {\"subscribe\": [topics]} or {\"snapshot\": [topics]}";
  const auto topicsOf = [&](const json& a, std::set<std::string>& out) -> std::optional<std::string> {
    if (!a.is_array()) return "topics must be an array";
    for (const auto& t : a) {
      const std::string name = t.is_string() ? t.get<std::string>() : t.dump();
      if (std::find(std::begin(kTopics), std::end(kTopics), name) == std::end(kTopics)) {
        return "unknown topic '" + name + "' (vehicles, paths, grid, scans, missions, events)";
      }
      out.insert(name);
    }
    return std::nullopt;
  };
  std::set<std::string> topics;
  if (j.contains("subscribe")) {
    if (auto e = topicsOf(j["subscribe"], topics)) return e;
    s.setTopics(topics);
  } else if (j.contains("snapshot")) {
    if (auto e = topicsOf(j["snapshot"], topics)) return e;
  } else {
    return "expected {\"subscribe\": [topics]} or {\"snapshot\": [topics]}";
  }
  for (const auto& t : topics) {
    if (s.wants(t)) sendSnapshot(s, t);
  }
  return std::nullopt;
}

void StreamHub::missionEvent(const db::MissionEvent& e, const db::Mission& m) {
  publish({false, textFrame("missions", "event", {{"mission", missionJson(m, nullptr)}, {"event", {{"time", iso(e.time_ms)}, {"state", e.state}, {"reason", e.reason}}}}),
           "missions", false});
  if (e.state == "failed") {
    publish({false, textFrame("events", "alarm", {{"time", iso(e.time_ms)}, {"level", "alarm"}, {"missionId", m.id},
                                                   {"message", "mission " + std::to_string(m.id) + " failed: " + e.reason}}),
             "events", false});
  }
}

void StreamHub::tick(std::uint64_t n) {
  const auto& vehicles = fleet_.vehicles();
  // Poses and states, 10 Hz; each frame has every vehicle, so a dropped one is superseded. The
  // vehicles are serialized once per tick: the same bytes serve the stream and GET /vehicles.
  auto items = std::make_shared<const std::string>(vehiclesJson(fleet_).dump());
  {
    std::lock_guard lock(mutex_);
    vehicles_items_ = items;
  }
  publish({false, vehiclesFrame("update", *items), "vehicles", true});
  json paths = json::array();
  json alarms = json::array();
  for (std::size_t i = 0; i < vehicles.size(); ++i) {
    const auto snap = vehicles[i]->snapshot();
    std::string key;
    for (const auto& p : snap.path) key += std::to_string(std::lround(p.x * 100)) + "," + std::to_string(std::lround(p.y * 100)) + ";";
    if (key != last_paths_[i]) {
      last_paths_[i] = key;
      json pts = json::array();
      for (const auto& p : snap.path) pts.push_back({p.x, p.y});
      paths.push_back({{"vehicleId", snap.id}, {"path", pts}});
    }
    if (snap.state != last_states_[i]) {
      if ((snap.state == "offline" || snap.state == "blocked" || snap.state == "error") && !last_states_[i].empty()) {
        std::string what = snap.state;
        if (!snap.error.empty()) {
          what += ": " + snap.error;
        } else if (!snap.alarms.empty()) {
          what += ": " + snap.alarms.front().message;
        } else if (snap.state == "offline") {
          what += ": device links " + snap.lms151 + "/" + snap.nav200 + "/" + snap.motor + " (lms151/nav200/motor)";
        }
        alarms.push_back({{"time", iso(nowMs())}, {"level", "alarm"}, {"vehicleId", snap.id},
                          {"message", snap.id + ": " + what}});
      }
      last_states_[i] = snap.state;
    }
  }
  if (!paths.empty()) publish({false, textFrame("paths", "update", paths), "paths", false});
  for (const auto& a : alarms) publish({false, textFrame("events", "alarm", a), "events", false});
  if (n % 2 == 0) {
    json scans = json::array();
    for (auto* v : vehicles) {
      json pts = json::array();
      for (const auto& p : v->snapshot().scan) pts.push_back({std::round(p.x * 100) / 100, std::round(p.y * 100) / 100});
      scans.push_back({{"vehicleId", v->id()}, {"points", pts}});
    }
    publish({false, textFrame("scans", "update", scans), "scans", true});
  }
  // Grid: the cells the vehicles' scanners changed, as the bounding rectangles per 32x32 tile.
  std::map<std::pair<int, int>, std::array<int, 4>> tiles;  // tile -> x0, y0, x1, y1
  std::vector<std::string> frames;
  {
    std::lock_guard lock(mutex_);
    // The site map takes what the scanners found (its path costs follow); the stream sends the
    // cells that were news to it.
    for (auto* v : vehicles) {
      for (const auto& c : fleet_.siteMap().apply(v->takeChanges())) {
        if (!grid_.inBounds(c.cell)) continue;
        grid_.setCost(c.cell, c.cost);
        auto [it, fresh] = tiles.try_emplace({c.cell.x / 32, c.cell.y / 32}, std::array<int, 4>{c.cell.x, c.cell.y, c.cell.x, c.cell.y});
        auto& b = it->second;
        b = {std::min(b[0], c.cell.x), std::min(b[1], c.cell.y), std::max(b[2], c.cell.x), std::max(b[3], c.cell.y)};
      }
    }
    for (const auto& [tile, b] : tiles) frames.push_back(gridFrame(b[0], b[1], b[2] - b[0] + 1, b[3] - b[1] + 1, false));
  }
  for (auto& f : frames) publish({true, std::move(f), "grid", false});
}

void StreamHub::mapChanged(std::int64_t map_id) {
  std::string f;
  json meta;
  {
    std::lock_guard lock(mutex_);
    map_id_ = map_id;
    grid_ = fleet_.siteMap().grid();
    f = gridFrame(0, 0, grid_.width(), grid_.height(), true);
    meta = {{"mapId", map_id_}, {"width", grid_.width()}, {"height", grid_.height()}, {"resolution", grid_.resolution()},
            {"origin", {grid_.origin().x, grid_.origin().y}}};
  }
  publish({false, textFrame("grid", "snapshot", meta), "grid", false});
  publish({true, std::move(f), "grid", false});
}

}  // namespace agv::server
