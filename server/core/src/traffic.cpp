#include "agv/server/traffic.hpp"

#include <algorithm>
#include <cmath>
#include <deque>
#include <iterator>
#include <limits>
#include <numeric>

namespace agv::server {

namespace {

void sortUnique(std::vector<std::size_t>& v) {
  std::sort(v.begin(), v.end());
  v.erase(std::unique(v.begin(), v.end()), v.end());
}

}  // namespace

// --- ClaimTable ---------------------------------------------------------------------------------

ClaimTable::ClaimTable(int width, int height)
    : width_(width), height_(height), owners_(static_cast<std::size_t>(std::max(0, width) * std::max(0, height)), kNone) {}

bool ClaimTable::claim(std::size_t index, std::uint32_t vehicle) {
  std::uint32_t& o = owners_.at(index);
  if (o == vehicle) return true;
  if (o != kNone) return false;
  o = vehicle;
  if (held_.size() <= vehicle) held_.resize(vehicle + 1);
  held_[vehicle].push_back(index);
  return true;
}

bool ClaimTable::claimAll(const std::vector<std::size_t>& cells, std::uint32_t vehicle, std::uint32_t* blocker) {
  for (const std::size_t c : cells) {
    const std::uint32_t o = owners_.at(c);
    if (o != kNone && o != vehicle) {
      if (blocker) *blocker = o;
      return false;
    }
  }
  for (const std::size_t c : cells) claim(c, vehicle);
  return true;
}

void ClaimTable::release(std::size_t index, std::uint32_t vehicle) {
  if (owners_.at(index) == vehicle) owners_[index] = kNone;
}

void ClaimTable::releaseAll(std::uint32_t vehicle) {
  if (vehicle >= held_.size()) return;
  for (const std::size_t c : held_[vehicle]) release(c, vehicle);
  held_[vehicle].clear();
}

void ClaimTable::clear() {
  for (std::uint32_t v = 0; v < held_.size(); ++v) releaseAll(v);
}

std::vector<std::size_t> ClaimTable::cellsOf(std::uint32_t vehicle) const {
  std::vector<std::size_t> out;
  if (vehicle >= held_.size()) return out;
  for (const std::size_t c : held_[vehicle]) {
    if (owners_[c] == vehicle) out.push_back(c);
  }
  std::sort(out.begin(), out.end());
  out.erase(std::unique(out.begin(), out.end()), out.end());
  return out;
}

std::size_t ClaimTable::claimed() const {
  return static_cast<std::size_t>(std::count_if(owners_.begin(), owners_.end(), [](std::uint32_t o) { return o != kNone; }));
}

// --- TrafficControl -------------------------------------------------------------------------------

std::string_view toString(TrafficState s) {
  switch (s) {
    case TrafficState::Free: return "free";
    case TrafficState::Waiting: return "waiting";
    case TrafficState::Yielding: return "yielding";
    case TrafficState::Parking: return "parking";
  }
  return "free";
}

TrafficControl::TrafficControl(planner::OccupancyGrid grid, TrafficOptions options) : options_(std::move(options)) {
  setGrid(std::move(grid));
}

void TrafficControl::setGrid(planner::OccupancyGrid grid) {
  grid_ = std::move(grid);
  table_ = ClaimTable(grid_.width(), grid_.height());
  zone_of_.assign(grid_.size(), -1);
  zone_cells_.clear();
  for (const auto& z : options_.single_vehicle_zones) {
    std::vector<std::size_t> cells;
    for (int y = 0; y < grid_.height(); ++y) {
      for (int x = 0; x < grid_.width(); ++x) {
        const planner::Point2 c = grid_.cellCenter({x, y});
        if (c.x >= std::min(z.x0, z.x1) && c.x <= std::max(z.x0, z.x1) && c.y >= std::min(z.y0, z.y1) &&
            c.y <= std::max(z.y0, z.y1)) {
          const std::size_t i = grid_.index({x, y});
          if (zone_of_[i] < 0) {
            zone_of_[i] = static_cast<std::int32_t>(zone_cells_.size());
            cells.push_back(i);
          }
        }
      }
    }
    zone_cells_.push_back(std::move(cells));
  }
  lane_of_.assign(grid_.size(), -1);
  lane_axis_.clear();
  for (const auto& z : options_.same_direction_zones) {
    const auto lane = static_cast<std::int32_t>(lane_axis_.size());
    lane_axis_.push_back(std::abs(z.x1 - z.x0) >= std::abs(z.y1 - z.y0) ? planner::Point2{1.0, 0.0} : planner::Point2{0.0, 1.0});
    for (int y = 0; y < grid_.height(); ++y) {
      for (int x = 0; x < grid_.width(); ++x) {
        const planner::Point2 c = grid_.cellCenter({x, y});
        if (c.x >= std::min(z.x0, z.x1) && c.x <= std::max(z.x0, z.x1) && c.y >= std::min(z.y0, z.y1) &&
            c.y <= std::max(z.y0, z.y1) && lane_of_[grid_.index({x, y})] < 0) {
          lane_of_[grid_.index({x, y})] = lane;
        }
      }
    }
  }
  // One-way aisles: the rows of cells at each end, across the direction (a wall at either mouth
  // closes the aisle wall to wall: the 8-connected graph cannot cut past a whole row).
  mouths_.clear();
  const double res = grid_.resolution();
  for (const auto& a : options_.one_way_aisles) {
    Mouths m;
    const double lo = std::min(a.x0, a.x1) * a.dx + std::min(a.y0, a.y1) * a.dy;
    const double hi = std::max(a.x0, a.x1) * a.dx + std::max(a.y0, a.y1) * a.dy;
    const double first = std::min(lo, hi), last = std::max(lo, hi);
    double min_along = last, max_along = first;
    std::vector<std::pair<std::size_t, double>> inside;
    for (int y = 0; y < grid_.height(); ++y) {
      for (int x = 0; x < grid_.width(); ++x) {
        const planner::Point2 c = grid_.cellCenter({x, y});
        if (c.x < std::min(a.x0, a.x1) || c.x > std::max(a.x0, a.x1) || c.y < std::min(a.y0, a.y1) || c.y > std::max(a.y0, a.y1)) {
          continue;
        }
        const double along = c.x * a.dx + c.y * a.dy;
        inside.emplace_back(grid_.index({x, y}), along);
        min_along = std::min(min_along, along);
        max_along = std::max(max_along, along);
      }
    }
    for (const auto& [i, along] : inside) {
      if (along < min_along + 0.5 * res) m.entry.push_back(i);
      if (along > max_along - 0.5 * res) m.exit.push_back(i);
    }
    mouths_.push_back(std::move(m));
  }
}

std::optional<std::size_t> TrafficControl::oneWayAisleAt(const planner::Point2& p) const {
  for (std::size_t i = 0; i < options_.one_way_aisles.size(); ++i) {
    const auto& a = options_.one_way_aisles[i];
    if (p.x >= std::min(a.x0, a.x1) && p.x <= std::max(a.x0, a.x1) && p.y >= std::min(a.y0, a.y1) && p.y <= std::max(a.y0, a.y1)) {
      return i;
    }
  }
  return std::nullopt;
}

std::vector<std::size_t> TrafficControl::oneWayBarriers(const planner::Pose2& pose, double half_length_m, double half_width_m) const {
  std::vector<std::size_t> out;
  if (mouths_.empty()) return out;
  const std::optional<std::size_t> in = oneWayAisleAt({pose.x, pose.y});
  for (std::size_t i = 0; i < mouths_.size(); ++i) {
    const auto& cells = in == i ? mouths_[i].entry : mouths_[i].exit;
    out.insert(out.end(), cells.begin(), cells.end());
  }
  sortUnique(out);
  const auto own = footprintCells(pose, half_length_m, half_width_m);
  std::erase_if(out, [&](std::size_t c) { return std::find(own.begin(), own.end(), c) != own.end(); });
  return out;
}

std::vector<std::size_t> TrafficControl::footprintCells(const planner::Pose2& p, double half_length_m, double half_width_m) const {
  std::vector<std::size_t> out;
  if (grid_.width() <= 0) return out;
  const double hl = half_length_m + options_.margin_m, hw = half_width_m + options_.margin_m;
  const double res = grid_.resolution();
  // A cell is covered when its square meets the rectangle, judged conservatively: its centre
  // within the rectangle grown by half a cell's diagonal projected on each of its axes.
  const double c = std::cos(p.theta), s = std::sin(p.theta);
  const double grow_x = 0.5 * res * (std::abs(c) + std::abs(s));
  const double reach = std::hypot(hl, hw) + res;
  const planner::Cell lo = grid_.worldToCellClamped({p.x - reach, p.y - reach});
  const planner::Cell hi = grid_.worldToCellClamped({p.x + reach, p.y + reach});
  for (int y = std::min(lo.y, hi.y); y <= std::max(lo.y, hi.y); ++y) {
    for (int x = std::min(lo.x, hi.x); x <= std::max(lo.x, hi.x); ++x) {
      const planner::Point2 m = grid_.cellCenter({x, y});
      const double dx = m.x - p.x, dy = m.y - p.y;
      const double lx = c * dx + s * dy, ly = -s * dx + c * dy;
      if (std::abs(lx) <= hl + grow_x && std::abs(ly) <= hw + grow_x) out.push_back(grid_.index({x, y}));
    }
  }
  return out;
}

namespace {

/// Arc length at each point of `path`.
std::vector<double> arcLengths(const std::vector<planner::Point2>& path) {
  std::vector<double> along(path.size(), 0.0);
  for (std::size_t i = 1; i < path.size(); ++i) {
    along[i] = along[i - 1] + std::hypot(path[i].x - path[i - 1].x, path[i].y - path[i - 1].y);
  }
  return along;
}

/// The pose on `path` at arc length `s` (heading along the segment there).
planner::Pose2 poseAt(const std::vector<planner::Point2>& path, const std::vector<double>& along, double s) {
  if (path.size() == 1) return {path[0].x, path[0].y, 0.0};
  std::size_t i = 1;
  while (i + 1 < path.size() && along[i] < s) ++i;
  const auto& a = path[i - 1];
  const auto& b = path[i];
  const double seg = along[i] - along[i - 1];
  const double u = seg > 1e-9 ? std::clamp((s - along[i - 1]) / seg, 0.0, 1.0) : 1.0;
  return {a.x + u * (b.x - a.x), a.y + u * (b.y - a.y), std::atan2(b.y - a.y, b.x - a.x)};
}

}  // namespace

std::vector<std::size_t> TrafficControl::sweptCells(const std::vector<planner::Point2>& path, double length_m,
                                                    double half_length_m, double half_width_m) const {
  std::vector<std::size_t> out;
  if (path.empty()) return out;
  const auto along = arcLengths(path);
  const double total = std::min(length_m, along.back());
  for (double s = 0.0;; s += options_.sample_m) {
    const double at = std::min(s, total);
    const auto cells = footprintCells(poseAt(path, along, at), half_length_m, half_width_m);
    out.insert(out.end(), cells.begin(), cells.end());
    if (at >= total) break;
  }
  sortUnique(out);
  return out;
}

std::vector<std::size_t> TrafficControl::zoneCellsOf(std::size_t index) const {
  const std::int32_t z = zone_of_[index];
  return z < 0 ? std::vector<std::size_t>{} : zone_cells_[static_cast<std::size_t>(z)];
}

std::optional<planner::Point2> TrafficControl::aside(const TrafficInput& v, const std::vector<std::size_t>& keep_clear,
                                                     std::uint32_t self, AsideWalk walk, std::size_t max_cells,
                                                     const std::function<bool(const planner::Point2&)>& accept,
                                                     std::uint32_t making_way_for, std::vector<std::size_t>* route) const {
  const auto start = grid_.worldToCell({v.pose.x, v.pose.y});
  if (!start) return std::nullopt;
  std::vector<char> avoid(grid_.size(), 0);
  for (const std::size_t c : keep_clear) avoid[c] = 1;
  // Where its centre may not pass when the walk keeps clear: too near a cell another holds for
  // its own claim to keep off. Its own cells stay open, so it can leave where it stands when
  // another stands close.
  // A Through walk passes others, but not (with its body) the one it makes way for.
  std::vector<char> near(grid_.size(), 0);
  const bool through = walk == AsideWalk::Through;
  if (walk == AsideWalk::Clear || (through && making_way_for != ClaimTable::kNone)) {
    std::vector<std::size_t> held;
    for (std::size_t i = 0; i < grid_.size(); ++i) {
      const std::uint32_t o = table_.owner(i);
      if (o != ClaimTable::kNone && o != self && (!through || o == making_way_for)) held.push_back(i);
    }
    for (const std::size_t c : grown(held, v.half_width_m + (through ? 0.0 : options_.margin_m))) near[c] = 1;
  }
  // Standing there in any heading: the square of its half diagonal.
  const double r = std::hypot(v.half_length_m, v.half_width_m);
  // Per cell: the one it was reached from (the start its own), kUnseen before.
  constexpr std::size_t kUnseen = std::numeric_limits<std::size_t>::max();
  std::vector<std::size_t> from(grid_.size(), kUnseen);
  std::deque<planner::Cell> open{*start};
  from[grid_.index(*start)] = grid_.index(*start);
  std::size_t walked = 0;
  const auto passable = [&](planner::Cell c) {
    if (!grid_.inBounds(c)) return false;
    const std::size_t i = grid_.index(c);
    const std::uint32_t o = table_.owner(i);
    if (grid_.cost(c) >= planner::kInscribedCost) return false;
    if (through) return !near[i] || o == self;
    return o == self || (o == ClaimTable::kNone && !near[i]);
  };
  while (!open.empty() && walked++ < max_cells) {
    const planner::Cell c = open.front();
    open.pop_front();
    const planner::Point2 m = grid_.cellCenter(c);
    // A place to stand and turn in: the square about it (with the margin) off the other's way and
    // held by no other, and the square itself (without) clear of obstacles.
    // Not touching a single-vehicle or same-direction zone either: standing there would hold
    // the zone, or stand in the way of all that comes through. And not
    // where it stands: it is asked because it is in someone's way (its cells, with the claims'
    // rounding, reach the other's), so it moves at least a metre.
    // Not in a one-way aisle: it would stand in the way of all that comes through.
    bool ok = !avoid[grid_.index(c)] && std::hypot(m.x - v.pose.x, m.y - v.pose.y) >= 1.0 && !oneWayAisleAt(m);
    if (ok) {
      for (const std::size_t f : footprintCells({m.x, m.y, 0.0}, r, r)) {
        const std::uint32_t o = table_.owner(f);
        if (avoid[f] || zone_of_[f] >= 0 || lane_of_[f] >= 0 || (o != ClaimTable::kNone && o != self)) {
          ok = false;
          break;
        }
      }
    }
    if (ok) {
      const double bare = std::max(0.0, r - options_.margin_m);
      for (const std::size_t f : footprintCells({m.x, m.y, 0.0}, bare, bare)) {
        if (grid_.costs()[f] == planner::kLethalCost) {
          ok = false;
          break;
        }
      }
    }
    if (ok && (!accept || accept(m))) {
      if (route) {
        route->clear();
        for (std::size_t i = grid_.index(c);; i = from[i]) {
          route->push_back(i);
          if (from[i] == i) break;
        }
        std::reverse(route->begin(), route->end());
      }
      return m;
    }
    for (int dy = -1; dy <= 1; ++dy) {
      for (int dx = -1; dx <= 1; ++dx) {
        const planner::Cell n{c.x + dx, c.y + dy};
        if ((dx == 0 && dy == 0) || !passable(n) || from[grid_.index(n)] != kUnseen) continue;
        from[grid_.index(n)] = grid_.index(c);
        open.push_back(n);
      }
    }
  }
  return std::nullopt;
}

std::vector<std::size_t> TrafficControl::grown(const std::vector<std::size_t>& cells, double radius_m) const {
  std::vector<std::size_t> out;
  if (grid_.width() <= 0 || cells.empty()) return out;
  const double res = grid_.resolution();
  const int reach = static_cast<int>(std::ceil(radius_m / res));
  const double r2 = (radius_m / res) * (radius_m / res);
  std::vector<char> mark(grid_.size(), 0);
  for (const std::size_t i : cells) {
    const planner::Cell c = grid_.cellAt(i);
    for (int dy = -reach; dy <= reach; ++dy) {
      for (int dx = -reach; dx <= reach; ++dx) {
        const planner::Cell n{c.x + dx, c.y + dy};
        if (dx * dx + dy * dy > r2 || !grid_.inBounds(n)) continue;
        mark[grid_.index(n)] = 1;
      }
    }
  }
  for (std::size_t i = 0; i < mark.size(); ++i) {
    if (mark[i]) out.push_back(i);
  }
  return out;
}

std::optional<TrafficControl::Pass> TrafficControl::passBy(const TrafficInput& v, std::uint32_t self, const TrafficInput& other,
                                                         std::uint32_t other_id, std::size_t max_cells) const {
  if (other.path.size() < 2 || grid_.width() <= 0) return std::nullopt;
  const auto from = grid_.worldToCell({other.pose.x, other.pose.y});
  if (!from) return std::nullopt;
  // Its centre this far off every cell of the place's footprint keeps its claim's sides and ends
  // (half width or length plus the margin, with the cells' rounding) off them; where it turns,
  // its corners reach further, and its claim then waits for the place as any claim does.
  const double res = grid_.resolution();
  const double reach = std::max(other.half_length_m, other.half_width_m) + options_.margin_m + 0.5 * res * std::sqrt(2.0);
  std::optional<Pass> found;
  std::vector<char> blocked(grid_.size(), 0), seen(grid_.size(), 0);
  std::deque<planner::Cell> open;
  const auto drivable = [&](std::size_t i) {
    const std::uint32_t o = table_.owner(i);
    return grid_.costs()[i] < planner::kInscribedCost && !blocked[i] && (o == ClaimTable::kNone || o == self || o == other_id);
  };
  const auto passes = [&](const planner::Point2& m) {
    Pass p{m, v.pose.theta, grown(footprintCells({m.x, m.y, v.pose.theta}, v.half_length_m, v.half_width_m), reach)};
    std::fill(blocked.begin(), blocked.end(), 0);
    for (const std::size_t c : p.cells) blocked[c] = 1;
    if (blocked[grid_.index(*from)]) return false;
    // The goal: the first point of its way past the place (beyond where the way comes nearest
    // to it), clear of it. None when its way ends before: the place would stand in its way.
    std::size_t nearest = 0;
    double best = std::numeric_limits<double>::infinity();
    for (std::size_t i = 0; i < other.path.size(); ++i) {
      const double d = std::hypot(other.path[i].x - m.x, other.path[i].y - m.y);
      if (d < best) {
        best = d;
        nearest = i;
      }
    }
    std::optional<std::size_t> goal;
    for (std::size_t i = nearest + 1; i < other.path.size() && !goal; ++i) {
      const auto c = grid_.worldToCell(other.path[i]);
      if (c && drivable(grid_.index(*c)) && std::hypot(other.path[i].x - m.x, other.path[i].y - m.y) > reach + 1.0) {
        goal = grid_.index(*c);
      }
    }
    if (!goal) return false;
    std::fill(seen.begin(), seen.end(), 0);
    open.assign(1, *from);
    seen[grid_.index(*from)] = 1;
    for (std::size_t walked = 0; !open.empty() && walked < 8 * max_cells; ++walked) {
      const planner::Cell c = open.front();
      open.pop_front();
      if (grid_.index(c) == *goal) {
        found = std::move(p);
        return true;
      }
      for (int dy = -1; dy <= 1; ++dy) {
        for (int dx = -1; dx <= 1; ++dx) {
          const planner::Cell n{c.x + dx, c.y + dy};
          if ((dx == 0 && dy == 0) || !grid_.inBounds(n) || seen[grid_.index(n)] || !drivable(grid_.index(n))) continue;
          seen[grid_.index(n)] = 1;
          open.push_back(n);
        }
      }
    }
    return false;
  };
  aside(v, footprintCells(other.pose, other.half_length_m, other.half_width_m), self, AsideWalk::Clear, max_cells, passes);
  return found;
}

TrafficRound TrafficControl::settle(const std::vector<TrafficInput>& in) {
  table_.clear();
  const std::size_t n = in.size();
  TrafficRound round;
  round.vehicles.resize(n);
  std::vector<std::size_t> order(n);
  std::iota(order.begin(), order.end(), std::size_t{0});
  const auto before = [&](std::size_t a, std::size_t b) {
    if (in[a].priority != in[b].priority) return in[a].priority > in[b].priority;
    if (in[a].age != in[b].age) return in[a].age < in[b].age;
    return a < b;
  };
  std::stable_sort(order.begin(), order.end(), before);
  const auto id = [](std::size_t i) { return static_cast<std::uint32_t>(i); };
  const auto withZones = [&](std::vector<std::size_t> cells) {
    const std::size_t k = cells.size();
    for (std::size_t j = 0; j < k; ++j) {
      const auto z = zoneCellsOf(cells[j]);
      cells.insert(cells.end(), z.begin(), z.end());
    }
    if (cells.size() != k) sortUnique(cells);
    return cells;
  };

  // 1. Where each vehicle is: taken cell by cell, the first claimant winning a cell that two
  //    bodies cover (they stand closer than the margins). Then the zones: one that a body
  //    reaches into is that vehicle's whole (the first such in priority order), so that no
  //    other claims into it, and no zone is taken from under another's body.
  std::vector<std::vector<std::size_t>> bodies(n);
  for (const std::size_t i : order) {
    bodies[i] = footprintCells(in[i].pose, in[i].half_length_m, in[i].half_width_m);
    for (const std::size_t c : bodies[i]) table_.claim(c, id(i));
  }
  std::vector<bool> zone_taken(zone_cells_.size(), false);
  for (const std::size_t i : order) {
    for (const std::size_t c : bodies[i]) {
      const std::int32_t z = zone_of_[c];
      if (z < 0 || zone_taken[static_cast<std::size_t>(z)]) continue;
      zone_taken[static_cast<std::size_t>(z)] = true;
      for (const std::size_t zc : zone_cells_[static_cast<std::size_t>(z)]) table_.claim(zc, id(i));
    }
  }

  // Same-direction zones: the way each is driven this round (+1 or -1 along its axis, 0 not
  // yet), and by whom first. A vehicle driving in one sets its way first (in order of priority).
  std::vector<int> lane_way(lane_axis_.size(), 0);
  std::vector<std::uint32_t> lane_by(lane_axis_.size(), ClaimTable::kNone);
  const auto wayAlong = [&](std::int32_t lane, double theta) {
    const planner::Point2& a = lane_axis_[static_cast<std::size_t>(lane)];
    const double along = std::cos(theta) * a.x + std::sin(theta) * a.y;
    return std::abs(along) < 0.5 ? 0 : (along > 0 ? 1 : -1);  // across it (at a mouth): neither way
  };
  // The lane `cells` would be driven against at heading `theta`, by whom it is driven; or kNone.
  const auto against = [&](const std::vector<std::size_t>& cells, double theta) {
    for (const std::size_t c : cells) {
      const std::int32_t l = lane_of_[c];
      if (l < 0) continue;
      const int way = wayAlong(l, theta);
      if (way != 0 && lane_way[static_cast<std::size_t>(l)] == -way) return lane_by[static_cast<std::size_t>(l)];
    }
    return ClaimTable::kNone;
  };
  const auto take = [&](const std::vector<std::size_t>& cells, double theta, std::size_t i) {
    for (const std::size_t c : cells) {
      const std::int32_t l = lane_of_[c];
      if (l < 0 || lane_way[static_cast<std::size_t>(l)] != 0) continue;
      const int way = wayAlong(l, theta);
      if (way == 0) continue;
      lane_way[static_cast<std::size_t>(l)] = way;
      lane_by[static_cast<std::size_t>(l)] = id(i);
    }
  };
  if (!lane_axis_.empty()) {
    for (const std::size_t i : order) {
      if (!in[i].driving || in[i].path.size() < 2) continue;
      const auto along = arcLengths(in[i].path);
      const planner::Pose2 p = poseAt(in[i].path, along, std::min(0.5, along.back()));
      if (against(bodies[i], p.theta) == ClaimTable::kNone) take(bodies[i], p.theta, i);
    }
  }

  // 2 and 3. Along the path: the braking distance (taken as far as it is free), then the
  //    look-ahead in order of priority; each claim ends before the first sample another holds
  //    (or a same-direction zone driven the other way).
  struct Walk {
    std::vector<double> along;
    double braking = 0.0, limit = 0.0, reached = 0.0;
    bool open = false;
  };
  std::vector<Walk> walks(n);
  const auto walkTo = [&](std::size_t i, double upto) {
    Walk& w = walks[i];
    TrafficDecision& d = round.vehicles[i];
    const double total = w.along.back();
    for (double s = w.reached + options_.sample_m; w.open; s += options_.sample_m) {
      const double at = std::min(s, std::min(upto, total));
      const planner::Pose2 p = poseAt(in[i].path, w.along, at);
      const auto cells = withZones(footprintCells(p, in[i].half_length_m, in[i].half_width_m));
      std::uint32_t blocker = lane_axis_.empty() ? ClaimTable::kNone : against(cells, p.theta);
      if (blocker != ClaimTable::kNone && blocker != id(i)) {
        d.waiting_for = blocker;
        w.open = false;
        break;
      }
      if (!table_.claimAll(cells, id(i), &blocker)) {
        d.waiting_for = blocker;
        w.open = false;
        break;
      }
      if (!lane_axis_.empty()) take(cells, p.theta, i);
      w.reached = at;
      if (at >= total) {
        d.whole_path = true;
        w.open = false;
      }
      if (at >= upto) break;
    }
  };
  for (const std::size_t i : order) {
    const TrafficInput& v = in[i];
    if (!v.driving || v.path.size() < 2) continue;
    Walk& w = walks[i];
    w.along = arcLengths(v.path);
    w.braking = v.speed_m_s * v.speed_m_s / (2.0 * options_.max_decel_m_s2) + options_.sample_m;
    w.limit = w.braking + options_.lookahead_m;
    w.open = true;
    walkTo(i, w.braking);
  }
  for (const std::size_t i : order) {
    if (walks[i].open) walkTo(i, walks[i].limit);
  }
  for (std::size_t i = 0; i < n; ++i) {
    TrafficDecision& d = round.vehicles[i];
    d.cells = table_.cellsOf(id(i));
    if (walks[i].along.empty()) continue;
    d.claimed_ahead_m = walks[i].reached;
    const planner::Pose2 p = poseAt(in[i].path, walks[i].along, walks[i].reached);
    d.stop_at = planner::Point2{p.x, p.y};
    d.waiting = d.waiting_for.has_value() && !d.whole_path;
  }

  // 4. The wait-for graph: one edge out of each waiting vehicle. Each chain ends at a driving
  //    vehicle (wait), an idle one (it yields to those waiting on it), or in a cycle (the
  //    lowest-priority vehicle of the cycle yields to the one waiting on it).
  std::vector<std::optional<std::size_t>> next(n);
  for (std::size_t i = 0; i < n; ++i) {
    if (round.vehicles[i].waiting) next[i] = round.vehicles[i].waiting_for;
  }
  std::vector<int> state(n, 0);  // 0 unvisited, 1 on the current walk, 2 done
  std::vector<std::vector<std::size_t>> waiters(n);
  for (std::size_t i = 0; i < n; ++i) {
    if (next[i]) waiters[*next[i]].push_back(i);
  }
  std::vector<std::size_t> yielders;
  for (std::size_t s = 0; s < n; ++s) {
    if (state[s] != 0) continue;
    std::vector<std::size_t> walk;
    std::size_t v = s;
    while (state[v] == 0) {
      state[v] = 1;
      walk.push_back(v);
      if (!next[v]) break;
      v = *next[v];
    }
    if (state[v] == 1 && next[v]) {
      // v is on this walk and has an edge: the walk from v on is a cycle.
      const auto from = std::find(walk.begin(), walk.end(), v);
      std::vector<std::size_t> cycle(from, walk.end());
      round.deadlocks.push_back(cycle);
      for (const std::size_t c : cycle) round.vehicles[c].in_deadlock = true;
      // Lowest priority first; one that failed lately to make way for the one waiting on it
      // goes last, and that one (whom it could not get out of the way of) first.
      const auto waiterOf = [&](std::size_t c) {
        for (const std::size_t w : cycle) {
          if (next[w] == c) return w;
        }
        return c;
      };
      const auto failed = [&](std::size_t c) {
        const auto& f = in[c].failed_to_yield_to;
        return std::find(f.begin(), f.end(), waiterOf(c)) != f.end();
      };
      const auto failedFor = [&](std::size_t c) {
        return std::any_of(cycle.begin(), cycle.end(), [&](std::size_t o) {
          const auto& f = in[o].failed_to_yield_to;
          return o != c && waiterOf(o) == c && std::find(f.begin(), f.end(), c) != f.end();
        });
      };
      std::vector<std::size_t> by_priority = cycle;
      std::sort(by_priority.begin(), by_priority.end(), [&](std::size_t a, std::size_t b) {
        const int ra = failedFor(a) ? 0 : failed(a) ? 2 : 1, rb = failedFor(b) ? 0 : failed(b) ? 2 : 1;
        if (ra != rb) return ra < rb;
        return before(b, a);
      });
      // Not one that another makes way for already, to that one (two making way for each other
      // stand still), unless that leaves none.
      if (options_.pass_by) {
        std::vector<std::size_t> givers;
        std::copy_if(by_priority.begin(), by_priority.end(), std::back_inserter(givers),
                     [&](std::size_t c) { return in[waiterOf(c)].yielding_to != c; });
        if (!givers.empty()) by_priority = std::move(givers);
      }
      // It yields to whoever in the cycle waits on it: first to a place it can drive to with its
      // claim clear of all others, failing that to one its centre can reach past them, failing
      // that to one beyond others (in its way there, they are asked to make way for it in turn:
      // a column backs out one by one).
      // Best of all, two meeting head-on where neither makes way for another already: one
      // stands aside where the other can drive round it (an aisle wide enough for two), the
      // other re-plans round its place, and both go on.
      bool placed = false;
      const bool fresh = options_.pass_by && cycle.size() == 2 && !in[cycle[0]].yielding && !in[cycle[1]].yielding;
      for (const std::size_t c : by_priority) {
        const std::size_t waiter = waiterOf(c);
        if (!fresh) break;
        if (!in[c].online) continue;
        if (auto p = passBy(in[c], id(c), in[waiter], id(waiter))) {
          TrafficDecision& d = round.vehicles[c];
          d.yield_to = waiter;
          d.aside = p->at;
          d.aside_theta = p->theta;
          d.pass_cells = std::move(p->cells);
          placed = true;
          break;
        }
      }
      for (const AsideWalk how : {AsideWalk::Clear, AsideWalk::Squeeze, AsideWalk::Through}) {
        if (placed) break;
        for (const std::size_t c : by_priority) {
          const std::size_t waiter = waiterOf(c);
          TrafficDecision& d = round.vehicles[c];
          d.yield_to = waiter;
          d.aside = aside(in[c], sweptCells(in[waiter].path, 1e9, in[waiter].half_length_m, in[waiter].half_width_m), id(c), how,
                          4000, {}, id(waiter));
          d.aside_through = how == AsideWalk::Through;
          placed = d.aside.has_value();
          if (placed) break;
          d.yield_to.reset();
        }
        if (placed) break;
      }
    } else if (!next[v] && !in[v].driving && in[v].online && !waiters[v].empty() && !round.vehicles[v].yield_to) {
      // Not to one that makes way for it already (with pass_by): that yield ends, or gives up
      // as futile, first.
      const bool mutual = options_.pass_by && std::any_of(waiters[v].begin(), waiters[v].end(),
                                                          [&](std::size_t w) { return in[w].yielding_to == v; });
      if (!mutual) yielders.push_back(v);
    }
    for (const std::size_t w : walk) state[w] = 2;
  }
  // Idle vehicles in a waiter's way yield to the highest-priority waiter, clear of every waiter's
  // remaining way.
  std::sort(yielders.begin(), yielders.end());
  yielders.erase(std::unique(yielders.begin(), yielders.end()), yielders.end());
  for (const std::size_t y : yielders) {
    std::vector<std::size_t> keep;
    std::size_t top = waiters[y].front();
    for (const std::size_t w : waiters[y]) {
      if (before(w, top)) top = w;
      const auto cells = sweptCells(in[w].path, 1e9, in[w].half_length_m, in[w].half_width_m);
      keep.insert(keep.end(), cells.begin(), cells.end());
    }
    sortUnique(keep);
    TrafficDecision& d = round.vehicles[y];
    for (const AsideWalk how : {AsideWalk::Clear, AsideWalk::Squeeze, AsideWalk::Through}) {
      if (d.aside) break;
      d.aside = aside(in[y], keep, id(y), how, 4000, {}, id(top));
      d.aside_through = how == AsideWalk::Through;
    }
    if (d.aside) {
      d.yield_to = top;
      continue;
    }
    // Boxed in by the one it would make way for, in a dead end whose mouth that one stands in:
    // that one backs off first, clear of its way out, and it then leaves past it. Else it stays,
    // and the waiter waits.
    // Its way out (a walk through that one), that one's place off it, then its own place off
    // that one's way back in, and that one's place again off the way to it: taken only when the
    // two agree (each place off the other's way).
    // Only out of a single-vehicle zone (a dead end): elsewhere the waiter has others at its
    // back as often as not, and waits.
    TrafficDecision& t = round.vehicles[top];
    const bool in_zone = std::any_of(bodies[y].begin(), bodies[y].end(), [&](std::size_t c) { return zone_of_[c] >= 0; });
    if (!in_zone || !in[top].online || t.yield_to) continue;
    const double reach_y = std::hypot(in[y].half_length_m, in[y].half_width_m) + options_.margin_m;
    const double reach_t = std::hypot(in[top].half_length_m, in[top].half_width_m) + options_.margin_m;
    const auto backOff = [&](const std::vector<std::size_t>& way_out, std::vector<std::size_t>& back_route) {
      std::optional<planner::Point2> p;
      for (const AsideWalk how : {AsideWalk::Clear, AsideWalk::Squeeze}) {
        if (!p) p = aside(in[top], grown(way_out, reach_y), id(top), how, 4000, {}, id(y), &back_route);
      }
      return p;
    };
    std::vector<std::size_t> route, back_route;
    if (!aside(in[y], keep, id(y), AsideWalk::Through, 4000, {}, ClaimTable::kNone, &route) || !backOff(route, back_route)) continue;
    std::vector<std::size_t> off = grown(back_route, reach_t);
    off.insert(off.end(), keep.begin(), keep.end());
    sortUnique(off);
    const auto out = aside(in[y], off, id(y), AsideWalk::Through, 4000, {}, ClaimTable::kNone, &route);
    if (!out) continue;
    const auto back = backOff(route, back_route);
    if (!back) continue;
    const auto way_in = grown(back_route, reach_t);
    if (std::binary_search(way_in.begin(), way_in.end(), grid_.index(*grid_.worldToCell(*out)))) continue;
    t.aside = back;
    t.yield_to = y;
    t.way_out = true;
    d.yield_to = top;
    d.aside = out;
    d.aside_through = true;
  }
  return round;
}

}  // namespace agv::server
