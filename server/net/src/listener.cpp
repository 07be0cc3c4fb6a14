// The listener and the server's life: one io_context run by a fixed pool of I/O threads, a
// worker pool for API handlers that block, the cap on open connections, graceful stop.
// Shaped after Boost.Beast's advanced server example (written anew, not copied).
#include <sys/resource.h>

#include <boost/asio/post.hpp>
#include <boost/asio/ssl.hpp>
#include <boost/asio/strand.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/ssl.hpp>

#include <array>
#include <thread>
#include <vector>

#include "agv/server/static_files.hpp"
#include "sessions.hpp"

namespace agv::server {

namespace net {

ConnectionSlot::ConnectionSlot(ServerState& state) : state_(state) { ++state_.connections; }
ConnectionSlot::~ConnectionSlot() { --state_.connections; }

void ServerState::track(const std::shared_ptr<Session>& s) {
  std::lock_guard lock(sessions_mutex);
  sessions.emplace(s.get(), s);
}

void ServerState::untrack(Session* s) {
  std::lock_guard lock(sessions_mutex);
  sessions.erase(s);
}

void ServerState::sweep() {
  sweeper->expires_after(kSweep);
  sweeper->async_wait([this](beast::error_code ec) {
    if (ec) return;
    const auto now = Session::Clock::now();
    std::vector<std::shared_ptr<Session>> late;
    {
      std::lock_guard lock(sessions_mutex);
      for (auto& [p, w] : sessions) {
        if (p->pastDeadline(now)) {
          if (auto s = w.lock()) late.push_back(std::move(s));
        }
      }
    }
    for (auto& s : late) s->expire();
    sweep();
  });
}

namespace {

/// Accepts connections for as long as the server runs. Past the connection cap a connection is
/// answered 503 (plain HTTP; a TLS one is closed, its handshake would cost more than the answer)
/// and closed, so that a flood never takes a thread or a file descriptor for long.
class Listener : public std::enable_shared_from_this<Listener> {
 public:
  Listener(ServerState& state, tcp::acceptor acceptor) : state_(state), acceptor_(std::move(acceptor)) {}

  void run() { accept(); }
  void close() {
    asio::post(acceptor_.get_executor(), [self = shared_from_this()] {
      beast::error_code ec;
      self->acceptor_.close(ec);
    });
  }

 private:
  void accept() {
    // Each connection gets its own strand: its handlers never run concurrently.
    acceptor_.async_accept(asio::make_strand(state_.io), beast::bind_front_handler(&Listener::onAccept, shared_from_this()));
  }

  void onAccept(beast::error_code ec, tcp::socket socket) {
    if (ec == asio::error::operation_aborted || !acceptor_.is_open()) return;
    if (ec) {
      // EMFILE and friends: say so (once a second at most) and go on; the socket was not made.
      const auto now = std::chrono::steady_clock::now();
      if (now - last_error_ > std::chrono::seconds(1)) {
        last_error_ = now;
        state_.log("warning", "accept: " + ec.message());
      }
      if (ec == asio::error::no_descriptors || ec == asio::error::no_buffer_space) {
        // Let descriptors come back before trying again, instead of spinning.
        auto timer = std::make_shared<asio::steady_timer>(acceptor_.get_executor(), std::chrono::milliseconds(50));
        timer->async_wait([self = shared_from_this(), timer](beast::error_code) { self->accept(); });
        return;
      }
    } else if (state_.stopping) {
      beast::error_code ignored;
      socket.close(ignored);
    } else if (state_.connections.load() >= state_.options.max_connections) {
      refuse(std::move(socket));
    } else {
      startHttpSession(state_, std::move(socket), std::make_unique<ConnectionSlot>(state_));
    }
    accept();
  }

