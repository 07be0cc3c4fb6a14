// The HTTP session of one connection (plain or TLS), on the connection's strand: read a request
// with a deadline, answer it (static file, API inline, or API on the worker pool), write with a
// deadline, repeat while keep-alive; hand a WebSocket upgrade to the WebSocket session.
// Shaped after Boost.Beast's advanced server example (written anew, not copied).
#include <boost/asio/dispatch.hpp>
#include <boost/asio/post.hpp>
#include <boost/asio/ssl.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/ssl.hpp>
#include <boost/beast/websocket/rfc6455.hpp>

#include <cctype>
#include <fstream>
#include <sstream>

#include "agv/server/static_files.hpp"
#include "sessions.hpp"

namespace agv::server::net {

namespace {

bool isApiPath(std::string_view target) {
  const std::string_view path = target.substr(0, target.find('?'));
  return path.rfind("/api/", 0) == 0 || path == "/healthz" || path == "/readyz" || path == "/metrics";
}

bool isStreamPath(std::string_view target) { return target.substr(0, target.find('?')) == "/api/v1/stream"; }

/// At most this many API requests wait for or run on the workers; more are answered 503 at once.
constexpr int kMaxPendingJobs = 1024;

template <class Stream>
class HttpSession : public Session, public std::enable_shared_from_this<HttpSession<Stream>> {
 public:
  HttpSession(ServerState& state, Stream stream, std::unique_ptr<ConnectionSlot> slot)
      : state_(state),
        stream_(std::move(stream)),
        executor_(stream_.get_executor()),
        slot_(std::move(slot)) {}
  ~HttpSession() override { state_.untrack(this); }

  void run() {
    state_.track(this->shared_from_this());
    asio::dispatch(executor_, [self = this->shared_from_this()] { self->begin(); });
  }

  void shutdown() override {
    asio::post(executor_, [self = this->shared_from_this()] {
      if (self->upgraded_) return;
      self->stopping_ = true;
      // Waiting for a request: nothing is lost by closing now. Otherwise the answer in progress
      // is written first, then the connection closes (stopping_).
      if (self->reading_ && !self->got_bytes_ && !(self->parser_ && self->parser_->got_some())) self->cancelRead();
    });
  }

  void abort() override {
    asio::post(executor_, [self = this->shared_from_this()] {
      if (self->upgraded_) return;
      self->endRead();
      beast::get_lowest_layer(self->stream_).close();
    });
  }

 private:
  void begin() {
    beast::error_code ec;
    beast::get_lowest_layer(stream_).socket().set_option(tcp::no_delay(true), ec);
    if constexpr (std::is_same_v<Stream, TlsStream>) {
      beast::get_lowest_layer(stream_).expires_after(state_.options.header_timeout);
      stream_.async_handshake(asio::ssl::stream_base::server, [self = this->shared_from_this()](beast::error_code hec) {
        if (hec) return;  // not TLS, or too slow: nothing to answer on
        beast::get_lowest_layer(self->stream_).expires_never();
        self->readHeader();
      });
    } else {
      readHeader();
    }
  }

  /// A read begins with its deadline: past it, the sweep has the read cancelled (not the socket
  /// closed), so that a 408 can still be written.
  void startRead(std::chrono::milliseconds after) {
    reading_ = true;
    timed_out_ = false;
    setDeadline(after);
  }

  /// The read is over (done or failed): its deadline no longer applies.
  void endRead() {
    reading_ = false;
    clearDeadline();
  }

  void expire() override {
    asio::post(executor_, [self = this->shared_from_this()] {
      if (self->upgraded_ || !self->pastDeadline(Clock::now())) return;  // a deadline renewed meanwhile
      self->clearDeadline();
      if (self->reading_) {
        self->timed_out_ = true;
        self->cancelRead();
      } else {
        beast::get_lowest_layer(self->stream_).close();  // a write that did not finish, or a lingering close
      }
    });
  }

  void cancelRead() { beast::get_lowest_layer(stream_).cancel(); }

