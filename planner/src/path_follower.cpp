#include "agv/planner/path_follower.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>

namespace agv::planner {

namespace {

// (sqrt, not hypot: hypot's care for overflow costs several times more, and these are metres.)
double dist(Point2 a, Point2 b) { return std::sqrt((a.x - b.x) * (a.x - b.x) + (a.y - b.y) * (a.y - b.y)); }

/// Drops points that lie on the line of their neighbours.
std::vector<Point2> simplify(const std::vector<Point2>& in) {
  if (in.size() < 3) return in;
  std::vector<Point2> out{in.front()};
  for (std::size_t i = 1; i + 1 < in.size(); ++i) {
    const Point2 a = out.back(), b = in[i], c = in[i + 1];
    const double cross = (b.x - a.x) * (c.y - b.y) - (b.y - a.y) * (c.x - b.x);
    if (std::abs(cross) > 1e-9) out.push_back(b);
  }
  out.push_back(in.back());
  return out;
}

void sampleLine(Point2 a, Point2 b, double spacing, std::vector<Point2>& out) {
  const double len = dist(a, b);
  if (len < 1e-9) return;  // no zero-length segments: they have no direction
  const int n = std::max(1, static_cast<int>(std::ceil(len / spacing)));
  for (int k = 1; k <= n; ++k) {
    const double t = static_cast<double>(k) / n;
    out.push_back({a.x + t * (b.x - a.x), a.y + t * (b.y - a.y)});
  }
}

/// Signed curvature at each point of a sampled path (heading change over the mean neighbouring
/// segment length; 0 at the ends).
std::vector<double> pointCurvatures(const std::vector<Point2>& path) {
  std::vector<double> k(path.size(), 0.0);
  for (std::size_t i = 1; i + 1 < path.size(); ++i) {
    const Point2 a = path[i - 1], b = path[i], n = path[i + 1];
    const double ds = 0.5 * (dist(a, b) + dist(b, n));
    if (ds < 1e-9) continue;
    k[i] = wrapAngle(std::atan2(n.y - b.y, n.x - b.x) - std::atan2(b.y - a.y, b.x - a.x)) / ds;
  }
  return k;
}

}  // namespace

double maxCurvature(const std::vector<Point2>& path, double within_m) {
  const std::vector<double> k = pointCurvatures(path);
  double along = 0.0, worst = 0.0;
  for (std::size_t i = 1; i < path.size() && along <= within_m; ++i) {
    worst = std::max(worst, std::abs(k[i - 1]));
    along += dist(path[i - 1], path[i]);
  }
  return worst;
}

std::vector<Point2> blendInto(const Pose2& from, const std::vector<Point2>& path, double merge_m, double spacing) {
  // The joining point and the path's direction there.
  double along = 0.0;
  std::size_t j = 1;
  for (; j < path.size(); ++j) {
    const double seg = dist(path[j - 1], path[j]);
    if (along + seg >= merge_m) break;
    along += seg;
  }
  if (j >= path.size()) return {};
  const Point2 a = path[j - 1], b = path[j];
  const double seg = dist(a, b);
  const double t = seg > 0 ? (merge_m - along) / seg : 0.0;
  const Point2 p1{a.x + t * (b.x - a.x), a.y + t * (b.y - a.y)};
  const Point2 p0{from.x, from.y};
  const double chord = dist(p0, p1);
  if (chord < 1e-6) return {};
  // Tangent lengths of about the chord give a curve without loops for moderate turns.
  const Point2 m0{std::cos(from.theta) * chord, std::sin(from.theta) * chord};
  const Point2 m1{(b.x - a.x) / seg * chord, (b.y - a.y) / seg * chord};
  std::vector<Point2> out{p0};
  const int n = std::max(2, static_cast<int>(std::ceil(chord * 1.3 / spacing)));
  for (int i = 1; i < n; ++i) {
    const double u = static_cast<double>(i) / n, u2 = u * u, u3 = u2 * u;
    const double h00 = 2 * u3 - 3 * u2 + 1, h10 = u3 - 2 * u2 + u, h01 = -2 * u3 + 3 * u2, h11 = u3 - u2;
    out.push_back({h00 * p0.x + h10 * m0.x + h01 * p1.x + h11 * m1.x, h00 * p0.y + h10 * m0.y + h01 * p1.y + h11 * m1.y});
  }
  out.push_back(p1);
  for (std::size_t i = j; i < path.size(); ++i) {
    if (dist(path[i], out.back()) > 1e-6) out.push_back(path[i]);
  }
  return out;
}

std::vector<Point2> smoothPath(const std::vector<Point2>& cell_path, double radius, double spacing) {
  const std::vector<Point2> pts = simplify(cell_path);
  if (pts.size() < 2) return pts;
  std::vector<Point2> out{pts.front()};
  Point2 cursor = pts.front();
  for (std::size_t i = 1; i + 1 < pts.size(); ++i) {
    const Point2 a = pts[i - 1], b = pts[i], c = pts[i + 1];
    const double l1 = dist(a, b), l2 = dist(b, c);
    const double ux = (b.x - a.x) / l1, uy = (b.y - a.y) / l1;
    const double vx = (c.x - b.x) / l2, vy = (c.y - b.y) / l2;
    const double turn = std::acos(std::clamp(ux * vx + uy * vy, -1.0, 1.0));  // deflection angle
    // Tangent length for radius r: t = r * tan(turn / 2); at most half of each segment.
    const double tan_half = std::tan(turn / 2);
    const double t = std::min({radius * tan_half, 0.5 * l1, 0.5 * l2});
    const double r = tan_half > 1e-9 ? t / tan_half : 0.0;
    const Point2 p1{b.x - ux * t, b.y - uy * t}, p2{b.x + vx * t, b.y + vy * t};
    sampleLine(cursor, p1, spacing, out);
    if (r > 1e-6) {
      // The arc from p1 to p2 about the centre at distance r, on the inside of the turn.
      const double side = (ux * vy - uy * vx) > 0 ? 1.0 : -1.0;
      const Point2 centre{p1.x - side * uy * r, p1.y + side * ux * r};
      const double a0 = std::atan2(p1.y - centre.y, p1.x - centre.x);
      const int n = std::max(1, static_cast<int>(std::ceil(turn * r / spacing)));
      for (int k = 1; k <= n; ++k) {
        const double angle = a0 + side * turn * k / n;
        out.push_back({centre.x + r * std::cos(angle), centre.y + r * std::sin(angle)});
      }
    }
    cursor = p2;
  }
  sampleLine(cursor, pts.back(), spacing, out);
  out.back() = pts.back();
  return out;
}

PathProjection projectOnPath(const std::vector<Point2>& path, Point2 p, std::size_t hint, std::size_t window) {
  PathProjection best{std::numeric_limits<double>::infinity(), 0.0, 0};
  if (path.empty()) return best;
  if (path.size() == 1) return {dist(path[0], p), 0.0, 0};
  const std::size_t first = window == 0 ? 0 : (hint > window ? hint - window : 0);
  const std::size_t last = window == 0 ? path.size() - 1 : std::min(path.size() - 1, hint + window);
  double along = 0.0;
  for (std::size_t i = 0; i < first; ++i) along += dist(path[i], path[i + 1]);
  // Squared distances compared; the square roots taken for the nearest segment only.
  double best_d2 = std::numeric_limits<double>::infinity(), best_t = 0.0, best_len = 0.0, best_along = 0.0;
  for (std::size_t i = first; i < last; ++i) {
    const Point2 a = path[i], b = path[i + 1];
    const double ex = b.x - a.x, ey = b.y - a.y, len2 = ex * ex + ey * ey;
    double t = 0.0;
    if (len2 > 0) t = std::clamp(((p.x - a.x) * ex + (p.y - a.y) * ey) / len2, 0.0, 1.0);
    const double qx = a.x + t * ex - p.x, qy = a.y + t * ey - p.y, d2 = qx * qx + qy * qy;
    const double len = std::sqrt(len2);
    if (d2 < best_d2) {
      best_d2 = d2;
      best_t = t;
      best_len = len;
      best_along = along;
      best.segment = i;
    }
    along += len;
  }
  if (best_d2 < std::numeric_limits<double>::infinity()) {
    best.distance_m = std::sqrt(best_d2);
    best.along_m = best_along + best_t * best_len;
  }
  return best;
}

PathFollower::PathFollower(const FollowerOptions& options) : options_(options) {}

void PathFollower::setPath(std::vector<Point2> path, std::optional<double> goal_heading) {
  goal_heading_ = goal_heading;
  final_turn_ = false;
  approaches_ = 0;
  replacePath(std::move(path));
}

void PathFollower::replacePath(std::vector<Point2> path) {
  // Repeated points make zero-length segments, which have no direction: dropped.
  path_.clear();
  for (const Point2& p : path) {
    if (path_.empty() || dist(path_.back(), p) > 1e-9) path_.push_back(p);
  }
  along_.assign(path_.size(), 0.0);
  for (std::size_t i = 1; i < path_.size(); ++i) along_[i] = along_[i - 1] + dist(path_[i - 1], path_[i]);
  curvature_ = pointCurvatures(path_);
  progress_ = 0;
  final_turn_ = false;
  // (A turn on the spot under way goes on, towards the new path.)
  braking_ = false;
}

DriveCommand PathFollower::finish(double v, double omega, const Pose2& pose, double dt,
                                  std::optional<double> curvature) {
  // Acceleration limits; on the path the turn rate follows the curvature at the speed reached.
  const double dv_max = (std::abs(v) > std::abs(speed_) ? options_.max_accel_m_s2 : options_.max_decel_m_s2) * dt;
  speed_ += std::clamp(v - speed_, -dv_max, dv_max);
  if (curvature) {
    omega_ = speed_ * *curvature;
  } else {
    const double dw_max = 3.0 * options_.max_yaw_rate_rad_s * dt;
    omega_ += std::clamp(omega - omega_, -dw_max, dw_max);
  }
  omega_ = std::clamp(omega_, -options_.max_yaw_rate_rad_s, options_.max_yaw_rate_rad_s);
  DriveCommand c;
  c.v_m_s = speed_;
  c.omega_rad_s = omega_;
  c.left_m_s = speed_ - omega_ * options_.wheel_base_m / 2;
  c.right_m_s = speed_ + omega_ * options_.wheel_base_m / 2;
  if (!path_.empty()) c.cross_track_m = projectOnPath(path_, {pose.x, pose.y}, progress_, 40).distance_m;
  return c;
}

Point2 PathFollower::projectionPoint(const PathProjection& proj) const {
  const std::size_t i = std::min(proj.segment, path_.size() - 2);
  const double seg = along_[i + 1] - along_[i];
  const double t = seg > 0 ? std::clamp((proj.along_m - along_[i]) / seg, 0.0, 1.0) : 0.0;
  return {path_[i].x + t * (path_[i + 1].x - path_[i].x), path_[i].y + t * (path_[i + 1].y - path_[i].y)};
}

DriveCommand PathFollower::update(const Pose2& pose, double dt, double obstacle_ahead_m, bool may_turn) {
  if (path_.empty()) return finish(0.0, 0.0, pose, dt);
  const Point2 here{pose.x, pose.y};
  const PathProjection proj = projectOnPath(path_, here, progress_, 40);
  progress_ = proj.segment;
  const double remaining = along_.back() - proj.along_m;
  const double to_goal = dist(here, path_.back());

  // At the end of the path but beside the goal (an offset the path's end did not take out): it
  // would creep on past the end for good. It stops and approaches the goal straight from here,
  // a few times; then it says so.
  if (!final_turn_ && remaining < options_.goal_tolerance_m && to_goal >= options_.goal_tolerance_m * 2) {
    speed_ = 0.0;
    omega_ = 0.0;
    if (approaches_ >= 3) {
      DriveCommand c = finish(0.0, 0.0, pose, dt);
      c.goal_missed = true;
      return c;
    }
    ++approaches_;
    std::vector<Point2> approach{here};
    sampleLine(here, path_.back(), 0.05, approach);
    const auto heading = goal_heading_;
    const int approaches = approaches_;
    replacePath(std::move(approach));
    goal_heading_ = heading;
    approaches_ = approaches;
    return finish(0.0, 0.0, pose, dt);
  }
  // At the goal: turn to the goal heading, then report arrival.
  if (final_turn_ || (remaining < options_.goal_tolerance_m && to_goal < options_.goal_tolerance_m * 2)) {
    final_turn_ = true;
    speed_ = std::min(speed_, 0.05);
    const double err = goal_heading_ ? wrapAngle(*goal_heading_ - pose.theta) : 0.0;
    if (std::abs(err) <= options_.heading_tolerance_rad) {
      speed_ = 0.0;
      omega_ = 0.0;
      DriveCommand c = finish(0.0, 0.0, pose, dt);
      c.arrived = true;
      return c;
    }
    return finish(0.0, std::clamp(2.0 * err, -options_.max_yaw_rate_rad_s, options_.max_yaw_rate_rad_s), pose, dt);
  }

  // Lookahead point along the path (for the heading towards it).
  const double lookahead = std::max(options_.lookahead_min_m, options_.lookahead_time_s * std::abs(speed_));
  const double target_along = std::min(along_.back(), proj.along_m + lookahead);
  std::size_t k = proj.segment;
  while (k + 1 < path_.size() && along_[k + 1] < target_along) ++k;
  Point2 target = path_.back();
  if (k + 1 < path_.size()) {
    const double seg = along_[k + 1] - along_[k];
    const double t = seg > 0 ? (target_along - along_[k]) / seg : 0.0;
    target = {path_[k].x + t * (path_[k + 1].x - path_[k].x), path_[k].y + t * (path_[k + 1].y - path_[k].y)};
  }
  const double dx = target.x - pose.x, dy = target.y - pose.y;
  const double c = std::cos(pose.theta), s = std::sin(pose.theta);
  const double heading_err = std::atan2(-s * dx + c * dy, c * dx + s * dy);  // to the lookahead point

  // The path at the vehicle: its direction, the signed offset (left of the path positive) and
  // the heading error.
  const std::size_t i0 = std::min(proj.segment, path_.size() - 2);
  const Point2 s0 = path_[i0], s1 = path_[i0 + 1];
  // The direction changes at the points of a sampled curve: interpolated between the mean
  // directions at the segment's two ends, so that it turns smoothly along an arc.
  const double h = std::atan2(s1.y - s0.y, s1.x - s0.x);
  const double seg_len = dist(s0, s1);
  const double u = seg_len > 0 ? std::clamp((proj.along_m - along_[i0]) / seg_len, 0.0, 1.0) : 0.0;
  const double psi = h + 0.5 * seg_len * (u * curvature_[i0 + 1] - (1.0 - u) * curvature_[i0]);
  const double offset = -std::sin(psi) * (pose.x - s0.x) + std::cos(psi) * (pose.y - s0.y);
  const double theta_err = wrapAngle(pose.theta - psi);

  // Standing and far off the path's direction (a new path, one behind us): turn on the spot
  // first, until nearly aligned.
  // Something inside the circle the footprint sweeps (`may_turn` false): it waits for it to go,
  // for a while, then turns all the same (a wall close by does not go away).
  // From a standstill even a small error is turned away first: driving it off makes an offset.
  const double turn_above = speed_ < 0.02 ? std::min(0.1, options_.rotate_in_place_rad) : options_.rotate_in_place_rad;
  // Short paths too: a re-plan beside the goal can leave a few decimetres that start behind the
  // vehicle, which the tracking law would drive off in a loop.
  if (speed_ < 0.1 && (turning_ || std::abs(theta_err) > turn_above) && remaining > options_.goal_tolerance_m) {
    turning_ = std::abs(theta_err) > 0.04;
    if (turning_) {
      speed_ = 0.0;
      if (!may_turn && turn_wait_s_ < options_.turn_wait_s) {
        turn_wait_s_ += dt;
        omega_ = 0.0;
        return finish(0.0, 0.0, pose, dt);
      }
      return finish(0.0, std::clamp(-2.5 * theta_err, -options_.max_yaw_rate_rad_s, options_.max_yaw_rate_rad_s), pose,
                    dt);
    }
  }
  turning_ = false;
  turn_wait_s_ = 0.0;

  // Standing, aligned, but off the path (it came to rest beside it, or the wheels ran on while
  // the path was made): set off along a curve from where it stands into the path (half a metre
  // on, or four times the offset), rather than drive the offset out on the way.
  const double merge_m = std::max(0.5, 4.0 * proj.distance_m);
  if (std::abs(speed_) < 0.02 && proj.distance_m > options_.rejoin_above_m && remaining > 2.0 * merge_m) {
    std::vector<Point2> rest{projectionPoint(proj)};
    for (std::size_t i = proj.segment + 1; i < path_.size(); ++i) rest.push_back(path_[i]);
    std::vector<Point2> joined = blendInto(pose, rest, merge_m, 0.05);
    if (!joined.empty()) {
      replacePath(std::move(joined));
      return update(pose, dt, obstacle_ahead_m, may_turn);
    }
  }

  // The tracking law: the curvature of the path a little ahead (the command takes effect one
  // step later) fed forward, corrected for the offset and the heading error.
  const double preview = proj.along_m + std::abs(speed_) * dt;
  std::size_t kp = proj.segment;
  while (kp + 2 < path_.size() && along_[kp + 1] < preview) ++kp;
  const double kseg = along_[kp + 1] - along_[kp];
  const double ku = kseg > 0 ? std::clamp((preview - along_[kp]) / kseg, 0.0, 1.0) : 0.0;
  const double k_ref = (1.0 - ku) * curvature_[kp] + ku * curvature_[kp + 1];
  const double curvature = k_ref * std::cos(theta_err) / std::max(0.5, 1.0 - k_ref * offset) -
                           options_.k_lateral * offset - options_.k_heading * std::sin(theta_err);

  // Speed profile: the limit, curves ahead, the stop at the goal, obstacles ahead.
  double v = std::min(options_.max_speed_m_s, speed_limit_);
  for (std::size_t i = proj.segment + 1; i + 1 < path_.size() && along_[i] < proj.along_m + 1.5; ++i) {
    const Point2 a = path_[i - 1], b = path_[i], n = path_[i + 1];
    const double h1 = std::atan2(b.y - a.y, b.x - a.x), h2 = std::atan2(n.y - b.y, n.x - b.x);
    const double ds = 0.5 * (dist(a, b) + dist(b, n));
    if (ds > 1e-6) {
      const double k_here = std::abs(wrapAngle(h2 - h1)) / ds;
      // Brake in time for the curvature at that distance (a point's curvature holds from the
      // point before it).
      const double d_ahead = std::max(0.0, along_[i - 1] - proj.along_m);
      // Slow enough for the lateral acceleration and the yaw rate there (with a margin for the
      // feedback on top of the path's own curvature).
      const double v_curve = std::min(std::sqrt(options_.max_lateral_accel_m_s2 / std::max(k_here, 1e-6)),
                                      0.85 * options_.max_yaw_rate_rad_s / std::max(k_here, 1e-6));
      v = std::min(v, std::sqrt(v_curve * v_curve + 2.0 * options_.max_decel_m_s2 * d_ahead));
    }
  }
  v = std::min(v, std::sqrt(options_.max_lateral_accel_m_s2 / std::max(std::abs(curvature), 1e-6)));
  v = std::min(v, std::sqrt(2.0 * options_.max_decel_m_s2 * std::max(0.0, remaining)) + 0.02);
  if (std::isfinite(stop_ahead_m_)) v = std::min(v, std::sqrt(2.0 * options_.max_decel_m_s2 * std::max(0.0, stop_ahead_m_ - 0.02)));
  if (braking_) v = 0.0;
  if (obstacle_ahead_m < options_.stop_distance_m) {
    speed_ = 0.0;  // emergency stop: at once
    omega_ = 0.0;
    // Standing, the vehicle may still turn on the spot towards a path that leads away from the
    // obstacle (else a path that bends away right in front of it would hold it there for good).
    const bool turn = may_turn && std::abs(heading_err) > 0.2;
    DriveCommand stop = finish(0.0, turn ? std::clamp(2.0 * heading_err, -options_.max_yaw_rate_rad_s, options_.max_yaw_rate_rad_s) : 0.0, pose, dt);
    stop.emergency_stop = true;
    return stop;
  }
  if (obstacle_ahead_m < options_.slow_distance_m) {
    const double room = obstacle_ahead_m - options_.stop_distance_m;
    v = std::min(v, std::sqrt(2.0 * options_.max_decel_m_s2 * std::max(0.0, room)));
  }
  if (options_.max_yaw_rate_rad_s > 0 && std::abs(curvature) > 1e-9) {
    v = std::min(v, options_.max_yaw_rate_rad_s / std::abs(curvature));
  }
  return finish(v, 0.0, pose, dt, curvature);
}

}  // namespace agv::planner