  void refuse(tcp::socket socket) {
    if (state_.tls) {
      beast::error_code ignored;
      socket.close(ignored);
      return;
    }
    struct Refusal {
      explicit Refusal(tcp::socket s) : stream(std::move(s)) {}
      beast::tcp_stream stream;
      http::response<http::string_body> res;
      std::array<char, 4096> scratch{};
    };
    auto r = std::make_shared<Refusal>(std::move(socket));
    const HttpResponse p = problemJson(503, "Service Unavailable",
                                           "too many connections open (" + std::to_string(state_.options.max_connections) +
                                               "); try again later");
    r->res.result(http::status::service_unavailable);
    r->res.version(11);
    r->res.set(http::field::server, "agvd");
    r->res.set(http::field::content_type, p.content_type);
    r->res.set(http::field::retry_after, "1");
    r->res.body() = p.body;
    r->res.keep_alive(false);
    r->res.prepare_payload();
    r->stream.expires_after(std::chrono::seconds(5));
    http::async_write(r->stream, r->res, [r](beast::error_code ec, std::size_t) {
      if (ec) return r->stream.close();
      // The send side closed, the request (if any) read and dropped for a moment: the client
      // reads the 503 instead of a reset for unread bytes.
      r->stream.socket().shutdown(tcp::socket::shutdown_send, ec);
      r->stream.expires_after(std::chrono::seconds(1));
      drain(r);
    });
  }

  template <class Refusal>
  static void drain(std::shared_ptr<Refusal> r) {
    r->stream.async_read_some(asio::buffer(r->scratch), [r](beast::error_code ec, std::size_t) {
      if (ec) return r->stream.close();
      drain(r);
    });
  }

