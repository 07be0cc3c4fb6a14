#pragma once

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "agv/db/mission_store.hpp"
#include "agv/devices/io/worker.hpp"
#include "agv/planner/occupancy_grid.hpp"
#include "agv/server/fleet.hpp"

namespace agv::server {

/// One frame for a client: JSON text, or a binary grid frame (see docs/api.md).
struct StreamFrame {
  bool binary = false;
  std::string data;
  std::string topic;
  bool supersedable = false;  ///< a newer frame of the topic replaces it (vehicles, scans)
};

/// One WebSocket client's side of the hub: its topics and a bounded queue. When the queue is full
/// the superseded frames go first; a client still behind is closed (it never slows the others).
class StreamSubscriber {
 public:
  explicit StreamSubscriber(std::size_t capacity) : capacity_(capacity) {}
  /// Adds a frame (numbering it); false when the client is too far behind and must be closed.
  bool push(StreamFrame frame, std::uint64_t& dropped);
  /// The frames waiting, after waiting up to `wait` for one.
  std::vector<StreamFrame> take(std::chrono::milliseconds wait);
  /// The oldest frame waiting, if any (the WebSocket session takes one per write, so that the
  /// queue's dropping policy still applies to everything not yet on the wire).
  std::optional<StreamFrame> pop();
  /// Called (outside the queue's lock, from the pushing thread) after every push and on close:
  /// the WebSocket session posts a flush to its strand. Set before the first push.
  void onReady(std::function<void()> ready);
  bool wants(const std::string& topic) const;
  void setTopics(std::set<std::string> topics);
  void close();
  bool closed() const;

 private:
  std::size_t capacity_;
  mutable std::mutex mutex_;
  std::condition_variable cv_;
  std::deque<StreamFrame> queue_;
  std::set<std::string> topics_;
  std::uint64_t seq_ = 0;
  bool closed_ = false;
  std::function<void()> ready_;
};

/// The stream of /api/v1/stream: snapshots on subscription, then vehicles (poses and states, up
/// to 10 Hz), paths when they change, scans (5 Hz), grid changes as dirty rectangles in binary
/// frames, mission events as they happen, alarms. Thread-safe.
class StreamHub {
 public:
  static constexpr const char* kTopics[] = {"vehicles", "paths", "grid", "scans", "missions", "events"};

  StreamHub(FleetManager& fleet, db::MissionStore& missions, std::int64_t map_id, std::size_t queue_capacity = 512);
  ~StreamHub();
  void start();
  void stop();

  std::shared_ptr<StreamSubscriber> subscribe();
  void unsubscribe(const std::shared_ptr<StreamSubscriber>& s);
  /// A client's message: {"subscribe": [topics]} (answered with a snapshot of each) or
  /// {"snapshot": [topics]}. Returns what was wrong with it (for the client), or nullopt.
  std::optional<std::string> onClientMessage(StreamSubscriber& s, const std::string& text);
  int clients() const;
  /// The vehicles as the last tick serialized them (a JSON array), shared with GET
  /// /api/v1/vehicles; null before the first tick.
  std::shared_ptr<const std::string> vehiclesItems() const;
  /// The answer to a client message that was wrong: {"error": "..."} (docs/api.md).
  static std::string errorMessage(const std::string& error);
  std::uint64_t droppedFrames() const { return dropped_; }
  /// Called by the fleet for each mission event.
  void missionEvent(const db::MissionEvent& e, const db::Mission& m);
  /// The site map now is map `map_id` (an activated map, already in the fleet's site map):
  /// every client of the grid gets a fresh snapshot of it.
  void mapChanged(std::int64_t map_id);

 private:
  void tick(std::uint64_t n);
  void publish(const StreamFrame& f);
  void sendSnapshot(StreamSubscriber& s, const std::string& topic);
  std::string gridFrame(int x0, int y0, int w, int h, bool snapshot) const;

  FleetManager& fleet_;
  db::MissionStore& missions_;
  std::int64_t map_id_;
  std::size_t capacity_;
  mutable std::mutex mutex_;  // subscribers_, grid_, last_*
  std::vector<std::shared_ptr<StreamSubscriber>> subscribers_;
  planner::OccupancyGrid grid_;  ///< the site map's grid as the clients have it
  std::vector<std::string> last_paths_, last_states_;
  std::shared_ptr<const std::string> vehicles_items_;
  std::atomic<std::uint64_t> dropped_{0};
  std::uint64_t ticks_ = 0;  ///< the worker's
  devices::io::Worker worker_;
};

}  // namespace agv::server
