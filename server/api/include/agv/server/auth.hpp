#pragma once

#include <chrono>
#include <cstdint>
#include <mutex>
#include <optional>
#include <shared_mutex>
#include <string>
#include <unordered_map>
#include <vector>

namespace agv::server {

/// Roles, weakest first: viewer < operator < admin.
int roleRank(const std::string& role);
/// SHA-256 of `text`, lowercase hex (how API keys are stored).
std::string sha256Hex(const std::string& text);
/// A new random API key: "agv_" and 40 hex digits (160 bits from the OS's generator).
std::string newApiKey();

/// The active API keys, held in memory by the hash of their secret (loaded from the database at
/// start, changed with it on create and revoke), so that a request is authenticated without
/// SQL or the database's lock. A presented key is hashed and compared with every active hash in
/// constant time (CRYPTO_memcmp, no early exit): the answer's timing says nothing of how close
/// a guess was. Thread-safe.
class KeyRing {
 public:
  struct Holder {
    std::int64_t id = 0;
    std::string name;
    std::string role;
  };
  /// Adds an active key by the hex SHA-256 of its secret (as the database keeps it).
  void add(std::int64_t id, const std::string& name, const std::string& role, const std::string& hash_hex);
  void remove(std::int64_t id);
  /// Whose key `secret` is, if it is active.
  std::optional<Holder> find(const std::string& secret) const;
  std::size_t size() const;

 private:
  struct Entry {
    Holder holder;
    std::string hash;  ///< SHA-256 of the secret, 64 lowercase hex digits
  };
  mutable std::shared_mutex mutex_;
  std::vector<Entry> entries_;
};

/// Failed authentications per peer address: more than `limit` within one second and the
/// address is refused (429) for `penalty`, valid key or not, so that guessing stays slow.
/// Bounded: at most `max_addresses` are remembered (the stalest are forgotten first).
class AuthThrottle {
 public:
  using Clock = std::chrono::steady_clock;
  explicit AuthThrottle(int limit = 20, std::chrono::milliseconds penalty = std::chrono::seconds(10),
                        std::size_t max_addresses = 10000)
      : limit_(limit), penalty_(penalty), max_addresses_(max_addresses) {}
  /// How long `address` is still refused (zero: not refused).
  std::chrono::milliseconds refusedFor(const std::string& address, Clock::time_point now = Clock::now());
  void failed(const std::string& address, Clock::time_point now = Clock::now());

 private:
  struct Peer {
    Clock::time_point window{};  ///< start of the current one-second window
    int failures = 0;
    Clock::time_point refused_until{};
  };
  int limit_;
  std::chrono::milliseconds penalty_;
  std::size_t max_addresses_;
  std::mutex mutex_;
  std::unordered_map<std::string, Peer> peers_;
};

}  // namespace agv::server
