#include "agv/planner/scan_mapper.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace agv::planner {

ScanMapper::ScanMapper(const OccupancyGrid& static_map, const ScanMapperOptions& options)
    : options_(options),
      static_(static_map),
      base_(static_map),
      inflator_(options.inflation, static_map.resolution()),
      hit_stamp_(static_map.size(), 0),
      free_stamp_(static_map.size(), 0) {
  inflated_ = inflator_.inflate(base_);
}

template <typename Visit>
void ScanMapper::trace(double x0, double y0, double x1, double y1, Visit visit) const {
  // Continuous grid coordinates: u along columns, v along rows (rows grow downwards).
  const double res = base_.resolution();
  const Point2 o = base_.origin();
  const double h = base_.height();
  double u = (x0 - o.x) / res, v = h - (y0 - o.y) / res;
  const double u1 = (x1 - o.x) / res, v1 = h - (y1 - o.y) / res;
  int cx = static_cast<int>(std::floor(u)), cy = static_cast<int>(std::floor(v));
  const int ex = static_cast<int>(std::floor(u1)), ey = static_cast<int>(std::floor(v1));
  const double du = u1 - u, dv = v1 - v;
  const int sx = du > 0 ? 1 : -1, sy = dv > 0 ? 1 : -1;
  const double inf = std::numeric_limits<double>::infinity();
  const double tdx = du != 0 ? std::abs(1.0 / du) : inf;
  const double tdy = dv != 0 ? std::abs(1.0 / dv) : inf;
  double tx = du != 0 ? ((sx > 0 ? (cx + 1 - u) : (u - cx)) * tdx) : inf;
  double ty = dv != 0 ? ((sy > 0 ? (cy + 1 - v) : (v - cy)) * tdy) : inf;
  const int max_steps = std::abs(ex - cx) + std::abs(ey - cy) + 2;
  for (int step = 0; step <= max_steps; ++step) {
    const bool last = cx == ex && cy == ey;
    if (!visit(Cell{cx, cy}, last) || last) return;
    if (tx < ty) {
      tx += tdx;
      cx += sx;
    } else {
      ty += tdy;
      cy += sy;
    }
  }
}

std::vector<CellChange> ScanMapper::integrate(const Pose2& pose, std::span<const float> ranges, double angle_min,
                                              double angle_inc) {
  if (++scan_ == 0) {
    std::fill(hit_stamp_.begin(), hit_stamp_.end(), 0);
    std::fill(free_stamp_.begin(), free_stamp_.end(), 0);
    scan_ = 1;
  }
  const double c = std::cos(pose.theta), s = std::sin(pose.theta);
  const double sx = pose.x + c * options_.mount_x_m - s * options_.mount_y_m;
  const double sy = pose.y + s * options_.mount_x_m + c * options_.mount_y_m;
  const double yaw = pose.theta + options_.mount_yaw_rad;
  std::vector<std::size_t> hits, frees;
  for (std::size_t i = 0; i < ranges.size(); ++i) {
    const float r = ranges[i];
    const bool echo = std::isfinite(r) && r >= options_.min_range_m && r <= options_.max_range_m;
    if (std::isfinite(r) && r < options_.min_range_m) continue;
    const double length = echo ? r : options_.max_range_m;
    const double a = yaw + angle_min + static_cast<double>(i) * angle_inc;
    const double ex = sx + length * std::cos(a), ey = sy + length * std::sin(a);
    trace(sx, sy, ex, ey, [&](Cell cell, bool last) {
      if (!base_.inBounds(cell)) return false;  // left the map
      const std::size_t idx = base_.index(cell);
      if (last && echo) {
        if (hit_stamp_[idx] != scan_) {
          hit_stamp_[idx] = scan_;
          hits.push_back(idx);
        }
        return false;
      }
      if (free_stamp_[idx] != scan_) {
        free_stamp_[idx] = scan_;
        frees.push_back(idx);
      }
      return true;
    });
  }
  CellBox changed;
  std::size_t count = 0;
  auto set = [&](std::size_t idx, std::uint8_t cost) {
    if (base_.costs()[idx] == cost) return;
    base_.costs()[idx] = cost;
    changed.include(base_.cellAt(idx));
    ++count;
  };
  for (std::size_t idx : frees) {
    if (hit_stamp_[idx] == scan_) continue;  // a hit in this scan wins
    if (static_.costs()[idx] == kLethalCost) continue;  // the static map stays
    set(idx, static_.costs()[idx] == kUnknownCost ? kFreeCost : static_.costs()[idx]);
  }
  for (std::size_t idx : hits) set(idx, kLethalCost);
  last_changed_ = count;
  if (count == 0) return {};
  return inflator_.update(base_, changed, inflated_);
}

}  // namespace agv::planner
