#include "agv/planner/path_join.hpp"

#include <algorithm>
#include <cmath>
#include <utility>

#include "agv/planner/clearance.hpp"
#include "agv/planner/path_follower.hpp"

namespace agv::planner {

std::vector<Point2> pathFromPose(const Pose2& from, const std::vector<Point2>& grid_path, Point2 goal, double skip_m,
                                 double corner_radius_m, double spacing_m) {
  std::vector<Point2> corners{{from.x, from.y}};
  for (std::size_t i = 1; i + 1 < grid_path.size(); ++i) {
    const auto& c = grid_path[i];
    if (corners.size() == 1 && std::hypot(c.x - from.x, c.y - from.y) < skip_m) continue;
    corners.push_back(c);
  }
  corners.push_back(goal);
  return smoothPath(corners, corner_radius_m, spacing_m);
}

JoinResult joinPath(const Pose2& from, double speed_m_s, std::vector<Point2> path, const OccupancyGrid& costs,
                    const JoinOptions& o) {
  const double v = speed_m_s;
  if (!(v > o.min_speed_m_s) || path.size() < 2) return {JoinKind::Direct, std::move(path), 0.0};
  const Point2 toward = path[std::min(path.size() - 1, o.toward_index)];
  const double dir = std::atan2(toward.y - from.y, toward.x - from.x);
  if (!(std::abs(wrapAngle(dir - from.theta)) > o.aligned_rad)) return {JoinKind::Direct, std::move(path), 0.0};
  const double k_max = std::min(o.max_yaw_rate_rad_s / v, 2.0 * o.max_lateral_accel_m_s2 / (v * v));
  for (double merge : o.merges_m) {
    auto candidate = blendInto(from, path, merge, o.spacing_m);
    if (candidate.empty() || maxCurvature(candidate, merge) > k_max) continue;
    if (pathCellsBelow(costs, candidate, o.below_cost, 2)) return {JoinKind::Blended, std::move(candidate), merge};
  }
  return {JoinKind::None, {}, 0.0};
}

}  // namespace agv::planner
