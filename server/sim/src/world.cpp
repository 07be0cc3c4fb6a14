#include "agv/sim/world.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <numbers>
#include <span>
#include <utility>

namespace agv::sim {

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

double cross(Point2 a, Point2 b) { return a.x * b.y - a.y * b.x; }

/// Distance along the ray (origin o, unit direction d) to segment [a, b], or infinity.
double raySegment(Point2 o, Point2 d, Point2 a, Point2 b) {
  const Point2 e{b.x - a.x, b.y - a.y};
  const double denom = cross(d, e);
  if (std::abs(denom) < 1e-12) return kInf;
  const Point2 ao{a.x - o.x, a.y - o.y};
  const double t = cross(ao, e) / denom;
  const double u = cross(ao, d) / denom;
  return (t >= 0 && u >= 0 && u <= 1) ? t : kInf;
}

/// Distance along the ray to a disc, or infinity.
double rayDisc(Point2 o, Point2 d, Point2 c, double r) {
  const Point2 oc{o.x - c.x, o.y - c.y};
  const double b = oc.x * d.x + oc.y * d.y;
  const double cc = oc.x * oc.x + oc.y * oc.y - r * r;
  const double disc = b * b - cc;
  if (disc < 0) return kInf;
  const double s = std::sqrt(disc);
  const double t0 = -b - s, t1 = -b + s;
  if (t0 >= 0) return t0;
  return t1 >= 0 ? 0.0 : kInf;  // the origin inside the disc
}

bool insidePolygon(std::span<const Point2> poly, Point2 p) {
  bool in = false;
  for (std::size_t i = 0, j = poly.size() - 1; i < poly.size(); j = i++) {
    const Point2 a = poly[i], b = poly[j];
    if ((a.y > p.y) != (b.y > p.y) && p.x < (b.x - a.x) * (p.y - a.y) / (b.y - a.y) + a.x) in = !in;
  }
  return in;
}

double segmentPointDistance(Point2 a, Point2 b, Point2 p) {
  const double len2 = (b.x - a.x) * (b.x - a.x) + (b.y - a.y) * (b.y - a.y);
  double t = len2 > 0 ? ((p.x - a.x) * (b.x - a.x) + (p.y - a.y) * (b.y - a.y)) / len2 : 0.0;
  t = std::clamp(t, 0.0, 1.0);
  return std::hypot(a.x + t * (b.x - a.x) - p.x, a.y + t * (b.y - a.y) - p.y);
}

}  // namespace

std::array<Point2, 4> footprint(const SimVehicle& v) {
  const double c = std::cos(v.pose.theta), s = std::sin(v.pose.theta);
  const double hl = v.params.length_m / 2, hw = v.params.width_m / 2;
  std::array<Point2, 4> out;
  std::size_t k = 0;
  for (const auto& [lx, ly] : {std::pair{hl, -hw}, std::pair{hl, hw}, std::pair{-hl, hw}, std::pair{-hl, -hw}}) {
    out[k++] = {v.pose.x + c * lx - s * ly, v.pose.y + s * lx + c * ly};
  }
  return out;
}

namespace {

bool stopsRay(std::uint8_t c) { return c == planner::kLethalCost || c == planner::kInscribedCost; }

}  // namespace

World::World(OccupancyGrid truth) { replaceTruth(std::move(truth)); }

void World::markBlocks(int x0, int y0, int x1, int y1) {
  for (int y = std::max(0, y0); y <= std::min(truth_.height() - 1, y1); ++y) {
    for (int x = std::max(0, x0); x <= std::min(truth_.width() - 1, x1); ++x) {
      if (stopsRay(truth_.cost({x, y}))) blocked_[static_cast<std::size_t>((y / kBlock) * blocks_x_ + x / kBlock)] = 1;
    }
  }
}

void World::addBox(const HiddenBox& box) {
  boxes_.push_back(box);
  const auto a = truth_.worldToCellClamped(box.min), b = truth_.worldToCellClamped(box.max);
  for (int y = std::min(a.y, b.y); y <= std::max(a.y, b.y); ++y) {
    for (int x = std::min(a.x, b.x); x <= std::max(a.x, b.x); ++x) truth_.setCost({x, y}, planner::kLethalCost);
  }
  markBlocks(std::min(a.x, b.x), std::min(a.y, b.y), std::max(a.x, b.x), std::max(a.y, b.y));
}

void World::replaceTruth(OccupancyGrid truth) {
  truth_ = std::move(truth);
  boxes_.clear();
  moving_.clear();
  blocks_x_ = (truth_.width() + kBlock - 1) / kBlock;
  blocked_.assign(static_cast<std::size_t>(blocks_x_) * static_cast<std::size_t>((truth_.height() + kBlock - 1) / kBlock), 0);
  markBlocks(0, 0, truth_.width() - 1, truth_.height() - 1);
}

