#pragma once

// Runtime figures in bounded memory: a ring of the last N samples (percentiles, max and mean over
// that window) and lifetime count, max, mean and RMS, for figures a loop records for as long as
// the process lives (re-plan times, scan-to-command latency, tracking error).

#include <cstddef>
#include <cstdint>
#include <vector>

namespace agv::planner {

class RunningStats {
 public:
  static constexpr std::size_t kDefaultWindow = 4096;

  /// Keeps the last `window` samples (at least 1).
  explicit RunningStats(std::size_t window = kDefaultWindow);

  void add(double x);
  /// Forgets every sample and the lifetime figures.
  void clear();

  std::size_t window() const { return window_; }
  /// Samples in the window now: min(total(), window()).
  std::size_t count() const { return ring_.size(); }
  /// Samples added since construction or clear().
  std::uint64_t total() const { return total_; }
  bool empty() const { return total_ == 0; }
  /// The last sample added (0 when empty).
  double back() const;

  /// Over the window; 0 when empty. p50 is the median (the mean of the two middle samples for an
  /// even count); percentile(q) and p99 the nearest rank, the ceil(q n)-th smallest.
  double p50() const;
  double p99() const;
  double percentile(double q) const;
  double max() const;
  double mean() const;

  /// Over every sample since construction or clear(); 0 when empty.
  double lifetimeMax() const { return total_ == 0 ? 0.0 : lifetime_max_; }
  double lifetimeMean() const;
  double lifetimeRms() const;

  /// The window's samples, oldest first.
  std::vector<double> samples() const;
  /// The samples numbered `first` (0 = the first since clear()) onwards that the window still
  /// holds, oldest first: what a reader that has seen `first` samples has not seen yet.
  std::vector<double> since(std::uint64_t first) const;

 private:
  std::size_t window_;
  std::vector<double> ring_;
  std::size_t next_ = 0;  ///< where the next sample goes once the ring is full
  std::uint64_t total_ = 0;
  double lifetime_max_ = 0.0;
  double sum_ = 0.0, sum2_ = 0.0;
};

}  // namespace agv::planner
