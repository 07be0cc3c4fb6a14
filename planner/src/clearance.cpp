#include "agv/planner/clearance.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>

#include "agv/planner/path_follower.hpp"

namespace agv::planner {

double obstacleAheadM(const RangeScan& scan, const Pose2& pose, const std::vector<Point2>& path,
                      const Footprint& footprint, double mount_x_m, double horizon_m) {
  const double half = footprint.half_width_m + 0.02;
  const double mount = mount_x_m;
  const double c = std::cos(pose.theta), s = std::sin(pose.theta);
  constexpr std::size_t kWindow = 80, kChunk = 8;
  const PathProjection here = path.size() >= 2 ? projectOnPath(path, {pose.x, pose.y}) : PathProjection{};
  // The segments an echo is projected on (80 either side of the vehicle's), in chunks of 8 with
  // their bounding boxes grown by the half width: an echo outside every box is farther than that
  // from all of them, so not in the corridor, and is not projected at all (most echoes: walls to
  // the side).
  struct Box {
    double x0, y0, x1, y1;
  };
  std::array<Box, 2 * kWindow / kChunk + 1> boxes;
  std::size_t box_count = 0;
  if (path.size() >= 2) {
    const std::size_t first = here.segment > kWindow ? here.segment - kWindow : 0;
    const std::size_t last = std::min(path.size() - 1, here.segment + kWindow);
    for (std::size_t i = first; i < last && box_count < boxes.size(); i += kChunk) {
      Box b{path[i].x, path[i].y, path[i].x, path[i].y};
      for (std::size_t j = i + 1; j <= std::min(last, i + kChunk); ++j) {
        b = {std::min(b.x0, path[j].x), std::min(b.y0, path[j].y), std::max(b.x1, path[j].x), std::max(b.y1, path[j].y)};
      }
      boxes[box_count++] = {b.x0 - half, b.y0 - half, b.x1 + half, b.y1 + half};
    }
  }
  double nearest = std::numeric_limits<double>::infinity();
  for (std::size_t i = 0; i < scan.ranges_m.size(); ++i) {
    const double r = scan.ranges_m[i];
    if (!std::isfinite(r) || r <= 0.0 || r > horizon_m) continue;
    const double a = scan.angle_min_rad + static_cast<double>(i) * scan.angle_increment_rad;
    const double x = r * std::cos(a), y = r * std::sin(a);  // scanner frame
    if (x > 0 && std::abs(y) < half && x < 0.2) nearest = std::min(nearest, x);
    if (path.size() < 2) {
      if (x > 0 && std::abs(y) < half) nearest = std::min(nearest, x);
      continue;
    }
    const Point2 w{pose.x + c * (x + mount) - s * y, pose.y + s * (x + mount) + c * y};
    const bool near_path = std::any_of(boxes.begin(), boxes.begin() + static_cast<std::ptrdiff_t>(box_count), [&](const Box& b) {
      return w.x >= b.x0 && w.x <= b.x1 && w.y >= b.y0 && w.y <= b.y1;
    });
    if (!near_path) continue;
    const PathProjection p = projectOnPath(path, w, here.segment, kWindow);
    if (p.distance_m < half && p.along_m > here.along_m) nearest = std::min(nearest, std::max(0.0, p.along_m - here.along_m - mount));
  }
  return nearest;
}

double turnSweepRadiusM(const Footprint& footprint) {
  return std::hypot(footprint.half_length_m, footprint.half_width_m) + 0.1;
}

bool turnSweepClear(const RangeScan& scan, const OccupancyGrid& g, const Pose2& p, const Footprint& footprint,
                    double mount_x_m) {
  const double radius = turnSweepRadiusM(footprint);
  const double mount = mount_x_m;
  for (std::size_t i = 0; i < scan.ranges_m.size(); ++i) {
    const double r = scan.ranges_m[i];
    if (!std::isfinite(r) || r <= 0.0 || r > radius + mount) continue;
    const double a = scan.angle_min_rad + static_cast<double>(i) * scan.angle_increment_rad;
    if (std::hypot(mount + r * std::cos(a), r * std::sin(a)) < radius) return false;
  }
  // Behind the scanner's field of view: the map (static obstacles and what was sensed before).
  if (g.width() <= 0 || g.height() <= 0) return true;
  const int n = static_cast<int>(std::ceil(radius / g.resolution())) + 1;
  const auto centre = g.worldToCellClamped({p.x, p.y});
  const double half = g.resolution() / 2;
  for (int dy = -n; dy <= n; ++dy) {
    for (int dx = -n; dx <= n; ++dx) {
      const Cell c{centre.x + dx, centre.y + dy};
      if (!g.inBounds(c) || g.cost(c) != kLethalCost) continue;
      const Point2 m = g.cellCenter(c);
      const double ex = std::max(0.0, std::abs(m.x - p.x) - half), ey = std::max(0.0, std::abs(m.y - p.y) - half);
      if (std::hypot(ex, ey) < radius) return false;
    }
  }
  return true;
}

bool rearClear(const OccupancyGrid& g, const Pose2& p, const Footprint& footprint, double reverse_m) {
  const double c = std::cos(p.theta), s = std::sin(p.theta);
  const double hl = footprint.half_length_m, hw = footprint.half_width_m;
  for (double bx = -hl - reverse_m; bx <= -hl + 1e-9; bx += 0.05) {
    for (double by = -hw - 0.05; by <= hw + 0.05 + 1e-9; by += 0.05) {
      const auto cell = g.worldToCell({p.x + c * bx - s * by, p.y + s * bx + c * by});
      if (!cell || g.cost(*cell) == kLethalCost) return false;
    }
  }
  return true;
}

WayAhead wayAheadClear(const OccupancyGrid& costs, const std::vector<Point2>& path, Point2 at, std::uint8_t below_cost,
                       double on_path_m) {
  WayAhead out;
  const PathProjection here = projectOnPath(path, at);
  out.on_path = here.distance_m < on_path_m;
  bool clear = out.on_path;
  double along = 0.0;
  for (std::size_t i = here.segment + 1; clear && i < path.size(); ++i) {
    along += std::hypot(path[i].x - path[i - 1].x, path[i].y - path[i - 1].y);
    const auto cell = costs.worldToCell(path[i]);
    clear = cell && costs.cost(*cell) < below_cost;
  }
  out.clear = clear;
  if (out.on_path) out.blocked_ahead_m = along;
  return out;
}

bool pathCellsBelow(const OccupancyGrid& costs, const std::vector<Point2>& path, std::uint8_t below_cost,
                    std::size_t stride) {
  stride = std::max<std::size_t>(1, stride);
  for (std::size_t i = 0; i < path.size(); i += stride) {
    const auto cell = costs.worldToCell(path[i]);
    if (!cell || costs.cost(*cell) >= below_cost) return false;
  }
  return true;
}

std::optional<Cell> escapeCell(const OccupancyGrid& g, Cell here, const Pose2& p, int radius_cells, double max_bearing_rad) {
  std::optional<Cell> best;
  int best_cost = kInscribedCost;
  for (int dy = -radius_cells; dy <= radius_cells; ++dy) {
    for (int dx = -radius_cells; dx <= radius_cells; ++dx) {
      const Cell c{here.x + dx, here.y + dy};
      if (!g.inBounds(c) || g.cost(c) >= best_cost || g.cost(c) == kUnknownCost) continue;
      const Point2 m = g.cellCenter(c);
      if (std::abs(std::remainder(std::atan2(m.y - p.y, m.x - p.x) - p.theta, 2.0 * std::numbers::pi)) > max_bearing_rad) continue;
      best = c;
      best_cost = g.cost(c);
    }
  }
  return best;
}

}  // namespace agv::planner
