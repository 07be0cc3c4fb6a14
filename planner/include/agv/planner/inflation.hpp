#pragma once

#include <cstdint>
#include <vector>

#include "agv/planner/occupancy_grid.hpp"

namespace agv::planner {

/// Parameters of the cost that grows near obstacles (nav2's inflation layer).
struct InflationOptions {
  double inscribed_radius_m = 0.30;  ///< within this distance of a lethal cell: inscribed (253)
  double inflation_radius_m = 1.20;  ///< beyond this distance: no added cost
  double cost_scaling_factor = 3.0;  ///< 1/m: cost = 252 * exp(-factor * (d - inscribed))
};

/// Turns a base grid (lethal obstacles, free and unknown cells, possibly graded costs) into the
/// cost grid the planner searches: every cell gets max(its own cost, a cost that decays with the
/// Euclidean distance to the nearest lethal cell), so the area near obstacles is darker (costlier),
/// as in the seed paper's Fig. 7. Unknown cells stay unknown unless within the inscribed radius.
/// Distances come from an exact Euclidean distance transform (Felzenszwalb & Huttenlocher).
class Inflator {
 public:
  Inflator(const InflationOptions& options, double resolution_m);

  /// Inflates the whole grid.
  OccupancyGrid inflate(const OccupancyGrid& base) const;

  /// After the base cells inside `changed` were edited, recomputes `inflated` where those edits can
  /// have an effect (the box grown by the inflation radius) and returns the cells whose inflated
  /// cost changed, with their new cost. Reads only the box grown by twice the radius and writes
  /// only the box grown by the radius: the work is proportional to the change, not to the map.
  std::vector<CellChange> update(const OccupancyGrid& base, CellBox changed,
                                 OccupancyGrid& inflated) const;

  /// Cost added at distance `distance_m` from the nearest lethal cell.
  std::uint8_t costAtDistance(double distance_m) const;
  /// The inflation radius in cells (rounded up).
  int radiusCells() const { return radius_cells_; }
  /// Cells written by the last update() (for tests and benchmarks).
  std::size_t lastCellsWritten() const { return last_written_; }
  std::size_t lastCellsRead() const { return last_read_; }

 private:
  /// Inflated cost of every cell in `write` (inside `window`), from the obstacles in `window`.
  void compute(const OccupancyGrid& base, CellBox window, CellBox write,
               std::vector<std::uint8_t>& out) const;
  std::uint8_t combine(std::uint8_t base_cost, std::uint8_t inflation) const;

  InflationOptions options_;
  double resolution_m_;
  int radius_cells_;
  /// Cost by squared distance in cells, for squared distances up to radius_cells_^2.
  std::vector<std::uint8_t> cost_by_sq_distance_;
  mutable std::size_t last_written_ = 0;
  mutable std::size_t last_read_ = 0;
};

}  // namespace agv::planner
