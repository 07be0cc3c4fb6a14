#pragma once

#include <cstddef>
#include <cstdint>
#include <optional>
#include <vector>

namespace agv::planner {

/// A grid cell: x is the column, y the row (row 0 is the first row of a map file).
struct Cell {
  int x = 0;
  int y = 0;
  friend bool operator==(const Cell&, const Cell&) = default;
};

/// Cost bytes with the ROS costmap meaning.
inline constexpr std::uint8_t kFreeCost = 0;
inline constexpr std::uint8_t kMaxGradedCost = 252;
inline constexpr std::uint8_t kInscribedCost = 253;
inline constexpr std::uint8_t kLethalCost = 254;
inline constexpr std::uint8_t kUnknownCost = 255;

/// A cell and its new cost, as reported to planners and produced by map updates.
struct CellChange {
  Cell cell;
  std::uint8_t cost = kFreeCost;
};

/// A point in the map frame, metres.
struct Point2 {
  double x = 0.0;
  double y = 0.0;
  friend bool operator==(const Point2&, const Point2&) = default;
};

/// Cell-aligned rectangle [x0, x1) x [y0, y1). Empty when x0 >= x1 or y0 >= y1.
struct CellBox {
  int x0 = 0;
  int y0 = 0;
  int x1 = 0;
  int y1 = 0;
  bool empty() const { return x0 >= x1 || y0 >= y1; }
  std::size_t area() const {
    return empty() ? 0 : static_cast<std::size_t>(x1 - x0) * static_cast<std::size_t>(y1 - y0);
  }
  /// Grows the box to contain `c`.
  void include(Cell c);
  /// The box grown by `margin` cells on each side.
  CellBox grown(int margin) const { return {x0 - margin, y0 - margin, x1 + margin, y1 + margin}; }
  CellBox clipped(int width, int height) const;
};

/// A 2D grid of one cost byte per cell: the map the planners search.
///
/// Cell (x, y) is stored at index y * width + x. The world frame has +x along the columns and +y
/// along the rows *upwards*: world y grows as the row index decreases, so that a map file (row 0 at
/// the top) reads as seen from above. `origin` is the world position of the lower-left corner of
/// the cell at the last row, first column, as in ROS map_server.
class OccupancyGrid {
 public:
  OccupancyGrid() = default;
  OccupancyGrid(int width, int height, double resolution_m = 0.30, Point2 origin = {},
                std::uint8_t fill = kFreeCost);

  int width() const { return width_; }
  int height() const { return height_; }
  std::size_t size() const { return costs_.size(); }
  double resolution() const { return resolution_m_; }
  Point2 origin() const { return origin_; }
  void setOrigin(Point2 origin) { origin_ = origin; }
  void setResolution(double resolution_m) { resolution_m_ = resolution_m; }

  bool inBounds(Cell c) const { return c.x >= 0 && c.y >= 0 && c.x < width_ && c.y < height_; }
  std::size_t index(Cell c) const {
    return static_cast<std::size_t>(c.y) * static_cast<std::size_t>(width_) +
           static_cast<std::size_t>(c.x);
  }
  Cell cellAt(std::size_t index) const {
    return {static_cast<int>(index % static_cast<std::size_t>(width_)),
            static_cast<int>(index / static_cast<std::size_t>(width_))};
  }
  std::uint8_t cost(Cell c) const { return costs_[index(c)]; }
  void setCost(Cell c, std::uint8_t cost) { costs_[index(c)] = cost; }
  const std::vector<std::uint8_t>& costs() const { return costs_; }
  std::vector<std::uint8_t>& costs() { return costs_; }

  /// Water (Moving AI `W`): passable, but only from water, and water only from it. Most grids
  /// have none, and then no layer is kept.
  bool water(Cell c) const { return !water_.empty() && water_[index(c)] != 0; }
  void setWater(Cell c, bool water);
  bool hasWater() const { return !water_.empty(); }

  /// World coordinates of the centre of `c`.
  Point2 cellCenter(Cell c) const {  // inline: a planner's every path cell goes through it
    return {origin_.x + (c.x + 0.5) * resolution_m_, origin_.y + (height_ - 1 - c.y + 0.5) * resolution_m_};
  }
  /// The cell that contains world point `p`, or nothing if it lies outside the grid.
  std::optional<Cell> worldToCell(Point2 p) const;
  /// As worldToCell, but clamped to the grid; `p` outside gives the nearest border cell.
  Cell worldToCellClamped(Point2 p) const;

  friend bool operator==(const OccupancyGrid&, const OccupancyGrid&) = default;

 private:
  int width_ = 0;
  int height_ = 0;
  double resolution_m_ = 0.30;
  Point2 origin_{};
  std::vector<std::uint8_t> costs_;
  std::vector<std::uint8_t> water_;  ///< per cell 1 for water; empty: none
};

}  // namespace agv::planner
