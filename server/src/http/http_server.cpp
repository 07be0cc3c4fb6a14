// The one translation unit with Boost.Beast (builds run on two cores).
#include "agv/server/http_server.hpp"
#include "agv/server/static_files.hpp"

#include <boost/asio.hpp>
#include <boost/beast.hpp>

#include <fstream>
#include <sstream>
#include <thread>
#include <vector>

namespace agv::server {

namespace asio = boost::asio;
namespace beast = boost::beast;
namespace http = beast::http;
using tcp = asio::ip::tcp;

namespace {

bool isApiPath(const std::string& target) {
  const std::string path = target.substr(0, target.find('?'));
  return path.rfind("/api/", 0) == 0 || path == "/healthz" || path == "/readyz" || path == "/metrics";
}

HttpResponse problemResponse(int status, const std::string& title, const std::string& detail) {
  HttpResponse r;
  r.status = status;
  r.content_type = "application/problem+json";
  std::string escaped;
  for (char c : detail) {
    if (c == '"' || c == '\\') escaped += '\\';
    if (static_cast<unsigned char>(c) >= 0x20) escaped += c;
  }
  r.body = "{\"type\":\"about:blank\",\"title\":\"" + title + "\",\"status\":" + std::to_string(status) + ",\"detail\":\"" +
           escaped + "\"}";
  return r;
}

}  // namespace

struct HttpServer::Impl {
  HttpServerOptions options;
  Handler handler;
  asio::io_context io;
  tcp::acceptor acceptor{io};
  std::vector<std::thread> threads;
  HttpServer::StreamEndpoint stream;
  std::filesystem::path canonical_root;  ///< the web root, symlinks resolved (empty: none)

  /// The WebSocket session of one stream client, in its connection's thread: frames out as the
  /// hub queues them, the client's subscriptions in; pings keep idle connections honest.
  void webSocket(tcp::socket socket, http::request<http::string_body> req, std::shared_ptr<StreamSubscriber> sub) {
    beast::websocket::stream<tcp::socket> ws(std::move(socket));
    ws.set_option(beast::websocket::stream_base::timeout::suggested(beast::role_type::server));
    ws.read_message_max(64 * 1024);
    ws.auto_fragment(false);
    beast::error_code ec;
    ws.accept(req, ec);
    if (ec) {
      stream.close(sub);
      return;
    }
    beast::flat_buffer in;
    while (!ec && !sub->closed()) {
      // A client's message, if one has arrived (reads only when bytes are there: one thread).
      if (ws.next_layer().available(ec) > 0 && !ec) {
        ws.read(in, ec);
        if (ec) break;
        if (ws.got_text()) {
          const std::string error = stream.message(*sub, beast::buffers_to_string(in.data()));
          if (!error.empty()) {
            ws.text(true);
            std::string problem = "{\"error\":\"";
            for (char c : error) {
              if (c == '"' || c == '\\') problem += '\\';
              problem += c;
            }
            problem += "\"}";
            ws.write(asio::buffer(problem), ec);
          }
        }
        in.consume(in.size());
        continue;
      }
      for (auto& f : sub->take(std::chrono::milliseconds(20))) {
        ws.binary(f.binary);
        ws.write(asio::buffer(f.data), ec);
        if (ec) break;
      }
    }
    if (sub->closed() && !ec) ws.close(beast::websocket::close_reason(beast::websocket::close_code::policy_error, "too slow"), ec);
    stream.close(sub);
  }

  HttpResponse staticFile(const std::string& target) {
    // Only regular files inside the canonical web root, whatever the target says (see
    // resolveStaticFile); anything else is 404 and never file content.
    const auto file = resolveStaticFile(canonical_root, target);
    if (!file) return problemResponse(404, "Not Found", "no such file");
    std::ifstream in(*file, std::ios::binary);
    if (!in) return problemResponse(404, "Not Found", "no such file");
    std::ostringstream s;
    s << in.rdbuf();
    HttpResponse r;
    r.content_type = staticMimeType(*file);
    r.body = s.str();
    r.headers.emplace_back("Cache-Control", "no-cache");
    r.headers.emplace_back("Content-Security-Policy", kContentSecurityPolicy);
    return r;
  }

