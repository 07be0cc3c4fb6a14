#pragma once

// The vehicle's navigation checks against its grids and its last scan: the way ahead on the path
// being driven, the circle swept turning on the spot, the strip swept reversing, and a cell to
// leave by when the vehicle's own cell is blocked. Pure functions of their arguments (no devices,
// no clock), so that each is tested on a grid built in the test.

#include <cstddef>
#include <cstdint>
#include <optional>
#include <span>
#include <vector>

#include "agv/planner/localization.hpp"
#include "agv/planner/occupancy_grid.hpp"

namespace agv::planner {

/// The vehicle's rectangle about its reference point (the centre of the wheel axis).
struct Footprint {
  double half_length_m = 0.4;
  double half_width_m = 0.3;
};

/// One laser scan in the scanner's frame (+x forward), as the driver delivers it: range i at
/// angle_min_rad + i * angle_increment_rad; non-finite or non-positive ranges are no echo.
struct RangeScan {
  std::span<const float> ranges_m;
  double angle_min_rad = 0.0;
  double angle_increment_rad = 0.0;
};

/// The free distance ahead (m, from the scanner; infinity when clear): the nearest echo within
/// `horizon_m` in the corridor of half width `footprint.half_width_m + 0.02` that the vehicle
/// sweeps along `path` beyond its projection (so that a wall beside a bend ahead does not count),
/// and straight ahead within 0.2 m of the scanner (the bumper) whatever the path. With fewer than
/// two path points the corridor is straight ahead. The scanner sits `mount_x_m` ahead of `pose`.
double obstacleAheadM(const RangeScan& scan, const Pose2& pose, const std::vector<Point2>& path,
                      const Footprint& footprint, double mount_x_m, double horizon_m);

/// The radius of the circle the footprint sweeps turning on the spot: its half diagonal + 0.1 m.
double turnSweepRadiusM(const Footprint& footprint);

/// Nothing inside the turn sweep circle about `pose`: no echo of `scan` (scanner `mount_x_m`
/// ahead) and, behind the scanner's field of view, no lethal cell of `obstacles` whose square
/// comes within the radius. Cells off the grid do not count.
bool turnSweepClear(const RangeScan& scan, const OccupancyGrid& obstacles, const Pose2& pose,
                    const Footprint& footprint, double mount_x_m);

/// No lethal cell of `obstacles`, and none off the grid, in the strip the footprint sweeps
/// reversing `reverse_m` from `pose` (its width plus 0.05 m each side, sampled every 0.05 m).
bool rearClear(const OccupancyGrid& obstacles, const Pose2& pose, const Footprint& footprint,
               double reverse_m = 0.35);

/// The way ahead on the path being driven.
struct WayAhead {
  bool on_path = false;  ///< `at` within `on_path_m` of the path
  bool clear = false;    ///< on the path, and every point after its projection's segment below the cost
  /// On the path: the arc length from the start of the projection's segment to its first point
  /// at or above the cost (the whole rest when clear); 0 off the path.
  double blocked_ahead_m = 0.0;
};
/// Whether the vehicle at `at` may keep `path`: every path point after the segment it is on
/// lies on a cell of `costs` cheaper than `below_cost`. An empty path is never clear.
WayAhead wayAheadClear(const OccupancyGrid& costs, const std::vector<Point2>& path, Point2 at,
                       std::uint8_t below_cost, double on_path_m = 0.15);

/// Every `stride`-th point of `path` (from the first) on a cell of `costs` cheaper than
/// `below_cost`; a point off the grid fails. An empty path passes.
bool pathCellsBelow(const OccupancyGrid& costs, const std::vector<Point2>& path, std::uint8_t below_cost,
                    std::size_t stride = 1);

/// A cell to leave by when the vehicle's own cell `here` is inside an obstacle's zone: the
/// cheapest cell cheaper than kInscribedCost (and known) within `radius_cells` (a square) whose
/// centre lies within `max_bearing_rad` of the heading of `pose`, so that the vehicle leaves
/// forwards without turning first. Ties go to the first in row-major order from the top left.
/// Nothing when there is none.
std::optional<Cell> escapeCell(const OccupancyGrid& costs, Cell here, const Pose2& pose, int radius_cells = 2,
                               double max_bearing_rad = 0.6);

}  // namespace agv::planner
