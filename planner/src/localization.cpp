#include "agv/planner/localization.hpp"

#include <Eigen/Dense>
#include <cmath>
#include <numbers>

namespace agv::planner {

double wrapAngle(double a) {
  a = std::remainder(a, 2.0 * std::numbers::pi);
  return a <= -std::numbers::pi ? a + 2.0 * std::numbers::pi : a;
}

Localization::Localization(const LocalizationOptions& options) : options_(options) {}

void Localization::reset(const Pose2& pose, double time_s, double sigma_m, double sigma_rad) {
  pose_ = {pose.x, pose.y, wrapAngle(pose.theta)};
  cov_ = Eigen::Vector3d(sigma_m * sigma_m, sigma_m * sigma_m, sigma_rad * sigma_rad).asDiagonal();
  initialised_ = true;
  last_fix_s_ = time_s;
  last_time_s_ = time_s;
  history_.clear();
  remember(time_s);
}

void Localization::remember(double time_s) {
  history_.emplace_back(time_s, pose_);
  while (history_.size() > 2 && history_.front().first < time_s - options_.history_s) history_.pop_front();
}

void Localization::predict(double left_m, double right_m, double time_s) {
  if (!initialised_) return;
  const double d = 0.5 * (left_m + right_m);
  const double dtheta = (right_m - left_m) / options_.wheel_base_m;
  const double mid = pose_.theta + 0.5 * dtheta;
  const double c = std::cos(mid), s = std::sin(mid);
  pose_.x += d * c;
  pose_.y += d * s;
  pose_.theta = wrapAngle(pose_.theta + dtheta);
  // Jacobians with respect to the state and to the wheel distances.
  Eigen::Matrix3d F = Eigen::Matrix3d::Identity();
  F(0, 2) = -d * s;
  F(1, 2) = d * c;
  Eigen::Matrix<double, 3, 2> W;
  const double b = options_.wheel_base_m;
  W << 0.5 * c + d * s / (2 * b), 0.5 * c - d * s / (2 * b),  //
      0.5 * s - d * c / (2 * b), 0.5 * s + d * c / (2 * b),   //
      -1.0 / b, 1.0 / b;
  const double k = options_.wheel_noise_per_m;
  Eigen::Matrix2d Q = Eigen::Vector2d(k * k * std::abs(left_m) + 1e-12, k * k * std::abs(right_m) + 1e-12).asDiagonal();
  cov_ = F * cov_ * F.transpose() + W * Q * W.transpose();
  last_time_s_ = time_s;
  remember(time_s);
}

bool Localization::correct(const Pose2& fix, double time_s) {
  if (!initialised_) {
    reset(fix, time_s, options_.fix_sigma_m, options_.fix_sigma_rad);
    ++accepted_;
    return true;
  }
  const Eigen::Vector3d innovation(fix.x - pose_.x, fix.y - pose_.y, wrapAngle(fix.theta - pose_.theta));
  const Eigen::Matrix3d R = Eigen::Vector3d(options_.fix_sigma_m * options_.fix_sigma_m,
                                            options_.fix_sigma_m * options_.fix_sigma_m,
                                            options_.fix_sigma_rad * options_.fix_sigma_rad)
                                .asDiagonal();
  const Eigen::Matrix3d S = cov_ + R;  // H = I
  const Eigen::Matrix3d S_inv = S.inverse();
  const double mahalanobis2 = innovation.dot(S_inv * innovation);
  if (!std::isfinite(mahalanobis2) || mahalanobis2 > options_.outlier_gate) {
    ++rejected_;
    // One outlier is dropped; a run of them that agree with each other is the truth and the
    // filter the one that is off: it starts again from the latest fix.
    const bool agrees = rejected_in_row_ > 0 &&
                        std::hypot(fix.x - last_rejected_.x, fix.y - last_rejected_.y) < options_.relocalize_agree_m;
    rejected_in_row_ = agrees ? rejected_in_row_ + 1 : 1;
    last_rejected_ = fix;
    if (options_.relocalize_after > 0 && rejected_in_row_ >= options_.relocalize_after) {
      reset(fix, time_s, options_.fix_sigma_m, options_.fix_sigma_rad);
      rejected_in_row_ = 0;
      ++relocalized_;
      ++accepted_;
      return true;
    }
    return false;
  }
  rejected_in_row_ = 0;
  const Eigen::Matrix3d K = cov_ * S_inv;
  const Eigen::Vector3d dx = K * innovation;
  pose_.x += dx(0);
  pose_.y += dx(1);
  pose_.theta = wrapAngle(pose_.theta + dx(2));
  const Eigen::Matrix3d I_K = Eigen::Matrix3d::Identity() - K;
  cov_ = I_K * cov_ * I_K.transpose() + K * R * K.transpose();  // Joseph form: stays symmetric PD
  last_fix_s_ = time_s;
  last_time_s_ = std::max(last_time_s_, time_s);
  ++accepted_;
  remember(time_s);
  return true;
}

LocalizationStatus Localization::status(double now_s) const {
  LocalizationStatus s;
  s.initialised = initialised_;
  s.time_since_fix_s = initialised_ ? now_s - last_fix_s_ : 0.0;
  s.dead_reckoning = initialised_ && s.time_since_fix_s > options_.fix_timeout_s;
  s.fixes_accepted = accepted_;
  s.fixes_rejected = rejected_;
  s.relocalized = relocalized_;
  s.position_sigma_m = std::sqrt(std::max(cov_(0, 0), cov_(1, 1)));
  return s;
}

std::optional<Pose2> Localization::poseAt(double time_s) const {
  if (history_.empty() || time_s < history_.front().first) return std::nullopt;
  if (time_s >= history_.back().first) return history_.back().second;
  for (std::size_t i = 1; i < history_.size(); ++i) {
    const auto& [t1, p1] = history_[i];
    if (t1 < time_s) continue;
    const auto& [t0, p0] = history_[i - 1];
    const double u = t1 > t0 ? (time_s - t0) / (t1 - t0) : 1.0;
    return Pose2{p0.x + u * (p1.x - p0.x), p0.y + u * (p1.y - p0.y), wrapAngle(p0.theta + u * wrapAngle(p1.theta - p0.theta))};
  }
  return history_.back().second;
}

}  // namespace agv::planner