void World::addMovingObstacle(MovingObstacle o) {
  if (!o.waypoints.empty()) {
    o.position = o.waypoints.front();
    o.next = o.waypoints.size() > 1 ? 1 : 0;
  }
  moving_.push_back(std::move(o));
}

std::size_t World::addVehicle(SimVehicle v) {
  vehicles_.push_back(std::move(v));
  return vehicles_.size() - 1;
}

void World::step(double dt) {
  stepObstacles(dt);
  for (std::size_t i = 0; i < vehicles_.size(); ++i) driveVehicle(i, vehicles_[i].left_rpm, vehicles_[i].right_rpm, dt);
}

void World::stepObstacles(double dt) {
  time_s_ += dt;
  for (MovingObstacle& o : moving_) {
    double left = o.speed_m_s * dt;
    // Waypoints that all coincide are a person standing: no step of a zero-length round would
    // ever use up the distance left (this loop hung before).
    double round_m = 0.0;
    for (std::size_t k = 0; k < o.waypoints.size(); ++k) {
      const Point2 a = o.waypoints[k], b = o.waypoints[(k + 1) % o.waypoints.size()];
      round_m += std::hypot(b.x - a.x, b.y - a.y);
    }
    if (!(round_m > 1e-9)) continue;
    left = std::fmod(left, round_m);
    while (left > 0 && o.waypoints.size() > 1) {
      const Point2 target = o.waypoints[o.next];
      const double d = std::hypot(target.x - o.position.x, target.y - o.position.y);
      if (d <= left) {
        o.position = target;
        left -= d;
        o.next = (o.next + 1) % o.waypoints.size();
      } else {
        o.position.x += (target.x - o.position.x) / d * left;
        o.position.y += (target.y - o.position.y) / d * left;
        left = 0;
      }
    }
  }
}

double SimVehicle::forwardSpeed() const {
  const double k = 2.0 * std::numbers::pi * params.wheel_radius_m / (60.0 * params.gear_ratio);
  return 0.5 * (left_rpm - right_rpm) * k;  // the right motor mirrored
}

void World::driveVehicle(std::size_t i, double left_rpm, double right_rpm, double dt) {
  SimVehicle& v = vehicles_[i];
  v.left_rpm = left_rpm;
  v.right_rpm = right_rpm;
  // Wheel surface speeds from motor speeds (the right motor mirrored).
  const double k = 2.0 * std::numbers::pi * v.params.wheel_radius_m / (60.0 * v.params.gear_ratio);
  const double vl = left_rpm * k, vr = -right_rpm * k;
  const double lin = 0.5 * (vl + vr), ang = (vr - vl) / v.params.wheel_base_m;
  const double mid = v.pose.theta + 0.5 * ang * dt;
  v.pose.x += lin * std::cos(mid) * dt;
  v.pose.y += lin * std::sin(mid) * dt;
  v.pose.theta = std::remainder(v.pose.theta + ang * dt, 2.0 * std::numbers::pi);
  v.distance_m += std::abs(lin) * dt;
}

double World::raycast(Point2 from, double angle, double max_range, std::optional<std::size_t> ignore) const {
  const Point2 d{std::cos(angle), std::sin(angle)};
  double best = kInf;
  // Truth grid: exact traversal in cell coordinates (u along columns, v along rows downwards).
  const double res = truth_.resolution();
  const Point2 o = truth_.origin();
  const double h = truth_.height();
  double u = (from.x - o.x) / res, vv = h - (from.y - o.y) / res;
  const double du = d.x, dv = -d.y;  // per metre / res
  int cx = static_cast<int>(std::floor(u)), cy = static_cast<int>(std::floor(vv));
  const int sx = du > 0 ? 1 : -1, sy = dv > 0 ? 1 : -1;
  const double tdx = du != 0 ? std::abs(res / du) : kInf, tdy = dv != 0 ? std::abs(res / dv) : kInf;
  double tx = du != 0 ? ((sx > 0 ? (cx + 1 - u) : (u - cx)) * tdx) : kInf;
  double ty = dv != 0 ? ((sy > 0 ? (cy + 1 - vv) : (vv - cy)) * tdy) : kInf;
  double t = 0.0;
  while (t <= max_range) {
    if (!truth_.inBounds({cx, cy})) break;
    if (blockEmpty(cx, cy)) {
      // Out of the block in one step: the crossings of its last column and row lines are known
      // (the next crossings plus whole cell widths); the lines crossed on the way are counted,
      // ties broken as the cell-by-cell walk below breaks them (a row line first).
      const int bx = cx / kBlock * kBlock, by = cy / kBlock * kBlock;
      const int kx = sx > 0 ? bx + kBlock - cx : cx - bx + 1, ky = sy > 0 ? by + kBlock - cy : cy - by + 1;
      const double out_x = std::isinf(tdx) ? kInf : tx + (kx - 1) * tdx;
      const double out_y = std::isinf(tdy) ? kInf : ty + (ky - 1) * tdy;
      if (out_x < out_y) {
        const int m = std::min(ky - 1, ty <= out_x ? static_cast<int>(std::floor((out_x - ty) / tdy)) + 1 : 0);
        cy += sy * m;
        if (m > 0) ty += m * tdy;  // (an infinite step times 0 is not 0)
        cx += sx * kx;
        tx += kx * tdx;
        t = out_x;
      } else {
        const int m = std::min(kx - 1, tx < out_y ? static_cast<int>(std::ceil((out_y - tx) / tdx)) : 0);
        cx += sx * m;
        if (m > 0) tx += m * tdx;
        cy += sy * ky;
        ty += ky * tdy;
        t = out_y;
      }
      continue;
    }
    if (stopsRay(truth_.cost({cx, cy}))) {
      best = t;
      break;
    }
    if (tx < ty) {
      t = tx;
      tx += tdx;
      cx += sx;
    } else {
      t = ty;
      ty += tdy;
      cy += sy;
    }
  }
  for (const MovingObstacle& m : moving_) best = std::min(best, rayDisc(from, d, m.position, m.radius_m));
  for (std::size_t i = 0; i < vehicles_.size(); ++i) {
    if (ignore && *ignore == i) continue;
    // Most rays pass most vehicles by: the circle round the body says so before its outline is
    // worked out (a scan is 541 rays, each past every other vehicle of the site).
    const SimVehicle& v = vehicles_[i];
    const double radius2 = 0.25 * (v.params.length_m * v.params.length_m + v.params.width_m * v.params.width_m);
    const double across = (v.pose.x - from.x) * d.y - (v.pose.y - from.y) * d.x;
    if (across * across > radius2) continue;
    const double along = (v.pose.x - from.x) * d.x + (v.pose.y - from.y) * d.y, radius = std::sqrt(radius2);
    if (along < -radius || along - radius > std::min(best, max_range)) continue;
    const auto fp = footprint(v);
    for (std::size_t k = 0; k < fp.size(); ++k) best = std::min(best, raySegment(from, d, fp[k], fp[(k + 1) % fp.size()]));
  }
  return best <= max_range ? best : kInf;
}

