// The WebSocket session of one stream client, on its connection's strand, without polling: the
// hub pushes frames into the client's StreamSubscriber (the bounded queue that drops superseded
// frames first) and wakes the session, which writes them one at a time; one read is always
// pending for the client's messages, control frames included, so a client's pings are answered
// between frames and never stop them. Shaped after Boost.Beast's websocket chat-multi example
// (written anew, not copied).
#include <boost/asio/dispatch.hpp>
#include <boost/asio/post.hpp>
#include <boost/asio/ssl.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/ssl.hpp>
#include <boost/beast/websocket.hpp>
#include <boost/beast/websocket/ssl.hpp>

#include <deque>

#include "sessions.hpp"

namespace agv::server::net {

namespace {

namespace websocket = beast::websocket;

constexpr int kSendBuffer = 64 * 1024;  ///< SO_SNDBUF of a stream client's socket (Linux doubles it)

template <class Stream>
class WsSession : public Session, public std::enable_shared_from_this<WsSession<Stream>> {
 public:
  WsSession(ServerState& state, Stream stream, std::shared_ptr<StreamSubscriber> sub, std::unique_ptr<ConnectionSlot> slot)
      : state_(state), ws_(std::move(stream)), sub_(std::move(sub)), slot_(std::move(slot)) {}

  ~WsSession() override {
    state_.untrack(this);
    sub_->onReady({});
    if (state_.stream.close) state_.stream.close(sub_);
  }

  void run(Request req) {
    req_ = std::move(req);  // read by the handshake until it completes
    state_.track(this->shared_from_this());
    // The websocket stream keeps its own deadlines: none on the TCP layer beneath it.
    beast::get_lowest_layer(ws_).expires_never();
    // A small kernel send buffer: a client that falls behind backs up into the subscriber's
    // queue (where superseded frames are dropped and the client is closed when still behind)
    // within a second, instead of into megabytes of stale frames in the kernel.
    beast::error_code ignored;
    beast::get_lowest_layer(ws_).socket().set_option(asio::socket_base::send_buffer_size(kSendBuffer), ignored);
    websocket::stream_base::timeout t{};
    t.handshake_timeout = state_.options.header_timeout;
    t.idle_timeout = 2 * state_.options.ws_ping_interval;  // a ping at half of it; silence past it: closed
    t.keep_alive_pings = true;
    ws_.set_option(t);
    ws_.set_option(websocket::stream_base::decorator(
        [](websocket::response_type& res) { res.set(beast::http::field::server, "agvd"); }));
    ws_.read_message_max(state_.options.ws_message_limit);  // larger: closed with 1009 by Beast
    ws_.auto_fragment(false);
    auto self = this->shared_from_this();
    ws_.async_accept(req_, [self](beast::error_code ec) {
      if (ec) return self->sub_->close();
      std::weak_ptr<WsSession> weak = self;
      self->sub_->onReady([weak] {
        if (auto s = weak.lock()) s->wake();
      });
      self->accepted_ = true;
      self->read();
      if (self->state_.stopping) {
        return self->closeWith(websocket::close_reason(websocket::close_code::going_away, "server stopping"));
      }
      self->flush();
    });
  }

  void shutdown() override {
    asio::post(ws_.get_executor(), [self = this->shared_from_this()] {
      self->closeWith(websocket::close_reason(websocket::close_code::going_away, "server stopping"));
    });
  }

  void abort() override {
    asio::post(ws_.get_executor(), [self = this->shared_from_this()] { self->fail(); });
  }

 private:
  /// From any thread: one flush posted at a time.
  void wake() {
    if (wake_posted_.exchange(true)) return;
    asio::post(ws_.get_executor(), [self = this->shared_from_this()] {
      self->wake_posted_ = false;
      self->flush();
    });
  }

