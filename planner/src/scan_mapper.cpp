#include "agv/planner/scan_mapper.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace agv::planner {

ScanMapper::ScanMapper(const OccupancyGrid& static_map, const ScanMapperOptions& options)
    : options_(options),
      k_(std::max(1, options.subdivision)),
      static_(static_map),
      fine_(static_map.width() * std::max(1, options.subdivision), static_map.height() * std::max(1, options.subdivision),
            static_map.resolution() / std::max(1, options.subdivision), static_map.origin(), kUnknownCost),
      base_(static_map),
      inflator_(options.inflation, static_map.resolution()),
      evidence_(fine_.size(), 0),
      hit_stamp_(fine_.size(), 0),
      free_stamp_(fine_.size(), 0),
      moved_in_(fine_.size(), 0) {
  inflated_ = inflator_.inflate(base_);
}

std::uint8_t ScanMapper::mapCost(Cell c) const {
  const std::uint8_t fixed = static_.cost(c);
  if (fixed == kLethalCost) return kLethalCost;
  bool observed = false;
  for (int dy = 0; dy < k_; ++dy) {
    for (int dx = 0; dx < k_; ++dx) {
      const std::uint8_t f = fine_.cost({c.x * k_ + dx, c.y * k_ + dy});
      if (f == kLethalCost) return kLethalCost;
      observed = observed || f == kFreeCost;
    }
  }
  return fixed == kUnknownCost && observed ? kFreeCost : fixed;
}

std::vector<CellChange> ScanMapper::forgetStale(std::uint32_t scans) {
  CellBox changed;
  std::vector<Cell> touched;
  for (std::size_t i = 0; i < fine_.size(); ++i) {
    if (fine_.costs()[i] != kLethalCost || moved_in_[i] == 0 || scan_ - hit_stamp_[i] <= scans) continue;
    fine_.costs()[i] = kUnknownCost;
    evidence_[i] = 0;
    const Cell f = fine_.cellAt(i);
    touched.push_back({f.x / k_, f.y / k_});
  }
  for (const Cell cell : touched) {
    const std::uint8_t cost = mapCost(cell);
    if (base_.cost(cell) == cost) continue;
    base_.setCost(cell, cost);
    changed.include(cell);
  }
  if (changed.empty()) return {};
  return inflator_.update(base_, changed, inflated_);
}

