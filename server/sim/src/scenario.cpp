#include "agv/sim/scenario.hpp"

#include <algorithm>
#include <cmath>

#include "agv/planner/inflation.hpp"
#include "agv/planner/map_generator.hpp"
#include "agv/planner/planner.hpp"

namespace agv::sim {

using planner::Cell;
using planner::OccupancyGrid;

std::vector<Point2> borderReflectors(const OccupancyGrid& known, double spacing_m) {
  const double r = known.resolution();
  const double W = known.width() * r, H = known.height() * r, d = r + 0.02;
  std::vector<Point2> out;
  for (double x = d; x < W - d; x += spacing_m) out.push_back({x, d}), out.push_back({x, H - d});
  for (double y = d + spacing_m; y < H - d; y += spacing_m) out.push_back({d, y}), out.push_back({W - d, y});
  return out;
}

SiteOptions siteOptions(const Scenario& sc, std::uint64_t seed, bool lockstep) {
  SiteOptions so;
  so.lockstep = lockstep;
  so.nav200.position_noise_m = sc.noise.nav200_position_m;
  so.nav200.heading_noise_rad = sc.noise.nav200_heading_rad;
  so.nav200.dropout_probability = sc.noise.nav200_dropout;
  so.nav200.seed = seed;
  return so;
}

OccupancyGrid truthGrid(const OccupancyGrid& known, int sub) {
  const double r = known.resolution();
  OccupancyGrid truth(known.width() * sub, known.height() * sub, r / sub, known.origin());
  for (int y = 0; y < truth.height(); ++y) {
    for (int x = 0; x < truth.width(); ++x) {
      const std::uint8_t c = known.cost({x / sub, y / sub});
      truth.setCost({x, y}, c >= planner::kInscribedCost && c != planner::kUnknownCost ? planner::kLethalCost
                                                                                        : planner::kFreeCost);
    }
  }
  return truth;
}

World buildWorld(const Scenario& s) {
  World world(truthGrid(s.known, s.truth_subdivision));
  for (const auto& b : s.boxes) world.addBox(b);
  for (const auto& m : s.moving) world.addMovingObstacle(m);
  for (const auto& p : s.reflectors) world.addReflector(p);
  for (const auto& v : s.vehicles) {
    SimVehicle sv;
    sv.name = v.name;
    sv.params = v.params;
    sv.pose = v.start;
    world.addVehicle(sv);
  }
  return world;
}

server::VehicleBody vehicleBody(const VehicleSpec& v) {
  server::VehicleBody b;
  b.length_m = v.params.length_m;
  b.width_m = v.params.width_m;
  b.wheel_base_m = v.params.wheel_base_m;
  b.wheel_radius_m = v.params.wheel_radius_m;
  b.gear_ratio = v.params.gear_ratio;
  b.scanner_x_m = v.params.scanner_x_m;
  b.max_speed_m_s = v.max_speed_m_s;
  return b;
}

// --- random scenarios ----------------------------------------------------------------------------

namespace {

/// Cells of the known map lethal, boxes burnt in, inflated by `clearance_m`: can a disc of that
/// radius get from a to b?
std::optional<std::vector<Point2>> route(const OccupancyGrid& known, const std::vector<HiddenBox>& boxes, Point2 a,
                                         Point2 b, double clearance_m) {
  OccupancyGrid base = known;
  for (const auto& box : boxes) {
    for (int y = 0; y < base.height(); ++y) {
      for (int x = 0; x < base.width(); ++x) {
        const Point2 c = base.cellCenter({x, y});
        const double h = base.resolution() / 2;
        if (c.x + h > box.min.x && c.x - h < box.max.x && c.y + h > box.min.y && c.y - h < box.max.y) {
          base.setCost({x, y}, planner::kLethalCost);
        }
      }
    }
  }
  planner::InflationOptions io;
  io.inscribed_radius_m = clearance_m;
  io.inflation_radius_m = clearance_m + 0.6;
  const OccupancyGrid costs = planner::Inflator(io, base.resolution()).inflate(base);
  const auto from = costs.worldToCell(a), to = costs.worldToCell(b);
  if (!from || !to) return std::nullopt;
  auto p = planner::makePlanner(planner::Algorithm::AStar, costs);
  p->setGoal(*to);
  p->setStart(*from);
  const auto r = p->plan();
  if (!r.found()) return std::nullopt;
  return r.world_path;
}

void fillCells(OccupancyGrid& g, int x0, int y0, int x1, int y1) {
  for (int y = std::max(0, y0); y < std::min(g.height(), y1); ++y) {
    for (int x = std::max(0, x0); x < std::min(g.width(), x1); ++x) g.setCost({x, y}, planner::kLethalCost);
  }
}

double clearanceAt(const OccupancyGrid& g, Point2 p, double radius) {
  // The distance to the nearest lethal cell, up to `radius`.
  double best = radius;
  const int n = static_cast<int>(std::ceil(radius / g.resolution()));
  const auto c = g.worldToCellClamped(p);
  for (int dy = -n; dy <= n; ++dy) {
    for (int dx = -n; dx <= n; ++dx) {
      const Cell q{c.x + dx, c.y + dy};
      if (!g.inBounds(q)) return 0.0;
      if (g.cost(q) != planner::kLethalCost) continue;
      const Point2 w = g.cellCenter(q);
      best = std::min(best, std::max(0.0, std::hypot(w.x - p.x, w.y - p.y) - g.resolution() / 2));
    }
  }
  return best;
}

}  // namespace

Scenario randomScenario(std::uint32_t seed, const RandomScenarioOptions& o) {
  planner::SplitMix64 rng(seed * 0x9E3779B9ULL + 17);
  const double res = 0.30;
  const int w = std::max(20, static_cast<int>(std::lround(o.width_m / res)));
  const int h = std::max(20, static_cast<int>(std::lround(o.height_m / res)));
  const auto uniform = [&](double lo, double hi) { return lo + (hi - lo) * rng.uniform(); };

  Scenario s;
  s.description = "seeded random scenario " + std::to_string(seed);
  s.known = OccupancyGrid(w, h, res);
  fillCells(s.known, 0, 0, w, 1);
  fillCells(s.known, 0, h - 1, w, h);
  fillCells(s.known, 0, 0, 1, h);
  fillCells(s.known, w - 1, 0, w, h);
  // Machines: rectangles 0.6-1.8 m a side, at least 1.5 m from each other and from the walls.
  struct Rect {
    int x0, y0, x1, y1;
  };
  std::vector<Rect> placed;
  const int gap = 5;
  for (int attempt = 0; attempt < 200 && static_cast<int>(placed.size()) < o.machines; ++attempt) {
    const int mw = 2 + rng.below(5), mh = 2 + rng.below(5);
    const int x0 = 1 + gap + rng.below(std::max(1, w - 2 - 2 * gap - mw));
    const int y0 = 1 + gap + rng.below(std::max(1, h - 2 - 2 * gap - mh));
    const Rect r{x0, y0, x0 + mw, y0 + mh};
    const bool clear = std::none_of(placed.begin(), placed.end(), [&](const Rect& q) {
      return r.x0 < q.x1 + gap && q.x0 < r.x1 + gap && r.y0 < q.y1 + gap && q.y0 < r.y1 + gap;
    });
    if (!clear) continue;
    placed.push_back(r);
    fillCells(s.known, r.x0, r.y0, r.x1, r.y1);
  }
  s.reflectors = borderReflectors(s.known);

  // Start and goal: free with 1 m clearance, at least 5 m apart (or as far as the floor allows).
  const auto freeSpot = [&]() {
    for (int attempt = 0; attempt < 500; ++attempt) {
      const Point2 p{uniform(1.2, w * res - 1.2), uniform(1.2, h * res - 1.2)};
      if (clearanceAt(s.known, p, 1.0) >= 1.0) return p;
    }
    return Point2{1.5, 1.5};
  };
  Point2 a = freeSpot(), b = freeSpot();
  for (int attempt = 0; attempt < 200 && std::hypot(a.x - b.x, a.y - b.y) < std::min(5.0, 0.5 * w * res); ++attempt) {
    b = freeSpot();
  }
  VehicleSpec v;
  v.name = "agv-1";
  v.start = {a.x, a.y, uniform(-3.14159, 3.14159)};
  v.goal = SimPose{b.x, b.y, uniform(-3.14159, 3.14159)};
  v.max_speed_m_s = o.max_speed_m_s;
  s.vehicles.push_back(v);

  // The path the vehicle will first plan (roughly): hidden boxes go on it, people cross it.
  const double clearance = 0.65;  // wider than the vehicle's 0.45 m: "a path exists" with margin
  const auto first = route(s.known, {}, a, b, clearance);
  if (first && first->size() > 6) {
    const auto& path = *first;
    const auto farFromEnds = [&](Point2 p) {
      return std::hypot(p.x - a.x, p.y - a.y) > 1.8 && std::hypot(p.x - b.x, p.y - b.y) > 1.8;
    };
    for (int i = 0; i < o.hidden_boxes; ++i) {
      for (int attempt = 0; attempt < 20; ++attempt) {
        const Point2 c = path[path.size() / 5 + static_cast<std::size_t>(rng.below(static_cast<int>(std::max<std::size_t>(1, path.size() * 3 / 5))))];
        if (!farFromEnds(c)) continue;
        const double half = uniform(0.2, 0.5);
        HiddenBox box{{c.x - half + uniform(-0.2, 0.2), c.y - half + uniform(-0.2, 0.2)}, {}};
        box.max = {box.min.x + 2 * half, box.min.y + 2 * half};
        auto boxes = s.boxes;
        boxes.push_back(box);
        if (!route(s.known, boxes, a, b, clearance)) continue;  // keep a way around
        s.boxes.push_back(box);
        break;
      }
    }
    for (int i = 0; i < o.moving; ++i) {
      for (int attempt = 0; attempt < 20; ++attempt) {
        const std::size_t k = path.size() / 4 + static_cast<std::size_t>(rng.below(static_cast<int>(std::max<std::size_t>(1, path.size() / 2))));
        const Point2 c = path[k], n = path[std::min(path.size() - 1, k + 1)], p = path[k > 0 ? k - 1 : 0];
        if (!farFromEnds(c)) continue;
        const double dx = n.x - p.x, dy = n.y - p.y, len = std::hypot(dx, dy);
        if (len <= 0) continue;
        // Walks across the path, 1.6 m each side, where the floor is clear.
        const Point2 e1{c.x - dy / len * 1.6, c.y + dx / len * 1.6}, e2{c.x + dy / len * 1.6, c.y - dx / len * 1.6};
        bool clear = true;
        for (double t = 0; t <= 1.0; t += 0.1) {
          if (clearanceAt(s.known, {e1.x + t * (e2.x - e1.x), e1.y + t * (e2.y - e1.y)}, 0.35) < 0.35) clear = false;
        }
        if (!clear) continue;
        MovingObstacle m;
        m.radius_m = 0.25;
        m.speed_m_s = uniform(0.3, 0.6);
        m.waypoints = {e1, e2};
        s.moving.push_back(m);
        break;
      }
    }
  }
  if (o.unreachable) {
    // A closed square of hidden boxes around the goal, 0.9 m from it.
    const double r = 0.9, t = 0.2;
    s.boxes.push_back({{b.x - r - t, b.y - r - t}, {b.x + r + t, b.y - r}});
    s.boxes.push_back({{b.x - r - t, b.y + r}, {b.x + r + t, b.y + r + t}});
    s.boxes.push_back({{b.x - r - t, b.y - r}, {b.x - r, b.y + r}});
    s.boxes.push_back({{b.x + r, b.y - r}, {b.x + r + t, b.y + r}});
  }
  s.expect_reachable = route(s.known, s.boxes, a, b, clearance).has_value();
  s.noise.nav200_dropout = 0.05;
  s.timeout_s = 120.0;
  s.blocked_timeout_s = 6.0;
  return s;
}

}  // namespace agv::sim