  void session(tcp::socket socket) {
    beast::flat_buffer buffer;
    beast::error_code ec;
    while (true) {
      http::request_parser<http::string_body> parser;
      parser.body_limit(options.body_limit);
      parser.header_limit(16 * 1024);
      socket.set_option(tcp::no_delay(true), ec);
      http::read(socket, buffer, parser, ec);
      HttpResponse out;
      bool close = false;
      if (ec == http::error::end_of_stream || ec == asio::error::eof || ec == asio::error::connection_reset) return;
      if (ec == http::error::body_limit) {
        out = problemResponse(413, "Payload Too Large",
                              "the body is larger than " + std::to_string(options.body_limit) + " bytes");
        close = true;
      } else if (ec) {
        out = problemResponse(400, "Bad Request", "malformed HTTP request: " + ec.message());
        close = true;
      }
      const auto& req = parser.get();
      if (!ec) {
        HttpRequest r;
        r.method = std::string(req.method_string());
        r.target = std::string(req.target());
        for (const auto& f : req) {
          std::string name(f.name_string());
          for (auto& c : name) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
          r.headers[name] = std::string(f.value());
        }
        r.body = req.body();
        if (beast::websocket::is_upgrade(req) && r.target.substr(0, r.target.find('?')) == "/api/v1/stream" && stream.open) {
          HttpResponse refusal;
          auto sub = stream.open(r, refusal);
          if (sub) {
            webSocket(std::move(socket), parser.release(), std::move(sub));
            return;
          }
          out = refusal;
          close = true;
        } else if (isApiPath(r.target)) {
          out = handler(r);
        } else if (r.method == "GET" || r.method == "HEAD") {
          out = staticFile(r.target);
        } else {
          out = problemResponse(405, "Method Not Allowed", "static files are read with GET");
        }
        close = close || !req.keep_alive();
      }
      http::response<http::string_body> res{static_cast<http::status>(out.status), ec ? 11 : req.version()};
      res.set(http::field::server, "agvd");
      res.set(http::field::content_type, out.content_type);
      res.set("X-Content-Type-Options", "nosniff");
      for (const auto& [k, v] : out.headers) res.set(k, v);
      res.body() = std::move(out.body);
      res.keep_alive(!close);
      res.prepare_payload();
      beast::error_code wec;
      http::write(socket, res, wec);
      if (wec || close) {
        socket.shutdown(tcp::socket::shutdown_send, wec);
        return;
      }
    }
  }

  void accept() {
    acceptor.async_accept([this](beast::error_code ec, tcp::socket socket) {
      if (ec) {
        if (ec != asio::error::operation_aborted) accept();
        return;
      }
      // One thread per connection: requests are short, handlers block on the database briefly.
      std::thread([this, s = std::move(socket)]() mutable {
        try {
          session(std::move(s));
        } catch (const std::exception&) {
          // the connection pays for it, not the process
        }
      }).detach();
      accept();
    });
  }
};

HttpServer::HttpServer(HttpServerOptions options, Handler handler) : impl_(std::make_unique<Impl>()) {
  impl_->options = std::move(options);
  impl_->handler = std::move(handler);
  std::error_code ec;
  if (!impl_->options.web_root.empty()) {
    impl_->canonical_root = std::filesystem::canonical(impl_->options.web_root, ec);
    if (ec || !std::filesystem::is_directory(impl_->canonical_root)) {
      throw std::runtime_error("--web-root " + impl_->options.web_root.string() + ": not a directory");
    }
  }
}

HttpServer::~HttpServer() { stop(); }

void HttpServer::setStream(StreamEndpoint endpoint) { impl_->stream = std::move(endpoint); }

int HttpServer::start() {
  beast::error_code ec;
  const auto address = asio::ip::make_address(impl_->options.bind_address, ec);
  if (ec) throw std::runtime_error("--bind " + impl_->options.bind_address + ": not an IP address");
  const tcp::endpoint ep(address, static_cast<unsigned short>(impl_->options.port));
  impl_->acceptor.open(ep.protocol(), ec);
  if (!ec) impl_->acceptor.set_option(asio::socket_base::reuse_address(true), ec);
  if (!ec) impl_->acceptor.bind(ep, ec);
  if (!ec) impl_->acceptor.listen(asio::socket_base::max_listen_connections, ec);
  if (ec) {
    throw std::runtime_error("cannot listen on " + impl_->options.bind_address + ":" + std::to_string(impl_->options.port) +
                             ": " + ec.message());
  }
  const int port = impl_->acceptor.local_endpoint().port();
  impl_->accept();
  for (int i = 0; i < std::max(1, impl_->options.threads); ++i) impl_->threads.emplace_back([this] { impl_->io.run(); });
  return port;
}

void HttpServer::stop() {
  if (!impl_) return;
  asio::post(impl_->io, [this] {
    beast::error_code ec;
    impl_->acceptor.close(ec);
  });
  impl_->io.stop();
  for (auto& t : impl_->threads) {
    if (t.joinable()) t.join();
  }
  impl_->threads.clear();
}

}  // namespace agv::server
