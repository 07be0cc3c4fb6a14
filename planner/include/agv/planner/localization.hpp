#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <deque>
#include <optional>

namespace agv::planner {

/// A pose in the map frame: metres, radians counter-clockwise from +x.
struct Pose2 {
  double x = 0.0;
  double y = 0.0;
  double theta = 0.0;
};

/// Wraps an angle to (-pi, pi].
double wrapAngle(double a);

struct LocalizationOptions {
  double wheel_base_m = 0.5;
  /// Odometry noise: standard deviation per metre travelled by each wheel (slip), as a fraction.
  double wheel_noise_per_m = 0.02;
  /// NAV200 fix noise (standard deviations).
  double fix_sigma_m = 0.01;
  double fix_sigma_rad = 0.005;
  /// Fixes whose squared Mahalanobis distance exceeds this are rejected (chi-square, 3 dof, 99.9%).
  double outlier_gate = 16.27;
  /// This many fixes in a row rejected but agreeing among themselves (within
  /// `relocalize_agree_m` of each other) mean the filter is lost, not the fixes (the vehicle was
  /// moved while its devices were off, a restarted simulation): it starts again from the fix.
  int relocalize_after = 5;
  double relocalize_agree_m = 0.3;
  /// Without an accepted fix for this long the filter says it is dead reckoning.
  double fix_timeout_s = 0.5;
  /// Pose history kept for poseAt() (seconds).
  double history_s = 2.0;
};

/// Localization status for the operator and the controller.
struct LocalizationStatus {
  bool initialised = false;
  bool dead_reckoning = false;  ///< no accepted fix for longer than fix_timeout_s
  double time_since_fix_s = 0.0;
  std::uint64_t fixes_accepted = 0;
  std::uint64_t fixes_rejected = 0;  ///< outliers
  std::uint64_t relocalized = 0;     ///< times the filter started again from agreeing fixes it had rejected
  double position_sigma_m = 0.0;     ///< sqrt of the larger position variance
};

/// An extended Kalman filter over (x, y, theta) fusing differential-drive odometry (wheel
/// distances) with absolute fixes (NAV200), rejecting outliers by a Mahalanobis gate. It carries
/// on through fix dropouts on odometry alone and says so. Times are seconds on any monotonic clock
/// the caller chooses. Not thread-safe.
class Localization {
 public:
  explicit Localization(const LocalizationOptions& options = {});

  /// Starts at a known pose (or the first fix does it).
  void reset(const Pose2& pose, double time_s, double sigma_m = 0.05, double sigma_rad = 0.05);
  /// Odometry: the distances each wheel travelled since the last call.
  void predict(double left_m, double right_m, double time_s);
  /// An absolute fix. Returns false if it was rejected as an outlier (or the filter is not started
  /// and the fix started it: true).
  bool correct(const Pose2& fix, double time_s);

  const Pose2& pose() const { return pose_; }
  const Eigen::Matrix3d& covariance() const { return cov_; }
  LocalizationStatus status(double now_s) const;
  /// The pose at `time_s`, interpolated from the recent history (for scans stamped in the past);
  /// nothing if `time_s` is older than the history.
  std::optional<Pose2> poseAt(double time_s) const;

 private:
  void remember(double time_s);

  LocalizationOptions options_;
  bool initialised_ = false;
  Pose2 pose_;
  Eigen::Matrix3d cov_ = Eigen::Matrix3d::Identity();
  double last_fix_s_ = 0.0;
  double last_time_s_ = 0.0;
  std::uint64_t accepted_ = 0, rejected_ = 0, relocalized_ = 0;
  int rejected_in_row_ = 0;
  Pose2 last_rejected_{};
  std::deque<std::pair<double, Pose2>> history_;
};

}  // namespace agv::planner