  /// After an answer on a keep-alive connection: wait up to the idle timeout for the first byte
  /// of the next request (unless it is already buffered), then read its header.
  void awaitNext() {
    if (stopping_ || state_.stopping) return close();
    if (buffer_.size() > 0) return readHeader();
    got_bytes_ = false;
    startRead(state_.options.idle_timeout);
    stream_.async_read_some(buffer_.prepare(4096), [self = this->shared_from_this()](beast::error_code ec, std::size_t n) {
      self->endRead();
      if (ec || n == 0) return self->close();  // idle too long, closed by the peer, or stopping
      self->buffer_.commit(n);
      self->readHeader();
    });
  }

  void readHeader() {
    if (state_.stopping && buffer_.size() == 0) return close();
    parser_.emplace();
    parser_->header_limit(static_cast<std::uint32_t>(state_.options.header_limit));
    parser_->body_limit(state_.options.body_limit);
    got_bytes_ = buffer_.size() > 0;
    // Usually the whole request came with the first read: parsed here, without another
    // asynchronous round through the strand.
    if (const auto ec = parseBuffered()) return readFailed(ec);
    if (parser_->is_header_done()) return onHeaderParsed();
    startRead(state_.options.header_timeout);
    http::async_read_header(stream_, buffer_, *parser_, [self = this->shared_from_this()](beast::error_code ec, std::size_t) {
      self->onHeader(ec);
    });
  }

  /// Feeds what is buffered to the parser; an error other than "need more".
  beast::error_code parseBuffered() {
    beast::error_code ec;
    if (buffer_.size() == 0) return ec;
    buffer_.consume(parser_->put(buffer_.data(), ec));
    if (ec == http::error::need_more) ec = {};
    return ec;
  }

  void onHeader(beast::error_code ec) {
    got_bytes_ = got_bytes_ || parser_->got_some();
    endRead();
    if (ec) return readFailed(ec);
    onHeaderParsed();
  }

  void onHeaderParsed() {
    auto& req = parser_->get();
    if (beast::websocket::is_upgrade(req) && isStreamPath(std::string_view(req.target().data(), req.target().size())) &&
        state_.stream.open) {
      return upgrade();
    }
    if (const auto n = parser_->content_length(); n && *n > state_.options.body_limit) {
      // Refused before one byte of the body is read.
      return respond(problemJson(413, "Payload Too Large",
                                     "the body (" + std::to_string(*n) + " bytes) is larger than the limit of " +
                                         std::to_string(state_.options.body_limit) + " bytes"),
                     true);
    }
    if (parser_->is_done()) return handle();
    parser_->eager(true);
    if (const auto ec = parseBuffered()) return readFailed(ec);
    if (parser_->is_done()) return handle();
    readBody();
  }

  /// The body in chunks, the deadline renewed with each: a slow but steady body is read, a
  /// stalled one is answered 408.
  void readBody() {
    got_bytes_ = true;
    startRead(state_.options.header_timeout);
    http::async_read_some(stream_, buffer_, *parser_, [self = this->shared_from_this()](beast::error_code ec, std::size_t) {
      self->endRead();
      if (ec) return self->readFailed(ec);
      if (self->parser_->is_done()) return self->handle();
      self->readBody();
    });
  }

  void readFailed(beast::error_code ec) {
    if (timed_out_) {
      if (got_bytes_ || buffer_.size() > 0) {
        return respond(problemJson(408, "Request Timeout",
                                       "the request did not arrive within " +
                                           std::to_string(state_.options.header_timeout.count()) + " ms"),
                       true);
      }
      return close();
    }
    if (ec == http::error::end_of_stream || ec == asio::error::eof || ec == asio::error::connection_reset ||
        ec == asio::error::operation_aborted || ec == asio::ssl::error::stream_truncated) {
      return close();
    }
    if (ec == http::error::header_limit) {
      return respond(problemJson(431, "Request Header Fields Too Large",
                                     "the request header is larger than " + std::to_string(state_.options.header_limit) +
                                         " bytes"),
                     true);
    }
    if (ec == http::error::body_limit) {
      return respond(problemJson(413, "Payload Too Large",
                                     "the body is larger than the limit of " + std::to_string(state_.options.body_limit) +
                                         " bytes"),
                     true);
    }
    respond(problemJson(400, "Bad Request", "malformed HTTP request: " + ec.message()), true);
  }

