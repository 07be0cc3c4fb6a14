#include "agv/devices/io/memory_stream.hpp"

#include <algorithm>
#include <condition_variable>
#include <deque>
#include <mutex>

namespace agv::devices::io {

namespace {

struct Pipe {
  std::mutex mutex;
  std::condition_variable ready;
  std::deque<std::uint8_t> bytes;
  bool closed = false;
};

class MemoryStream final : public ByteStream {
 public:
  MemoryStream(std::shared_ptr<Pipe> in, std::shared_ptr<Pipe> out, std::string name)
      : in_(std::move(in)), out_(std::move(out)), name_(std::move(name)) {}
  ~MemoryStream() override { close(); }

  ReadResult readSome(std::span<std::uint8_t> out, std::chrono::milliseconds timeout) override {
    std::unique_lock lock(in_->mutex);
    if (!in_->ready.wait_for(lock, timeout, [&] { return !in_->bytes.empty() || in_->closed; })) {
      return {ReadStatus::Timeout, 0};
    }
    if (in_->bytes.empty()) return {ReadStatus::Closed, 0};
    const std::size_t n = std::min(out.size(), in_->bytes.size());
    std::copy_n(in_->bytes.begin(), n, out.begin());
    in_->bytes.erase(in_->bytes.begin(), in_->bytes.begin() + static_cast<std::ptrdiff_t>(n));
    return {ReadStatus::Ok, n};
  }

  void writeAll(std::span<const std::uint8_t> bytes, std::chrono::milliseconds) override {
    {
      std::lock_guard lock(out_->mutex);
      if (out_->closed) throw DeviceError(name_ + ": write on a closed stream");
      out_->bytes.insert(out_->bytes.end(), bytes.begin(), bytes.end());
    }
    out_->ready.notify_all();
  }

  void close() override {
    for (const auto& pipe : {in_, out_}) {
      {
        std::lock_guard lock(pipe->mutex);
        pipe->closed = true;
      }
      pipe->ready.notify_all();
    }
  }

  std::string describe() const override { return name_; }

 private:
  std::shared_ptr<Pipe> in_, out_;
  std::string name_;
};

}  // namespace

std::pair<std::unique_ptr<ByteStream>, std::unique_ptr<ByteStream>> makeMemoryPair() {
  auto a = std::make_shared<Pipe>(), b = std::make_shared<Pipe>();
  return {std::make_unique<MemoryStream>(a, b, "memory://a"), std::make_unique<MemoryStream>(b, a, "memory://b")};
}

}  // namespace agv::devices::io
