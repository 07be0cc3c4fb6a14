#pragma once

#include <limits>
#include <optional>
#include <string>
#include <vector>

#include "agv/planner/localization.hpp"
#include "agv/planner/occupancy_grid.hpp"

namespace agv::planner {

/// Turns a grid path (cell centres) into a path a vehicle can drive: collinear points dropped,
/// corners rounded with arcs of up to `corner_radius_m` (less where segments are short), sampled
/// every `spacing_m`. The first and last points are kept exactly.
std::vector<Point2> smoothPath(const std::vector<Point2>& cell_path, double corner_radius_m = 0.5,
                               double spacing_m = 0.05);

/// Distance from `p` to the polyline, and the arc length of the closest point along it.
struct PathProjection {
  double distance_m = 0.0;
  double along_m = 0.0;
  std::size_t segment = 0;
};
PathProjection projectOnPath(const std::vector<Point2>& path, Point2 p, std::size_t hint = 0,
                             std::size_t window = 0);

/// A path that leaves `from` along its heading and joins `path` (smooth, starting near `from`)
/// tangentially `merge_m` along it: a cubic Hermite curve to the joining point, then the rest of
/// `path`. Empty when `path` is shorter than `merge_m`.
std::vector<Point2> blendInto(const Pose2& from, const std::vector<Point2>& path, double merge_m,
                              double spacing_m = 0.05);

/// The largest curvature (1/m) of a sampled path from heading changes between its segments,
/// over the first `within_m` of it.
double maxCurvature(const std::vector<Point2>& path, double within_m = 1e9);

struct FollowerOptions {
  double max_speed_m_s = 1.0;
  double max_accel_m_s2 = 0.5;
  double max_decel_m_s2 = 0.8;
  double max_yaw_rate_rad_s = 1.2;
  double max_lateral_accel_m_s2 = 0.6;  ///< slows down in curves: v <= sqrt(a / curvature)
  double lookahead_min_m = 0.3;
  double lookahead_time_s = 0.4;  ///< lookahead = max(min, v * time): used for the speed limit
  /// Feedback gains of the tracking law (curvature command = path curvature - k_lateral * offset
  /// - k_heading * sin(heading error)); in distance, not time, so they hold at every speed.
  double k_lateral = 4.0;   ///< 1/m^2
  double k_heading = 3.5;   ///< 1/m
  double goal_tolerance_m = 0.03;
  double heading_tolerance_rad = 0.05;
  /// Standing this far off the path or more, it sets off along a curve into the path (blendInto)
  /// instead of driving the offset out.
  double rejoin_above_m = 0.02;
  double rotate_in_place_rad = 0.25;  ///< slow with a heading error above this (standing: 0.1): turn on the spot first
  double turn_wait_s = 3.0;  ///< the longest wait for the sweep circle to clear before turning on the spot
  double slow_distance_m = 1.5;      ///< obstacles nearer than this ahead slow the vehicle
  double stop_distance_m = 0.4;      ///< ... and nearer than this stop it (emergency stop)
  double wheel_base_m = 0.5;
};

/// What the follower asks of the drive.
struct DriveCommand {
  double v_m_s = 0.0;
  double omega_rad_s = 0.0;
  double left_m_s = 0.0;
  double right_m_s = 0.0;
  bool arrived = false;         ///< at the goal within position and heading tolerance
  bool emergency_stop = false;  ///< an obstacle inside the stop distance ahead
  bool goal_missed = false;     ///< at the end of the path, beside the goal, after straight approaches
  double cross_track_m = 0.0;   ///< distance from the path now
};

/// A path follower with a speed profile: the path's own curvature fed forward plus feedback on
/// the offset and the heading error (a kinematic tracking law, in arc length), accelerating and
/// braking within limits, slowing before curves and near obstacles. Standing with the path far
/// off its heading, it turns on the spot first. It stops at the goal within tolerance and turns
/// to the goal heading there, and stops at once when an obstacle is inside the safety distance
/// ahead. Not thread-safe.
class PathFollower {
 public:
  explicit PathFollower(const FollowerOptions& options = {});

  /// A new path (already smooth); `goal_heading` is the heading wanted at the end, if any.
  void setPath(std::vector<Point2> path, std::optional<double> goal_heading = std::nullopt);
  /// Keeps the current speed but follows a re-planned path from here.
  void replacePath(std::vector<Point2> path);
  bool hasPath() const { return !path_.empty(); }
  const std::vector<Point2>& path() const { return path_; }

  /// One control step: the pose now, the time since the last step, and the free distance ahead
  /// along the direction of travel (from the scanner; infinity when clear). `may_turn`: nothing
  /// is within the circle the footprint sweeps when turning on the spot, so an emergency stop
  /// may still turn towards the path.
  DriveCommand update(const Pose2& pose, double dt_s, double obstacle_ahead_m, bool may_turn = false);
  void stop() { speed_ = 0.0; }
  /// A temporary cap below max_speed_m_s (e.g. while dead reckoning), reached within the
  /// deceleration limit; infinity lifts it.
  void setSpeedLimit(double v_m_s) { speed_limit_ = v_m_s; }
  /// A point not to pass, `m` ahead along the path (traffic control's limit): the speed is held
  /// to what brakes to a standstill there, without an emergency stop; infinity lifts it.
  void setStopAhead(double m) { stop_ahead_m_ = m; }
  /// Brakes to a standstill along the current path (within the deceleration limit); a new path
  /// ends it.
  void brake() { braking_ = true; }
  bool braking() const { return braking_; }
  /// The speed commanded last (m/s, forward).
  double speed() const { return speed_; }

 private:
  DriveCommand finish(double v, double omega, const Pose2& pose, double dt,
                      std::optional<double> curvature = std::nullopt);
  Point2 projectionPoint(const PathProjection& proj) const;  ///< the point `proj` is at

  FollowerOptions options_;
  std::vector<Point2> path_;
  std::vector<double> along_;  ///< arc length at each point
  std::vector<double> curvature_;  ///< signed curvature at each point (1/m)
  std::optional<double> goal_heading_;
  std::size_t progress_ = 0;  ///< segment index of the last projection
  double speed_ = 0.0;
  double speed_limit_ = std::numeric_limits<double>::infinity();
  double stop_ahead_m_ = std::numeric_limits<double>::infinity();
  double omega_ = 0.0;
  bool final_turn_ = false;
  bool turning_ = false;  ///< turning on the spot towards the path
  double turn_wait_s_ = 0.0;  ///< waited so far for the sweep circle to clear
  bool braking_ = false;
  int approaches_ = 0;  ///< straight approaches made to a goal the path's end missed
};

}  // namespace agv::planner