  HttpRequest toRequest(const Request& req) {
    HttpRequest r;
    r.method = std::string(req.method_string());
    r.target = std::string(req.target());
    for (const auto& f : req) {
      std::string name(f.name_string());
      for (auto& c : name) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
      r.headers[name] = std::string(f.value());
    }
    r.body = req.body();
    if (remote_.empty()) {  // once per connection
      beast::error_code ec;
      const auto remote = beast::get_lowest_layer(stream_).socket().remote_endpoint(ec);
      remote_ = ec ? "unknown" : remote.address().to_string();
    }
    r.remote_address = remote_;
    return r;
  }

  /// The upgrade's authentication and first snapshots use the database: on the workers, then
  /// back on the strand to hand the connection over (or answer the refusal).
  void upgrade() {
    if (state_.stopping) return respond(problemJson(503, "Service Unavailable", "the server is stopping"), true);
    auto req = std::make_shared<Request>(parser_->release());
    version_ = req->version();
    auto r = std::make_shared<HttpRequest>(toRequest(*req));
    asio::post(*state_.workers, [self = this->shared_from_this(), req, r] {
      auto refusal = std::make_shared<HttpResponse>();
      std::shared_ptr<StreamSubscriber> sub;
      try {
        sub = self->state_.stream.open(*r, *refusal);
      } catch (const std::exception& e) {
        *refusal = problemJson(500, "Internal Server Error", e.what());
      }
      asio::post(self->executor_, [self, req, refusal, sub]() mutable {
        if (!sub) return self->respond(std::move(*refusal), true);
        if (self->state_.stopping) {
          if (self->state_.stream.close) self->state_.stream.close(sub);
          return self->respond(problemJson(503, "Service Unavailable", "the server is stopping"), true);
        }
        self->endRead();
        self->upgraded_ = true;
        self->state_.untrack(self.get());  // the WebSocket session is tracked from here on
        startWebSocketSession(self->state_, std::move(self->stream_), std::move(*req), std::move(sub), std::move(self->slot_));
      });
    });
  }

  void handle() {
    const Request& req = parser_->get();
    version_ = req.version();
    keep_alive_ = req.keep_alive();
    HttpRequest r = toRequest(req);
    if (isApiPath(r.target)) {
      if (state_.blocking && state_.blocking(r)) {
        // Off the I/O threads: the database may take its time (a large map import) while
        // /healthz and the stream go on.
        if (state_.pending_jobs.fetch_add(1) >= kMaxPendingJobs) {
          --state_.pending_jobs;
          return respond(problemJson(503, "Service Unavailable", "too many requests in progress; try again"), false);
        }
        asio::post(*state_.workers, [self = this->shared_from_this(), r = std::move(r)] {
          HttpResponse out = self->callHandler(r);
          --self->state_.pending_jobs;
          asio::post(self->executor_,
                     [self, out = std::move(out)]() mutable { self->respond(std::move(out), false); });
        });
        return;
      }
      return respond(callHandler(r), false);
    }
    head_ = r.method == "HEAD";
    if (r.method == "GET" || head_) return respond(staticFile(r.target), false);
    respond(problemJson(405, "Method Not Allowed", "static files are read with GET"), false);
  }

  HttpResponse callHandler(const HttpRequest& r) const {
    try {
      return state_.handler(r);
    } catch (const std::exception& e) {
      return problemJson(500, "Internal Server Error", e.what());
    }
  }

