#pragma once

#include <chrono>
#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <optional>
#include <memory>
#include <string>

#include "agv/server/api.hpp"
#include "agv/server/stream.hpp"

namespace agv::server {

/// How the network layer serves (agvd's flags of the same names; see docs/api.md "Limits").
struct HttpServerOptions {
  std::string bind_address = "127.0.0.1";
  int port = 8080;                 ///< 0: any free port
  std::filesystem::path web_root;  ///< static files for everything outside /api, /healthz, ...
  std::size_t body_limit = 1 << 20;       ///< larger request bodies: 413, before the body is read
  std::size_t header_limit = 16 * 1024;   ///< larger request headers: 431
  int threads = 2;                 ///< I/O threads running the one io_context (--http-threads)
  int workers = 2;                 ///< threads for API handlers that touch the database
  std::size_t max_connections = 10000;    ///< more open at once: 503 and closed (--max-connections)
  /// The request header must be complete within this of the connection, or of the first byte of
  /// a later request on a keep-alive connection; each chunk of a body within this of the last.
  std::chrono::milliseconds header_timeout{10000};
  std::chrono::milliseconds idle_timeout{60000};   ///< keep-alive connection without a request: closed
  std::chrono::milliseconds write_timeout{30000};  ///< a write (HTTP or WebSocket) that does not finish: closed
  std::chrono::milliseconds ws_ping_interval{20000};  ///< pings to idle WebSocket clients; twice this silent: closed
  std::size_t ws_message_limit = 64 * 1024;         ///< larger client messages: closed with 1009
  /// TLS: both set serves https and wss only (PEM files); both empty, plain HTTP.
  std::filesystem::path tls_cert;
  std::filesystem::path tls_key;
  std::function<void(const std::string& level, const std::string& message)> log;
};

/// HTTP/1.1 and WebSocket on one port, asynchronous (Boost.Beast, in server/src/net only): one
/// io_context run by a fixed pool of threads, a strand per connection, a deadline on every
/// read and write, a cap on open connections. Requests for the API go to the handler (on the
/// I/O thread when it does not touch the database, else on a small worker pool); the rest are
/// static files from the web root (index.html for "/"), never anything outside it.
class HttpServer {
 public:
  using Handler = std::function<HttpResponse(const HttpRequest&)>;
  /// True for a request whose handler may block (the database): it runs on the worker pool.
  using Blocking = std::function<bool(const HttpRequest&)>;
  HttpServer(HttpServerOptions options, Handler handler, Blocking blocking = {});
  ~HttpServer();
  HttpServer(const HttpServer&) = delete;
  HttpServer& operator=(const HttpServer&) = delete;

  /// The WebSocket endpoint (/api/v1/stream): `open` authenticates the upgrade request (a
  /// refusal fills the response and returns null), `message` handles a client's text frame
  /// (returns an error to send back, or ""), `close` is called when the client goes.
  struct StreamEndpoint {
    std::function<std::shared_ptr<StreamSubscriber>(const HttpRequest&, HttpResponse& refusal)> open;
    std::function<std::optional<std::string>(StreamSubscriber&, const std::string&)> message;  ///< an error for the client, or nullopt
    std::function<void(const std::shared_ptr<StreamSubscriber>&)> close;
  };
  void setStream(StreamEndpoint endpoint);

  /// Binds and starts serving; returns the port. Throws with the address (or the TLS file) on failure.
  int start();
  /// Stops accepting, closes WebSockets with 1001 and idle connections, lets requests in flight
  /// finish within `grace`, then closes the rest and joins every thread it started.
  void stop(std::chrono::milliseconds grace = std::chrono::milliseconds(5000));
  /// Connections open now (HTTP and WebSocket).
  std::size_t connections() const;
  bool tls() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

/// Raises the open-file limit to the hard limit; returns a warning when that is below `needed`, else "".
std::optional<std::string> raiseOpenFileLimit(std::size_t needed);

}  // namespace agv::server
