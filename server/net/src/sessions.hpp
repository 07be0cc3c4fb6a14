// Private to the network layer (server/src/net): the state every session shares, and how the
// listener, the HTTP session and the WebSocket session reach each other. The only header with
// Beast in it; included by listener.cpp, http_session.cpp and ws_session.cpp alone.
#pragma once

#include <atomic>
#include <chrono>
#include <cstddef>
#include <filesystem>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <unordered_map>

#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/ssl/context.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/asio/thread_pool.hpp>
#include <boost/beast/core/tcp_stream.hpp>
#include <boost/beast/http/message.hpp>
#include <boost/beast/http/string_body.hpp>
#include <boost/beast/ssl/ssl_stream.hpp>

#include "agv/server/http_server.hpp"

namespace agv::server::net {

namespace asio = boost::asio;
namespace beast = boost::beast;
namespace http = beast::http;
using tcp = asio::ip::tcp;
using PlainStream = beast::tcp_stream;
using TlsStream = beast::ssl_stream<beast::tcp_stream>;
using Request = http::request<http::string_body>;

/// What every session can be asked on stop: close now if idle, else after what is in flight.
class Session {
 public:
  using Clock = std::chrono::steady_clock;
  virtual ~Session() = default;
  /// The deadline passed (seen by the server's sweep): time the read out, or close the socket.
  /// Called from the sweep's thread: posts to the session's strand.
  virtual void expire() = 0;
  /// When the session's current read or write must be done (Clock ticks; max: none). Set by the
  /// session on its strand, read by the sweep: a store per request instead of a timer per request.
  std::atomic<Clock::rep> deadline{Clock::time_point::max().time_since_epoch().count()};
  void setDeadline(std::chrono::milliseconds after) {
    deadline.store((Clock::now() + after).time_since_epoch().count(), std::memory_order_relaxed);
  }
  void clearDeadline() { deadline.store(Clock::time_point::max().time_since_epoch().count(), std::memory_order_relaxed); }
  bool pastDeadline(Clock::time_point now) const {
    return deadline.load(std::memory_order_relaxed) <= now.time_since_epoch().count();
  }
  /// Stop: close now if idle (a WebSocket with 1001), else after what is in flight.
  virtual void shutdown() = 0;
  /// The grace period is over: close the socket, whatever is in flight.
  virtual void abort() = 0;
};

struct ServerState;

/// One open connection, counted from accept to the session's end (it moves with an upgrade).
class ConnectionSlot {
 public:
  explicit ConnectionSlot(ServerState& state);
  ~ConnectionSlot();
  ConnectionSlot(const ConnectionSlot&) = delete;
  ConnectionSlot& operator=(const ConnectionSlot&) = delete;

 private:
  ServerState& state_;
};

/// Shared by the listener and every session. Members that sessions touch in their destructors
/// come before the io_context, so that they outlive the handlers it destroys.
struct ServerState {
  HttpServerOptions options;
  HttpServer::Handler handler;
  HttpServer::Blocking blocking;
  HttpServer::StreamEndpoint stream;
  std::filesystem::path canonical_root;  ///< the web root, symlinks resolved (empty: none)
  std::optional<asio::ssl::context> tls;
  std::atomic<std::size_t> connections{0};
  std::atomic<int> pending_jobs{0};  ///< API requests queued for or running on the workers
  std::atomic<bool> stopping{false};

  std::mutex sessions_mutex;
  std::unordered_map<Session*, std::weak_ptr<Session>> sessions;
  void track(const std::shared_ptr<Session>& s);
  void untrack(Session* s);
  /// Every `kSweep` the sessions past their deadline are told (so deadlines hold to ~kSweep).
  static constexpr std::chrono::milliseconds kSweep{100};
  void sweep();

  asio::io_context io;
  std::optional<asio::steady_timer> sweeper;
  /// API handlers that touch the database. After `io`: its queued jobs hold sessions, which must
  /// die while the io_context still exists.
  std::unique_ptr<asio::thread_pool> workers;

  void log(const std::string& level, const std::string& message) const {
    if (options.log) options.log(level, message);
  }
};

/// Starts the HTTP session of an accepted connection (plain or TLS, by the server's options).
void startHttpSession(ServerState& state, tcp::socket socket, std::unique_ptr<ConnectionSlot> slot);

/// Hands an upgraded connection to a WebSocket session on the stream hub.
void startWebSocketSession(ServerState& state, PlainStream stream, Request request, std::shared_ptr<StreamSubscriber> sub,
                           std::unique_ptr<ConnectionSlot> slot);
void startWebSocketSession(ServerState& state, TlsStream stream, Request request, std::shared_ptr<StreamSubscriber> sub,
                           std::unique_ptr<ConnectionSlot> slot);

}  // namespace agv::server::net
