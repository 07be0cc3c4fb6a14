#pragma once

#include <cstdint>
#include <filesystem>
#include <functional>
#include <memory>
#include <string>

#include "agv/server/api.hpp"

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

  /// Binds and starts serving; returns the port. Throws with the address on failure.
  int start();
  void stop();

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace agv::server
