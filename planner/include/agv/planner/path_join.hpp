#pragma once

// Joining a re-planned path to the vehicle as it drives: the grid path turned into one that
// starts where the vehicle is, and, for a moving vehicle, a curve from its heading into the new
// path that it can drive at its speed and that keeps clear of obstacles.

#include <cstddef>
#include <cstdint>
#include <vector>

#include "agv/planner/localization.hpp"
#include "agv/planner/occupancy_grid.hpp"

namespace agv::planner {

/// The path to drive from `from` to `goal` along a planned grid path (cell centres, its first
/// point the start cell, its last the goal cell): the start cell and the goal cell replaced by
/// the vehicle's position and the goal itself, the corners within `skip_m` of the vehicle dropped
/// (a kink of up to half a cell right in front of it), then smoothed (smoothPath with
/// `corner_radius_m`, every `spacing_m`). Never empty: at least the vehicle and the goal.
std::vector<Point2> pathFromPose(const Pose2& from, const std::vector<Point2>& grid_path, Point2 goal, double skip_m,
                                 double corner_radius_m = 0.4, double spacing_m = 0.05);

struct JoinOptions {
  double max_yaw_rate_rad_s = 1.2;
  double max_lateral_accel_m_s2 = 0.6;
  double min_speed_m_s = 0.1;   ///< at or below: the vehicle may leave any way (no join)
  double aligned_rad = 0.08;    ///< the new path heads within this of the vehicle's heading: no join
  std::size_t toward_index = 6; ///< the new path's direction: towards this point of it (0.3 m at 0.05 m)
  std::vector<double> merges_m{0.5, 0.8, 1.2, 1.7};  ///< joining distances along the path, tried in turn
  double spacing_m = 0.05;
  std::uint8_t below_cost = kInscribedCost;  ///< every other point of the curve on a cell cheaper than this
};

enum class JoinKind {
  Direct,   ///< the new path as it is (standing or slow, or already heading its way)
  Blended,  ///< a curve from the heading into the new path `merge_m` along it
  None,     ///< no curve the vehicle can drive at its speed keeps clear: brake on the old path
};

struct JoinResult {
  JoinKind kind = JoinKind::Direct;
  std::vector<Point2> path;  ///< the path to drive (empty for None)
  double merge_m = 0.0;      ///< Blended: where along the new path the curve joins it
};

/// How a vehicle at `from`, driving at `speed_m_s`, takes `path` (smooth, starting at `from`):
/// as it is, joined by the first of the merges whose curve (blendInto) has a curvature within
/// min(max_yaw_rate / v, 2 max_lateral_accel / v^2) and every other point on a cell of `costs`
/// below `below_cost`, or not at all.
JoinResult joinPath(const Pose2& from, double speed_m_s, std::vector<Point2> path, const OccupancyGrid& costs,
                    const JoinOptions& options = {});

}  // namespace agv::planner