template <typename Visit>
void ScanMapper::trace(double x0, double y0, double x1, double y1, Visit visit) const {
  // Continuous sensing-grid coordinates: u along columns, v along rows (rows grow downwards).
  const double res = fine_.resolution();
  const Point2 o = fine_.origin();
  const double h = fine_.height();
  double u = (x0 - o.x) / res, v = h - (y0 - o.y) / res;
  const double u1 = (x1 - o.x) / res, v1 = h - (y1 - o.y) / res;
  int cx = static_cast<int>(std::floor(u)), cy = static_cast<int>(std::floor(v));
  const double du = u1 - u, dv = v1 - v;
  const int sx = du > 0 ? 1 : -1, sy = dv > 0 ? 1 : -1;
  const double inf = std::numeric_limits<double>::infinity();
  // tx, ty: the fraction of the segment at which the ray crosses the next column or row line.
  const double tdx = du != 0 ? std::abs(1.0 / du) : inf;
  const double tdy = dv != 0 ? std::abs(1.0 / dv) : inf;
  double tx = du != 0 ? ((sx > 0 ? (cx + 1 - u) : (u - cx)) * tdx) : inf;
  double ty = dv != 0 ? ((sy > 0 ? (cy + 1 - v) : (v - cy)) * tdy) : inf;
  const int max_steps = static_cast<int>(std::abs(du) + std::abs(dv)) + 4;
  for (int step = 0; step <= max_steps; ++step) {
    // The segment ends inside this cell when it crosses no further line before t = 1.
    const bool last = std::min(tx, ty) >= 1.0 || step == max_steps;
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

bool ScanMapper::ignored(Point2 p) const {
  for (const IgnoredBox& b : ignored_) {
    const double dx = p.x - b.centre.x, dy = p.y - b.centre.y;
    const double c = std::cos(b.centre.theta), s = std::sin(b.centre.theta);
    if (std::abs(c * dx + s * dy) <= b.half_length_m && std::abs(-s * dx + c * dy) <= b.half_width_m) return true;
  }
  return false;
}

bool ScanMapper::nearStatic(Point2 p) const {
  const double snap = options_.static_snap_m;
  if (snap <= 0) return false;
  const auto c = static_.worldToCell(p);
  if (!c) return false;
  const double half = static_.resolution() / 2;
  for (int dy = -1; dy <= 1; ++dy) {
    for (int dx = -1; dx <= 1; ++dx) {
      const Cell q{c->x + dx, c->y + dy};
      if (!static_.inBounds(q) || static_.cost(q) != kLethalCost) continue;
      const Point2 m = static_.cellCenter(q);
      const double ex = std::max(0.0, std::abs(m.x - p.x) - half), ey = std::max(0.0, std::abs(m.y - p.y) - half);
      if (ex * ex + ey * ey <= snap * snap) return true;
    }
  }
  return false;
}

std::vector<CellChange> ScanMapper::integrate(const Pose2& pose, std::span<const float> ranges, double angle_min,
                                              double angle_inc) {
  if (++scan_ == 0) {
    std::fill(hit_stamp_.begin(), hit_stamp_.end(), 0);
    std::fill(free_stamp_.begin(), free_stamp_.end(), 0);
    scan_ = 1;
  }
  // Sensed cells under another vehicle of the fleet are its body, not an obstacle of the map
  // (seen before traffic control said where it stands, e.g. at start-up): cleared, not left to
  // block its station after it has gone.
  std::vector<Cell> touched;
  for (const IgnoredBox& b : ignored_) {
    const double reach = std::hypot(b.half_length_m, b.half_width_m);
    const auto lo = fine_.worldToCellClamped({b.centre.x - reach, b.centre.y - reach});
    const auto hi = fine_.worldToCellClamped({b.centre.x + reach, b.centre.y + reach});
    for (int y = std::min(lo.y, hi.y); y <= std::max(lo.y, hi.y); ++y) {
      for (int x = std::min(lo.x, hi.x); x <= std::max(lo.x, hi.x); ++x) {
        const std::size_t idx = fine_.index({x, y});
        if (fine_.costs()[idx] != kLethalCost || !ignored(fine_.cellCenter({x, y}))) continue;
        fine_.costs()[idx] = kUnknownCost;
        evidence_[idx] = 0;
        touched.push_back({x / k_, y / k_});
      }
    }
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
    const double ca = std::cos(a), sa = std::sin(a);
    const double ex = sx + length * ca, ey = sy + length * sa;
    // An echo within a few centimetres of an obstacle of the static map is that obstacle (noise
    // and cell boundaries would otherwise grow every known wall by a cell into the free space).
    const bool known = echo && (nearStatic({ex, ey}) || ignored({ex, ey}));
    trace(sx, sy, ex, ey, [&](Cell cell, bool last) {
      if (!fine_.inBounds(cell)) return false;  // left the map
      const std::size_t idx = fine_.index(cell);
      if (last && echo && known) return false;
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
  // Update the sensing grid (a hit in this scan wins over a pass), then the map cells above it.
  CellBox changed;
  const int cap = std::clamp(options_.max_evidence, 1, 127);
  auto set = [&](std::size_t idx, int delta) {
    // An echo where the floor was seen free: something moved in (and may leave unseen).
    if (delta > 0 && fine_.costs()[idx] == kFreeCost) moved_in_[idx] = 1;
    std::int8_t& e = evidence_[idx];
    e = static_cast<std::int8_t>(std::clamp(e + delta, -cap, cap));
    const std::uint8_t cost = e > 0 ? kLethalCost : kFreeCost;
    if (fine_.costs()[idx] == cost) return;
    fine_.costs()[idx] = cost;
    const Cell f = fine_.cellAt(idx);
    touched.push_back({f.x / k_, f.y / k_});
  };
  for (std::size_t idx : frees) {
    if (hit_stamp_[idx] != scan_) set(idx, -1);
  }
  for (std::size_t idx : hits) set(idx, std::max(1, options_.hit_weight));
  std::size_t count = 0;
  for (const Cell cell : touched) {
    const std::uint8_t cost = mapCost(cell);
    if (base_.cost(cell) == cost) continue;
    base_.setCost(cell, cost);
    changed.include(cell);
    ++count;
  }
  last_changed_ = count;
  if (count == 0) return {};
  return inflator_.update(base_, changed, inflated_);
}

}  // namespace agv::planner
