#include "agv/server/auth.hpp"

#include <openssl/crypto.h>
#include <openssl/evp.h>
#include <openssl/rand.h>

#include <algorithm>
#include <array>
#include <stdexcept>

namespace agv::server {

int roleRank(const std::string& role) {
  if (role == "viewer") return 1;
  if (role == "operator") return 2;
  if (role == "admin") return 3;
  return 0;
}

namespace {

std::string hex(const unsigned char* p, std::size_t n) {
  static constexpr char digits[] = "0123456789abcdef";
  std::string out;
  out.reserve(n * 2);
  for (std::size_t i = 0; i < n; ++i) {
    out.push_back(digits[p[i] >> 4]);
    out.push_back(digits[p[i] & 15]);
  }
  return out;
}

}  // namespace

std::string sha256Hex(const std::string& text) {
  std::array<unsigned char, EVP_MAX_MD_SIZE> md{};
  unsigned int len = 0;
  if (EVP_Digest(text.data(), text.size(), md.data(), &len, EVP_sha256(), nullptr) != 1) {
    throw std::runtime_error("SHA-256 failed");
  }
  return hex(md.data(), len);
}

std::string newApiKey() {
  std::array<unsigned char, 20> bytes{};
  if (RAND_bytes(bytes.data(), static_cast<int>(bytes.size())) != 1) throw std::runtime_error("no random bytes for a key");
  return "agv_" + hex(bytes.data(), bytes.size());
}

void KeyRing::add(std::int64_t id, const std::string& name, const std::string& role, const std::string& hash_hex) {
  if (hash_hex.size() != 64 || hash_hex.find_first_not_of("0123456789abcdef") != std::string::npos) {
    throw std::invalid_argument("a key hash is 64 lowercase hex digits");
  }
  std::unique_lock lock(mutex_);
  entries_.erase(std::remove_if(entries_.begin(), entries_.end(), [&](const Entry& e) { return e.holder.id == id; }),
                 entries_.end());
  entries_.push_back({{id, name, role}, hash_hex});
}

void KeyRing::remove(std::int64_t id) {
  std::unique_lock lock(mutex_);
  entries_.erase(std::remove_if(entries_.begin(), entries_.end(), [&](const Entry& e) { return e.holder.id == id; }),
                 entries_.end());
}

std::optional<KeyRing::Holder> KeyRing::find(const std::string& secret) const {
  const std::string h = sha256Hex(secret);
  std::shared_lock lock(mutex_);
  const Entry* match = nullptr;
  for (const auto& e : entries_) {
    // Every entry compared, each in constant time.
    if (CRYPTO_memcmp(e.hash.data(), h.data(), h.size()) == 0) match = &e;
  }
  if (!match) return std::nullopt;
  return match->holder;
}

std::size_t KeyRing::size() const {
  std::shared_lock lock(mutex_);
  return entries_.size();
}

std::chrono::milliseconds AuthThrottle::refusedFor(const std::string& address, Clock::time_point now) {
  std::lock_guard lock(mutex_);
  const auto it = peers_.find(address);
  if (it == peers_.end() || it->second.refused_until <= now) return std::chrono::milliseconds(0);
  return std::chrono::ceil<std::chrono::milliseconds>(it->second.refused_until - now);
}

void AuthThrottle::failed(const std::string& address, Clock::time_point now) {
  std::lock_guard lock(mutex_);
  if (peers_.size() >= max_addresses_ && !peers_.count(address)) {
    // Forget the peers whose last window is oldest (and not refused now): the map stays bounded.
    for (auto it = peers_.begin(); it != peers_.end();) {
      if (it->second.refused_until <= now && now - it->second.window > std::chrono::seconds(1)) {
        it = peers_.erase(it);
      } else {
        ++it;
      }
    }
    if (peers_.size() >= max_addresses_) {
      // Still full (a flood of fresh addresses): one that is not refused goes; a refused one
      // only when nothing else is left.
      auto victim = std::find_if(peers_.begin(), peers_.end(), [&](const auto& p) { return p.second.refused_until <= now; });
      peers_.erase(victim != peers_.end() ? victim : peers_.begin());
    }
  }
  Peer& p = peers_[address];
  if (now - p.window >= std::chrono::seconds(1)) {
    p.window = now;
    p.failures = 0;
  }
  if (++p.failures > limit_) p.refused_until = now + penalty_;
}

}  // namespace agv::server
