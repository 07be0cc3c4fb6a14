#include "agv/planner/occupancy_grid.hpp"

#include <algorithm>
#include <cassert>
#include <cmath>

namespace agv::planner {

void CellBox::include(Cell c) {
  if (empty()) {
    *this = {c.x, c.y, c.x + 1, c.y + 1};
    return;
  }
  x0 = std::min(x0, c.x);
  y0 = std::min(y0, c.y);
  x1 = std::max(x1, c.x + 1);
  y1 = std::max(y1, c.y + 1);
}

CellBox CellBox::clipped(int width, int height) const {
  return {std::max(x0, 0), std::max(y0, 0), std::min(x1, width), std::min(y1, height)};
}

OccupancyGrid::OccupancyGrid(int width, int height, double resolution_m, Point2 origin,
                             std::uint8_t fill)
    : width_(width), height_(height), resolution_m_(resolution_m), origin_(origin) {
  assert(width >= 0 && height >= 0 && "grid dimensions must not be negative");
  assert(resolution_m > 0.0 && "resolution must be positive");
  costs_.assign(static_cast<std::size_t>(width) * static_cast<std::size_t>(height), fill);
}

void OccupancyGrid::setWater(Cell c, bool water) {
  if (water_.empty()) {
    if (!water) return;
    water_.assign(costs_.size(), 0);
  }
  water_[index(c)] = water ? 1 : 0;
}

std::optional<Cell> OccupancyGrid::worldToCell(Point2 p) const {
  const double fx = std::floor((p.x - origin_.x) / resolution_m_);
  const double fy = std::floor((p.y - origin_.y) / resolution_m_);
  if (!(fx >= 0.0 && fy >= 0.0 && fx < width_ && fy < height_)) return std::nullopt;
  return Cell{static_cast<int>(fx), height_ - 1 - static_cast<int>(fy)};
}

Cell OccupancyGrid::worldToCellClamped(Point2 p) const {
  double fx = std::floor((p.x - origin_.x) / resolution_m_);
  double fy = std::floor((p.y - origin_.y) / resolution_m_);
  if (std::isnan(fx)) fx = 0.0;
  if (std::isnan(fy)) fy = 0.0;
  fx = std::clamp(fx, 0.0, static_cast<double>(width_ - 1));
  fy = std::clamp(fy, 0.0, static_cast<double>(height_ - 1));
  return Cell{static_cast<int>(fx), height_ - 1 - static_cast<int>(fy)};
}

}  // namespace agv::planner