  ServerState& state_;
  tcp::acceptor acceptor_;
  std::chrono::steady_clock::time_point last_error_{};
};

}  // namespace
}  // namespace net

struct HttpServer::Impl {
  net::ServerState state;
  std::shared_ptr<net::Listener> listener;
  std::vector<std::thread> threads;
  bool stopped = true;
};

HttpServer::HttpServer(HttpServerOptions options, Handler handler, Blocking blocking) : impl_(std::make_unique<Impl>()) {
  auto& s = impl_->state;
  s.options = std::move(options);
  s.handler = std::move(handler);
  s.blocking = std::move(blocking);
  std::error_code ec;
  if (!s.options.web_root.empty()) {
    s.canonical_root = std::filesystem::canonical(s.options.web_root, ec);
    if (ec || !std::filesystem::is_directory(s.canonical_root)) {
      throw std::runtime_error("--web-root " + s.options.web_root.string() + ": not a directory");
    }
  }
  if (s.options.tls_cert.empty() != s.options.tls_key.empty()) {
    throw std::invalid_argument("TLS needs both --tls-cert and --tls-key");
  }
  if (!s.options.tls_cert.empty()) {
    s.tls.emplace(net::asio::ssl::context::tls_server);
    s.tls->set_options(net::asio::ssl::context::default_workarounds | net::asio::ssl::context::no_sslv2 |
                       net::asio::ssl::context::no_sslv3 | net::asio::ssl::context::no_tlsv1 |
                       net::asio::ssl::context::no_tlsv1_1 | net::asio::ssl::context::single_dh_use);
    net::beast::error_code bec;
    s.tls->use_certificate_chain_file(s.options.tls_cert.string(), bec);
    if (bec) throw std::runtime_error("--tls-cert " + s.options.tls_cert.string() + ": " + bec.message());
    s.tls->use_private_key_file(s.options.tls_key.string(), net::asio::ssl::context::pem, bec);
    if (bec) throw std::runtime_error("--tls-key " + s.options.tls_key.string() + ": " + bec.message());
  }
}

HttpServer::~HttpServer() { stop(std::chrono::milliseconds(0)); }

void HttpServer::setStream(StreamEndpoint endpoint) { impl_->state.stream = std::move(endpoint); }

bool HttpServer::tls() const { return impl_->state.tls.has_value(); }

std::size_t HttpServer::connections() const { return impl_->state.connections.load(); }

int HttpServer::start() {
  auto& s = impl_->state;
  net::beast::error_code ec;
  const auto address = net::asio::ip::make_address(s.options.bind_address, ec);
  if (ec) throw std::runtime_error("--bind " + s.options.bind_address + ": not an IP address");
  const net::tcp::endpoint ep(address, static_cast<unsigned short>(s.options.port));
  net::tcp::acceptor acceptor(net::asio::make_strand(s.io));  // accept and close never run at once
  acceptor.open(ep.protocol(), ec);
  if (!ec) acceptor.set_option(net::asio::socket_base::reuse_address(true), ec);
  if (!ec) acceptor.bind(ep, ec);
  if (!ec) acceptor.listen(net::asio::socket_base::max_listen_connections, ec);
  if (ec) {
    throw std::runtime_error("cannot listen on " + s.options.bind_address + ":" + std::to_string(s.options.port) + ": " +
                             ec.message());
  }
  const int port = acceptor.local_endpoint().port();
  s.workers = std::make_unique<net::asio::thread_pool>(static_cast<std::size_t>(std::max(1, s.options.workers)));
  impl_->listener = std::make_shared<net::Listener>(s, std::move(acceptor));
  impl_->listener->run();
  s.sweeper.emplace(net::asio::make_strand(s.io));
  s.sweep();
  impl_->stopped = false;
  for (int i = 0; i < std::max(1, s.options.threads); ++i) {
    impl_->threads.emplace_back([&s] {
      // Handlers catch their own errors; this is the last line, so that a thread never dies.
      while (true) {
        try {
          s.io.run();
          return;
        } catch (const std::exception& e) {
          s.log("error", std::string("network thread: ") + e.what());
        }
      }
    });
  }
  return port;
}

void HttpServer::stop(std::chrono::milliseconds grace) {
  if (!impl_ || impl_->stopped) return;
  impl_->stopped = true;
  auto& s = impl_->state;
  s.stopping = true;
  impl_->listener->close();
  const auto open = [&s] {
    std::vector<std::shared_ptr<net::Session>> out;
    std::lock_guard lock(s.sessions_mutex);
    for (auto& [p, w] : s.sessions) {
      if (auto sp = w.lock()) out.push_back(std::move(sp));
    }
    return out;
  };
  const auto waitForConnections = [&s](std::chrono::steady_clock::time_point until) {
    while (s.connections.load() > 0 && std::chrono::steady_clock::now() < until) {
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
  };
  // Requests in flight finish and are answered; WebSocket close handshakes complete. A session
  // that appears meanwhile (an upgrade completing) is asked too.
  const auto deadline = std::chrono::steady_clock::now() + grace;
  for (auto& session : open()) session->shutdown();
  waitForConnections(std::min(deadline, std::chrono::steady_clock::now() + std::chrono::milliseconds(200)));
  for (auto& session : open()) session->shutdown();
  waitForConnections(deadline);
  // Past the grace: every socket closed, and the sessions end while the io_context still runs.
  for (auto& session : open()) session->abort();
  waitForConnections(std::chrono::steady_clock::now() + std::chrono::seconds(1));
  net::asio::post(s.sweeper->get_executor(), [&s] { s.sweeper->cancel(); });
  s.io.stop();
  for (auto& t : impl_->threads) t.join();
  impl_->threads.clear();
  s.workers->stop();
  s.workers->join();
  s.workers.reset();  // queued jobs (and the sessions they hold) go while the io_context exists
}

std::optional<std::string> raiseOpenFileLimit(std::size_t needed) {
  rlimit lim{};
  if (::getrlimit(RLIMIT_NOFILE, &lim) != 0) return "cannot read the open-file limit";
  if (lim.rlim_cur < lim.rlim_max) {
    rlimit raised = lim;
    raised.rlim_cur = lim.rlim_max;
    if (::setrlimit(RLIMIT_NOFILE, &raised) == 0) lim = raised;
  }
  if (lim.rlim_cur != RLIM_INFINITY && lim.rlim_cur < needed) {
    return "the open-file limit is " + std::to_string(lim.rlim_cur) + " (hard limit " + std::to_string(lim.rlim_max) +
           "), below the " + std::to_string(needed) +
           " that --max-connections and the devices and database need; connections past it are refused by the kernel";
  }
  return std::nullopt;
}

}  // namespace agv::server
