#include "agv/planner/running_stats.hpp"

#include <algorithm>
#include <cmath>

namespace agv::planner {

RunningStats::RunningStats(std::size_t window) : window_(std::max<std::size_t>(1, window)) {}

void RunningStats::add(double x) {
  if (ring_.size() < window_) {
    ring_.push_back(x);
  } else {
    ring_[next_] = x;
    next_ = (next_ + 1) % window_;
  }
  lifetime_max_ = total_ == 0 ? x : std::max(lifetime_max_, x);
  ++total_;
  sum_ += x;
  sum2_ += x * x;
}

void RunningStats::clear() {
  ring_.clear();
  next_ = 0;
  total_ = 0;
  lifetime_max_ = sum_ = sum2_ = 0.0;
}

double RunningStats::back() const {
  if (ring_.empty()) return 0.0;
  return ring_[(next_ + ring_.size() - 1) % ring_.size()];
}

double RunningStats::p50() const {
  if (ring_.empty()) return 0.0;
  std::vector<double> v = ring_;
  const std::size_t n = v.size();
  const auto mid = v.begin() + static_cast<std::ptrdiff_t>(n / 2);
  std::nth_element(v.begin(), mid, v.end());
  if (n % 2 == 1) return *mid;
  const double upper = *mid;
  const double lower = *std::max_element(v.begin(), mid);
  return 0.5 * (lower + upper);
}

double RunningStats::percentile(double q) const {
  if (ring_.empty()) return 0.0;
  std::vector<double> v = ring_;
  const std::size_t n = v.size();
  const auto k = static_cast<std::size_t>(std::ceil(std::clamp(q, 0.0, 1.0) * static_cast<double>(n)));
  const auto nth = v.begin() + static_cast<std::ptrdiff_t>(std::clamp<std::size_t>(k, 1, n) - 1);
  std::nth_element(v.begin(), nth, v.end());
  return *nth;
}

double RunningStats::p99() const { return percentile(0.99); }

double RunningStats::max() const { return ring_.empty() ? 0.0 : *std::max_element(ring_.begin(), ring_.end()); }

double RunningStats::mean() const {
  if (ring_.empty()) return 0.0;
  double sum = 0.0;
  for (double x : ring_) sum += x;
  return sum / static_cast<double>(ring_.size());
}

double RunningStats::lifetimeMean() const { return total_ == 0 ? 0.0 : sum_ / static_cast<double>(total_); }

double RunningStats::lifetimeRms() const { return total_ == 0 ? 0.0 : std::sqrt(sum2_ / static_cast<double>(total_)); }

std::vector<double> RunningStats::samples() const {
  std::vector<double> out;
  out.reserve(ring_.size());
  for (std::size_t i = 0; i < ring_.size(); ++i) out.push_back(ring_[(next_ + i) % ring_.size()]);
  return out;
}

std::vector<double> RunningStats::since(std::uint64_t first) const {
  // The window holds samples numbered total_ - count() .. total_ - 1.
  const std::uint64_t oldest = total_ - ring_.size();
  const std::uint64_t from = std::max(first, oldest);
  std::vector<double> out;
  for (std::uint64_t k = from; k < total_; ++k) {
    out.push_back(ring_[(next_ + static_cast<std::size_t>(k - oldest)) % ring_.size()]);
  }
  return out;
}

}  // namespace agv::planner
