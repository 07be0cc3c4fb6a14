#pragma once

#include <cstdint>
#include <span>
#include <vector>

#include "agv/planner/inflation.hpp"
#include "agv/planner/localization.hpp"
#include "agv/planner/occupancy_grid.hpp"

namespace agv::planner {

struct ScanMapperOptions {
  double max_range_m = 20.0;  ///< a beam without echo clears up to here
  double min_range_m = 0.05;  ///< closer echoes are ignored (the vehicle itself)
  /// Where the scanner sits on the vehicle (vehicle frame) and which way it looks.
  double mount_x_m = 0.0;
  double mount_y_m = 0.0;
  double mount_yaw_rad = 0.0;
  InflationOptions inflation;
  /// Cells of the map are split into this many sensing cells per side: beams mark and clear the
  /// finer grid, and a map cell is an obstacle if any of its sensing cells is. A beam passing the
  /// free half of a 30 cm cell then cannot erase the obstacle in its other half.
  int subdivision = 3;
  /// Evidence per sensing cell (log-odds in integer steps): a hit adds `hit_weight` (up to
  /// `max_evidence`), a pass takes one away (down to -`max_evidence`); the cell is an obstacle
  /// while its evidence is positive. An obstacle seen often thus survives stray passes (pose
  /// noise), and one that moved away is cleared after a few scans.
  int hit_weight = 3;
  int max_evidence = 12;
  /// An echo this close to an obstacle of the static map is taken for that obstacle (not marked).
  double static_snap_m = 0.08;
};

/// A rectangle of the map frame whose echoes are not obstacles of the map (another vehicle of
/// the fleet, which traffic control keeps apart): centre, heading, half sizes.
struct IgnoredBox {
  Pose2 centre;
  double half_length_m = 0.0, half_width_m = 0.0;
};

/// Adds what the laser scanner sees to the map the planner searches.
///
/// Each beam is traced through a sensing grid `subdivision` times finer than the map (an exact
/// cell traversal, Amanatides & Woo): the sensing cells it passes are free, the cell of its echo is lethal; a map cell is lethal when any of its sensing cells is. Obstacles of the static map are never cleared;
/// sensed obstacles are cleared again when beams pass through them, so an obstacle that moved away
/// stops blocking. Within one scan a hit wins over a pass, so beams grazing an obstacle's cell do
/// not erase it. The inflated cost grid is then updated for the changed region only, and the cells
/// whose inflated cost changed are returned, ready for Planner::updateCells. Not thread-safe.
class ScanMapper {
 public:
  ScanMapper(const OccupancyGrid& static_map, const ScanMapperOptions& options = {});

  /// Integrates one scan taken with the vehicle at `vehicle_pose`. Ranges in metres, angles in
  /// the scanner frame (x ahead, counter-clockwise); a non-finite range is a beam without echo.
  std::vector<CellChange> integrate(const Pose2& vehicle_pose, std::span<const float> ranges_m,
                                    double angle_min_rad, double angle_increment_rad);

  /// Forgets sensed obstacles not seen for more than `scans` scans that moved in: those sensed
  /// where the floor had been seen free before (a person who crossed the path, a trolley pushed
  /// in). An obstacle that moved away out of view then stops blocking a plan. Obstacles that were
  /// there when first seen (a wall, a rack, a box the map lacks) are kept, and so is the static
  /// map: a goal walled in stays walled in however long the vehicle looks elsewhere. Returns the
  /// cells whose inflated cost changed.
  std::vector<CellChange> forgetStale(std::uint32_t scans);

  /// Echoes inside these boxes are neither marked nor cleared: the beam up to them still clears
  /// what it passes. Replaces the boxes of the last call.
  void setIgnoredBoxes(std::vector<IgnoredBox> boxes) { ignored_ = std::move(boxes); }

  /// Obstacles known now: the static map plus what was sensed (lethal, free, unknown).
  const OccupancyGrid& obstacles() const { return base_; }
  /// The inflated cost grid the planner searches.
  const OccupancyGrid& costs() const { return inflated_; }
  /// Cells of the base layer the last scan changed.
  std::size_t lastChangedCells() const { return last_changed_; }
  const Inflator& inflator() const { return inflator_; }

 private:
  bool nearStatic(Point2 p) const;
  bool ignored(Point2 p) const;
  std::vector<IgnoredBox> ignored_;
  template <typename Visit>
  void trace(double x0, double y0, double x1, double y1, Visit visit) const;
  /// The map cost of `cell` from the static map and its sensing cells.
  std::uint8_t mapCost(Cell cell) const;

  ScanMapperOptions options_;
  int k_ = 1;
  OccupancyGrid static_;
  OccupancyGrid fine_;  ///< sensing grid: 0 free, 254 sensed obstacle, 255 not observed
  OccupancyGrid base_;
  OccupancyGrid inflated_;
  Inflator inflator_;
  std::vector<std::int8_t> evidence_;  ///< per sensing cell
  std::vector<std::uint32_t> hit_stamp_;
  std::vector<std::uint32_t> free_stamp_;
  std::vector<std::uint8_t> moved_in_;  ///< per sensing cell: once hit where it had been free
  std::uint32_t scan_ = 0;
  std::size_t last_changed_ = 0;
};

}  // namespace agv::planner