int World::visibleReflectors(Point2 from, double range_m, std::optional<std::size_t> ignore) const {
  int n = 0;
  for (const Point2 r : reflectors_) {
    const double d = std::hypot(r.x - from.x, r.y - from.y);
    if (d > range_m || d < 0.05) continue;
    const double hit = raycast(from, std::atan2(r.y - from.y, r.x - from.x), d, ignore);
    if (hit >= d - truth_.resolution()) ++n;  // nothing in between (the reflector may sit on a wall)
  }
  return n;
}

World::Contact World::contact(std::size_t i) const {
  const SimVehicle& v = vehicles_[i];
  const auto fp = footprint(v);
  double minx = kInf, miny = kInf, maxx = -kInf, maxy = -kInf;
  for (const Point2 p : fp) {
    minx = std::min(minx, p.x);
    miny = std::min(miny, p.y);
    maxx = std::max(maxx, p.x);
    maxy = std::max(maxy, p.y);
  }
  const auto a = truth_.worldToCellClamped({minx, miny}), b = truth_.worldToCellClamped({maxx, maxy});
  for (int y = std::min(a.y, b.y); y <= std::max(a.y, b.y); ++y) {
    for (int x = std::min(a.x, b.x); x <= std::max(a.x, b.x); ++x) {
      if (truth_.cost({x, y}) != planner::kLethalCost) continue;
      if (insidePolygon(fp, truth_.cellCenter({x, y}))) return Contact::Static;
    }
  }
  for (const MovingObstacle& m : moving_) {
    if (insidePolygon(fp, m.position)) return Contact::Moving;
    for (std::size_t k = 0; k < fp.size(); ++k) {
      if (segmentPointDistance(fp[k], fp[(k + 1) % fp.size()], m.position) < m.radius_m) return Contact::Moving;
    }
  }
  const double reach = 0.5 * std::hypot(v.params.length_m, v.params.width_m);
  for (std::size_t j = 0; j < vehicles_.size(); ++j) {
    if (j == i) continue;
    const SimVehicle& w = vehicles_[j];
    if (std::hypot(w.pose.x - v.pose.x, w.pose.y - v.pose.y) > reach + 0.5 * std::hypot(w.params.length_m, w.params.width_m)) continue;
    const auto other = footprint(w);
    for (const Point2 p : other) {
      if (insidePolygon(fp, p)) return Contact::Vehicle;
    }
    for (const Point2 p : fp) {
      if (insidePolygon(other, p)) return Contact::Vehicle;
    }
  }
  return Contact::None;
}

bool World::collides(std::size_t i) const { return contact(i) != Contact::None; }

SimPose World::scannerPose(std::size_t i) const {
  const SimVehicle& v = vehicles_[i];
  return {v.pose.x + std::cos(v.pose.theta) * v.params.scanner_x_m, v.pose.y + std::sin(v.pose.theta) * v.params.scanner_x_m,
          v.pose.theta};
}

}  // namespace agv::sim