  void read() {
    ws_.async_read(in_, [self = this->shared_from_this()](beast::error_code ec, std::size_t) {
      if (ec) {
        // Closed by the client, a message over the limit (Beast has sent 1009), a timeout.
        self->done_ = true;
        self->sub_->close();
        return;
      }
      if (self->ws_.got_text() && self->state_.stream.message) {
        // A subscription answers with snapshots, and the missions snapshot reads the database:
        // on the workers. The next message is read once this one is handled, in order.
        auto text = std::make_shared<std::string>(beast::buffers_to_string(self->in_.data()));
        self->in_.consume(self->in_.size());
        asio::post(*self->state_.workers, [self, text] {
          std::string error;
          try {
            error = self->state_.stream.message(*self->sub_, *text).value_or(std::string());
          } catch (const std::exception& e) {
            error = e.what();
          }
          asio::post(self->ws_.get_executor(), [self, error = std::move(error)]() mutable {
            if (!error.empty()) {
              self->replies_.push_back(StreamHub::errorMessage(error));
              self->flush();
            }
            self->read();
          });
        });
        return;
      }
      self->in_.consume(self->in_.size());
      self->read();
    });
  }

  /// The connection is over (a write failed, the grace of a stop ran out): socket closed.
  void fail() {
    done_ = true;
    sub_->close();
    beast::error_code ignored;
    beast::get_lowest_layer(ws_).socket().close(ignored);
  }

  void flush() {
    if (!accepted_ || writing_ || done_) return;
    if (closing_) return sendClose();
    if (sub_->closed()) {
      // Still behind after the superseded frames went: 1008, it reconnects and gets snapshots.
      return closeWith(websocket::close_reason(websocket::close_code::policy_error, "too slow"));
    }
    if (!replies_.empty()) {
      current_ = StreamFrame{false, std::move(replies_.front()), "", false};
      replies_.pop_front();
    } else if (auto f = sub_->pop()) {
      current_ = std::move(*f);
    } else {
      return;
    }
    writing_ = true;
    setDeadline(state_.options.write_timeout);
    ws_.binary(current_.binary);
    ws_.async_write(asio::buffer(current_.data), [self = this->shared_from_this()](beast::error_code ec, std::size_t) {
      self->writing_ = false;
      self->clearDeadline();
      self->current_.data.clear();
      if (ec) return self->fail();
      self->flush();
    });
  }

  void closeWith(websocket::close_reason reason) {
    if (closing_ || done_) return;
    closing_ = true;
    reason_ = std::move(reason);
    if (!writing_) sendClose();  // else after the write in flight
  }

  void sendClose() {
    if (close_sent_ || done_ || !accepted_) return;
    close_sent_ = true;
    ws_.async_close(reason_, [self = this->shared_from_this()](beast::error_code) {
      self->done_ = true;
      beast::error_code ignored;
      beast::get_lowest_layer(self->ws_).socket().close(ignored);
    });
  }

  /// A write that makes no progress for the write timeout (a client that stopped reading and
  /// whose frames are all supersedable never fills its queue): the server's sweep sees the
  /// deadline pass, and the connection is closed.
  void expire() override {
    asio::post(ws_.get_executor(), [self = this->shared_from_this()] {
      if (self->writing_ && self->pastDeadline(Clock::now())) self->fail();
    });
  }

  ServerState& state_;
  websocket::stream<Stream> ws_;
  std::shared_ptr<StreamSubscriber> sub_;
  std::unique_ptr<ConnectionSlot> slot_;
  Request req_;
  beast::flat_buffer in_;
  std::deque<std::string> replies_;  ///< answers to the client's own messages (errors)
  StreamFrame current_;              ///< the frame being written
  std::atomic<bool> wake_posted_{false};
  websocket::close_reason reason_;
  bool accepted_ = false;
  bool writing_ = false;
  bool closing_ = false;
  bool close_sent_ = false;
  bool done_ = false;
};

template <class Stream>
void start(ServerState& state, Stream stream, Request request, std::shared_ptr<StreamSubscriber> sub,
           std::unique_ptr<ConnectionSlot> slot) {
  auto session = std::make_shared<WsSession<Stream>>(state, std::move(stream), std::move(sub), std::move(slot));
  session->run(std::move(request));
}

}  // namespace

void startWebSocketSession(ServerState& state, PlainStream stream, Request request, std::shared_ptr<StreamSubscriber> sub,
                           std::unique_ptr<ConnectionSlot> slot) {
  start(state, std::move(stream), std::move(request), std::move(sub), std::move(slot));
}

void startWebSocketSession(ServerState& state, TlsStream stream, Request request, std::shared_ptr<StreamSubscriber> sub,
                           std::unique_ptr<ConnectionSlot> slot) {
  start(state, std::move(stream), std::move(request), std::move(sub), std::move(slot));
}

}  // namespace agv::server::net