  HttpResponse staticFile(const std::string& target) const {
    // Only regular files inside the canonical web root, whatever the target says (see
    // resolveStaticFile); anything else is 404 and never file content.
    const auto file = resolveStaticFile(state_.canonical_root, target);
    if (!file) return problemJson(404, "Not Found", "no such file");
    std::ifstream in(*file, std::ios::binary);
    if (!in) return problemJson(404, "Not Found", "no such file");
    std::ostringstream s;
    s << in.rdbuf();
    HttpResponse r;
    r.content_type = staticMimeType(*file);
    r.body = s.str();
    r.headers.emplace_back("Cache-Control", "no-cache");
    r.headers.emplace_back("Content-Security-Policy", kContentSecurityPolicy);
    return r;
  }

  void respond(HttpResponse out, bool close) {
    close = close || !keep_alive_ || stopping_ || state_.stopping;
    res_.emplace(static_cast<http::status>(out.status), version_);
    auto& res = *res_;
    res.set(http::field::server, "agvd");
    res.set(http::field::content_type, out.content_type);
    res.set("X-Content-Type-Options", "nosniff");
    for (const auto& [k, v] : out.headers) res.set(k, v);
    res.keep_alive(!close);
    if (head_) {
      res.content_length(out.body.size());  // what GET would send, without the bytes
    } else {
      res.body() = std::move(out.body);
      res.prepare_payload();
    }
    head_ = false;
    close_after_ = close;
    // A write that does not finish in time closes the connection.
    setDeadline(state_.options.write_timeout);
    http::async_write(stream_, res, [self = this->shared_from_this()](beast::error_code ec, std::size_t) {
      self->clearDeadline();
      self->res_.reset();
      if (ec || self->close_after_) return self->close();
      self->parser_.reset();
      self->keep_alive_ = true;
      self->awaitNext();
    });
  }

  /// Closes after the answer: the send side first, then what the client still sends is read
  /// and dropped for a moment (up to 1 s, 1 MiB), so that an early answer (413, 408, 431) is
  /// not lost to a reset for unread bytes.
  void close() {
    endRead();
    beast::error_code ec;
    if constexpr (std::is_same_v<Stream, TlsStream>) {
      // No TLS close_notify round trip: the peer may be gone, and nothing waits for it.
      beast::get_lowest_layer(stream_).socket().shutdown(tcp::socket::shutdown_both, ec);
      beast::get_lowest_layer(stream_).close();
    } else {
      stream_.socket().shutdown(tcp::socket::shutdown_send, ec);
      if (ec) return stream_.close();
      setDeadline(std::chrono::seconds(1));
      drain(0);
    }
  }

  void drain(std::size_t total) {
    if constexpr (std::is_same_v<Stream, PlainStream>) {
      buffer_.clear();
      stream_.async_read_some(buffer_.prepare(16384), [self = this->shared_from_this(), total](beast::error_code ec, std::size_t n) {
        if (ec || total + n > (1u << 20)) return self->stream_.close();
        self->drain(total + n);
      });
    }
  }

  ServerState& state_;
  Stream stream_;
  asio::any_io_executor executor_;  ///< the connection's strand (still there after the stream moved on)
  std::unique_ptr<ConnectionSlot> slot_;
  beast::flat_buffer buffer_;
  std::optional<http::request_parser<http::string_body>> parser_;
  std::string remote_;  ///< the peer's address
  std::optional<http::response<http::string_body>> res_;
  unsigned version_ = 11;
  bool keep_alive_ = true;
  bool close_after_ = false;
  bool reading_ = false;
  bool got_bytes_ = false;
  bool timed_out_ = false;
  bool stopping_ = false;
  bool upgraded_ = false;
  bool head_ = false;
};

}  // namespace

void startHttpSession(ServerState& state, tcp::socket socket, std::unique_ptr<ConnectionSlot> slot) {
  if (state.tls) {
    std::make_shared<HttpSession<TlsStream>>(state, TlsStream(beast::tcp_stream(std::move(socket)), *state.tls), std::move(slot))
        ->run();
  } else {
    std::make_shared<HttpSession<PlainStream>>(state, PlainStream(std::move(socket)), std::move(slot))->run();
  }
}

}  // namespace agv::server::net
