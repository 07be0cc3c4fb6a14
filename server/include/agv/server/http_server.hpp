#pragma once

#include <cstdint>
#include <filesystem>
#include <functional>
#include <memory>
#include <string>

#include "agv/server/api.hpp"
#include "agv/server/stream.hpp"

namespace agv::server {

struct HttpServerOptions {
  std::string bind_address = "127.0.0.1";
  int port = 8080;  ///< 0: any free port
  std::filesystem::path web_root;  ///< static files for everything outside /api, /healthz, ...
  std::size_t body_limit = 1 << 20;  ///< larger request bodies: 413
  int threads = 2;
};

/// HTTP/1.1 on one port (Boost.Beast): requests for the API go to the handler, the rest are
/// static files from the web root (index.html for "/"). Keep-alive; bodies over the limit get
/// 413; malformed requests 400; the connection, not the process, pays for bad input.
class HttpServer {
 public:
  using Handler = std::function<HttpResponse(const HttpRequest&)>;
  HttpServer(HttpServerOptions options, Handler handler);
  ~HttpServer();
  HttpServer(const HttpServer&) = delete;
  HttpServer& operator=(const HttpServer&) = delete;

  /// The WebSocket endpoint (/api/v1/stream): `open` authenticates the upgrade request (a
  /// refusal fills the response and returns null), `message` handles a client's text frame
  /// (returns an error to send back, or ""), `close` is called when the client goes.
  struct StreamEndpoint {
    std::function<std::shared_ptr<StreamSubscriber>(const HttpRequest&, HttpResponse& refusal)> open;
    std::function<std::string(StreamSubscriber&, const std::string&)> message;
    std::function<void(const std::shared_ptr<StreamSubscriber>&)> close;
  };
  void setStream(StreamEndpoint endpoint);

  /// Binds and starts serving; returns the port. Throws with the address on failure.
  int start();
  void stop();

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace agv::server
