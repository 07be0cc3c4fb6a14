// Traffic control: the claim table's properties (exclusive, released cells free), claims along
// paths by priority, the wait-for graph (chains end, every cycle broken), yielding and zones.
#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <map>
#include <random>
#include <set>

#include "agv/planner/inflation.hpp"
#include "agv/planner/planner.hpp"
#include "agv/server/traffic.hpp"

using agv::planner::kLethalCost;
using agv::planner::OccupancyGrid;
using agv::planner::Point2;
using agv::planner::Pose2;
using agv::server::ClaimTable;
using agv::server::TrafficControl;
using agv::server::TrafficInput;
using agv::server::TrafficOptions;
using agv::server::TrafficRound;
using agv::server::TrafficZone;

namespace {

/// An open hall of w x h cells of 0.3 m.
OccupancyGrid hall(int w, int h) { return OccupancyGrid(w, h, 0.3); }

/// An aisle 1.5 m wide (5 cells, rows 8..12) along y = 3 from x = 6 to 18 m, walls either side,
/// open halls at both ends.
OccupancyGrid oneLaneAisle() {
  OccupancyGrid g = hall(80, 20);
  for (int x = 20; x < 60; ++x) {
    for (int y = 0; y < 20; ++y) {
      if (y < 8 || y > 12) g.setCost({x, y}, kLethalCost);
    }
  }
  return g;
}

/// An aisle 3 m wide (10 cells, rows 7..16) from x = 6 to 18 m, walls either side, open halls
/// at both ends; inflated as the site map is (a vehicle's centre keeps 0.55 m off a wall).
OccupancyGrid wideAisle() {
  OccupancyGrid g = hall(80, 24);
  for (int x = 20; x < 60; ++x) {
    for (int y = 0; y < 24; ++y) {
      if (y < 7 || y > 16) g.setCost({x, y}, kLethalCost);
    }
  }
  agv::planner::InflationOptions o;
  o.inscribed_radius_m = 0.55;
  return agv::planner::Inflator(o, 0.3).inflate(g);
}

/// A straight path from a to b, a point every 0.05 m.
std::vector<Point2> line(Point2 a, Point2 b) {
  std::vector<Point2> out;
  const double len = std::hypot(b.x - a.x, b.y - a.y);
  const int n = std::max(1, static_cast<int>(std::ceil(len / 0.05)));
  for (int i = 0; i <= n; ++i) {
    const double u = static_cast<double>(i) / n;
    out.push_back({a.x + u * (b.x - a.x), a.y + u * (b.y - a.y)});
  }
  return out;
}

TrafficInput driving(std::string id, Point2 from, Point2 to, std::int64_t priority, std::int64_t age, double speed = 0.5) {
  TrafficInput v;
  v.id = std::move(id);
  v.pose = {from.x, from.y, std::atan2(to.y - from.y, to.x - from.x)};
  v.path = line(from, to);
  v.driving = true;
  v.speed_m_s = speed;
  v.priority = priority;
  v.age = age;
  return v;
}

TrafficInput idle(std::string id, Point2 at) {
  TrafficInput v;
  v.id = std::move(id);
  v.pose = {at.x, at.y, 0.0};
  v.priority = INT64_MIN;
  return v;
}

/// No cell is in two vehicles' claims, and the table agrees with the decisions.
void requireExclusive(const TrafficRound& r, const ClaimTable& table) {
  std::map<std::size_t, std::size_t> owner;
  for (std::size_t i = 0; i < r.vehicles.size(); ++i) {
    for (const std::size_t c : r.vehicles[i].cells) {
      const auto [it, fresh] = owner.emplace(c, i);
      REQUIRE(fresh);
      REQUIRE(table.owner(c) == i);
    }
  }
  REQUIRE(table.claimed() == owner.size());
}

}  // namespace

TEST_CASE("traffic: the claim table against a model, random operations: exclusive, a released cell is free") {
  std::mt19937 rng(7);
  ClaimTable t(20, 20);
  std::map<std::size_t, std::uint32_t> model;
  for (int op = 0; op < 20000; ++op) {
    const std::size_t cell = rng() % 400;
    const auto v = static_cast<std::uint32_t>(rng() % 5);
    switch (rng() % 4) {
      case 0: {
        const bool expect = !model.count(cell) || model[cell] == v;
        REQUIRE(t.claim(cell, v) == expect);
        if (expect) model[cell] = v;
        break;
      }
      case 1:
        t.release(cell, v);
        if (model.count(cell) && model[cell] == v) model.erase(cell);
        REQUIRE((t.owner(cell) == ClaimTable::kNone) == !model.count(cell));
        break;
      case 2: {
        std::vector<std::size_t> cells{cell, (cell + 1) % 400, (cell + 21) % 400};
        bool expect = true;
        for (const auto c : cells) expect = expect && (!model.count(c) || model[c] == v);
        std::uint32_t blocker = ClaimTable::kNone;
        REQUIRE(t.claimAll(cells, v, &blocker) == expect);
        if (expect) {
          for (const auto c : cells) model[c] = v;
        } else {
          REQUIRE(blocker != v);
          REQUIRE(blocker != ClaimTable::kNone);
        }
        break;
      }
      default:
        if (rng() % 50 == 0) {
          t.releaseAll(v);
          std::erase_if(model, [v](const auto& kv) { return kv.second == v; });
        }
    }
    if (op % 997 == 0) {
      for (std::size_t c = 0; c < 400; ++c) REQUIRE(t.owner(c) == (model.count(c) ? model[c] : ClaimTable::kNone));
      for (std::uint32_t v2 = 0; v2 < 5; ++v2) {
        std::vector<std::size_t> expect;
        for (const auto& [c, o] : model) {
          if (o == v2) expect.push_back(c);
        }
        REQUIRE(t.cellsOf(v2) == expect);
      }
    }
  }
}

TEST_CASE("traffic: random fleets: claims never overlap, every chain of waits ends, every cycle has one to yield") {
  std::mt19937 rng(11);
  TrafficControl tc(hall(60, 60));
  std::uniform_real_distribution<double> pos(1.0, 17.0);
  int cycles = 0, yields = 0;
  for (int trial = 0; trial < 300; ++trial) {
    std::vector<TrafficInput> in;
    const int n = 2 + static_cast<int>(rng() % 8);
    for (int i = 0; i < n; ++i) {
      const Point2 a{pos(rng), pos(rng)};
      const std::string name = std::string(1, 'v') + std::to_string(i);
      if (rng() % 4 == 0) {
        in.push_back(idle(name, a));
      } else {
        const Point2 b{pos(rng), pos(rng)};
        in.push_back(driving(name, a, b, static_cast<std::int64_t>(rng() % 3), i, 0.1 * static_cast<double>(rng() % 10)));
      }
    }
    const TrafficRound r = tc.settle(in);
    requireExclusive(r, tc.claims());
    for (std::size_t i = 0; i < in.size(); ++i) {
      const auto& d = r.vehicles[i];
      if (d.waiting_for) REQUIRE(*d.waiting_for != i);
      if (d.yield_to) {
        ++yields;
        REQUIRE(*d.yield_to != i);
        // It yields to one that waits on it; or, waiting on an idle one that is boxed in behind
        // it, it backs off for that one to leave.
        if (d.way_out) {
          REQUIRE(d.waiting_for == *d.yield_to);
          REQUIRE_FALSE(in[*d.yield_to].driving);
          REQUIRE(r.vehicles[*d.yield_to].yield_to == i);
        } else {
          REQUIRE(r.vehicles[*d.yield_to].waiting_for == i);
        }
        REQUIRE(d.aside);
      }
      // The claim along the path never passes the path's end, and stops where it says.
      if (in[i].driving) {
        REQUIRE(d.claimed_ahead_m >= 0.0);
        REQUIRE(d.stop_at);
      }
    }
    for (const auto& cycle : r.deadlocks) {
      ++cycles;
      REQUIRE(cycle.size() >= 2);
      // Following the waits from any vehicle of the cycle comes back to it.
      for (const std::size_t c : cycle) REQUIRE(r.vehicles[c].waiting);
      const std::size_t yielding = static_cast<std::size_t>(
          std::count_if(cycle.begin(), cycle.end(), [&](std::size_t c) { return r.vehicles[c].yield_to.has_value(); }));
      // Broken by exactly one (in an open hall there is always room to step aside).
      REQUIRE(yielding == 1);
    }
  }
  CHECK(cycles > 0);  // the trials did produce deadlocks to break
  CHECK(yields > 0);
}

TEST_CASE("traffic: head-on in a one-lane aisle: a deadlock at once, the lower priority backs out of the other's way") {
  const OccupancyGrid g = oneLaneAisle();
  TrafficControl tc(g);
  const double ay = g.cellCenter({0, 10}).y;
  std::vector<TrafficInput> in{driving("high", {9.0, ay}, {20.0, ay}, 5, 1), driving("low", {12.0, ay}, {2.0, ay}, 0, 2)};
  const TrafficRound r = tc.settle(in);
  requireExclusive(r, tc.claims());
  REQUIRE(r.deadlocks.size() == 1);
  CHECK(r.vehicles[0].waiting_for == 1u);
  CHECK(r.vehicles[1].waiting_for == 0u);
  CHECK_FALSE(r.vehicles[0].yield_to);
  REQUIRE(r.vehicles[1].yield_to == 0u);
  REQUIRE(r.vehicles[1].aside);
  // Out of the aisle, the way it came from (the other's way runs on to x = 20).
  const Point2 aside = *r.vehicles[1].aside;
  CHECK((aside.x > 18.0 || std::abs(aside.y - ay) > 1.5));
  // The claims keep the vehicles apart: neither claims up to the other.
  CHECK(r.vehicles[0].claimed_ahead_m < 3.0 - 0.8);
  CHECK(r.vehicles[1].claimed_ahead_m < 3.0 - 0.8);
}

TEST_CASE("traffic: head-on, one that failed lately to make way for the other is not asked again: the other makes way") {
  const OccupancyGrid g = oneLaneAisle();
  TrafficControl tc(g);
  const double ay = g.cellCenter({0, 10}).y;
  std::vector<TrafficInput> in{driving("high", {9.0, ay}, {20.0, ay}, 5, 1), driving("low", {12.0, ay}, {2.0, ay}, 0, 2)};
  in[1].failed_to_yield_to = {0};
  const TrafficRound r = tc.settle(in);
  requireExclusive(r, tc.claims());
  REQUIRE(r.deadlocks.size() == 1);
  CHECK_FALSE(r.vehicles[1].yield_to);
  REQUIRE(r.vehicles[0].yield_to == 1u);
  REQUIRE(r.vehicles[0].aside);
  // Out of the aisle the way "high" came from (west of x = 6, "low" drives on to x = 2 only at
  // the aisle's mouth), or off its axis.
  const Point2 aside = *r.vehicles[0].aside;
  CHECK((aside.x < 6.0 || std::abs(aside.y - ay) > 1.5));
  // One that failed for a third vehicle, not in the cycle, is asked as before.
  in.push_back(idle("far", {3.0, 3.0}));
  in[1].failed_to_yield_to = {2};
  const TrafficRound r2 = tc.settle(in);
  REQUIRE(r2.deadlocks.size() == 1);
  CHECK(r2.vehicles[1].yield_to == 0u);
  CHECK_FALSE(r2.vehicles[0].yield_to);
}

TEST_CASE("traffic: a dead end held from inside, its mouth held from outside: the one outside makes way, not through itself") {
  // A one-lane aisle from x = 6 m into a dead end at x = 18 m, its east half a single-vehicle
  // zone. "inside" has done its work there and must leave west; "mouth" waits to enter, with an
  // idle "behind" in the aisle at its back. The one inside has the lower priority, but its only
  // way out leads through "mouth", the very one it would make way for: it is not sent that way.
  OccupancyGrid g = oneLaneAisle();
  for (int x = 60; x < 80; ++x) {
    for (int y = 0; y < 20; ++y) g.setCost({x, y}, kLethalCost);
  }
  TrafficOptions o;
  o.single_vehicle_zones.push_back(TrafficZone{"dead end", 12.0, 2.4, 18.0, 3.9});
  TrafficControl tc(g, o);
  const double ay = g.cellCenter({0, 10}).y;
  std::vector<TrafficInput> in{driving("inside", {13.0, ay}, {2.0, ay}, 0, 2, 0.0),
                               driving("mouth", {10.6, ay}, {16.0, ay}, 5, 1, 0.0), idle("behind", {7.4, ay})};
  const TrafficRound r = tc.settle(in);
  requireExclusive(r, tc.claims());
  REQUIRE(r.deadlocks.size() == 1);
  CHECK(r.vehicles[0].waiting_for == 1u);
  CHECK(r.vehicles[1].waiting_for == 0u);
  CHECK_FALSE(r.vehicles[0].yield_to);
  REQUIRE(r.vehicles[1].yield_to == 0u);
  REQUIRE(r.vehicles[1].aside);
  // Back out of the aisle, past "behind" (which is asked to make way in turn), off the way out.
  CHECK(r.vehicles[1].aside_through);
  const Point2 aside = *r.vehicles[1].aside;
  CHECK((aside.x < 6.0 && std::abs(aside.y - ay) > 1.0));
  // The walk that would pass through "mouth" finds nothing for "inside"; one that may pass
  // through it does (the place aside it used to be sent to).
  std::vector<std::size_t> way = tc.sweptCells(in[1].path, 1e9, in[1].half_length_m, in[1].half_width_m);
  CHECK_FALSE(tc.aside(in[0], way, 0, TrafficControl::AsideWalk::Through, 4000, {}, 1).has_value());
  CHECK(tc.aside(in[0], way, 0, TrafficControl::AsideWalk::Through).has_value());

  // Idle inside, boxed in by the one at the mouth that waits for it: that one backs off out of
  // the aisle, clear of the way out, and the one inside then leaves past it to a place outside.
  in[0] = idle("inside", {13.0, ay});
  in.pop_back();
  const TrafficRound b = tc.settle(in);
  requireExclusive(b, tc.claims());
  CHECK(b.deadlocks.empty());
  REQUIRE(b.vehicles[1].waiting_for == 0u);
  REQUIRE(b.vehicles[1].yield_to == 0u);
  CHECK(b.vehicles[1].way_out);
  REQUIRE(b.vehicles[1].aside);
  REQUIRE(b.vehicles[0].yield_to == 1u);
  REQUIRE(b.vehicles[0].aside);
  const Point2 back = *b.vehicles[1].aside, out = *b.vehicles[0].aside;
  CHECK(back.x < 6.0);
  CHECK(out.x < 6.0);
  // Apart: both stand in the hall with their claims off each other.
  CHECK(std::hypot(back.x - out.x, back.y - out.y) > 1.5);
  // Without the one at the mouth in the way there is no backing off: the one inside goes.
  in[1] = driving("mouth", {3.0, ay - 1.8}, {16.0, ay}, 5, 1, 0.0);
  const TrafficRound c = tc.settle(in);
  CHECK_FALSE(c.vehicles[1].way_out);
}

TEST_CASE("traffic: a place aside is one the vehicle's claim can reach past the others, not only its centre") {
  // A wall across the hall at x = 10 m with a gap 2.4 m wide; another vehicle stands in the gap,
  // leaving slots either side that a centre fits through but a claim (half width + margin) does not.
  OccupancyGrid g = hall(60, 40);
  const int wall = 33, gap_lo = 16, gap_hi = 23;  // cells 16..23: y 4.8 .. 7.2 m
  for (int y = 0; y < 40; ++y) {
    if (y < gap_lo || y > gap_hi) g.setCost({wall, y}, kLethalCost);
  }
  TrafficControl tc(g);
  const double gy = (g.cellCenter({0, gap_lo}).y + g.cellCenter({0, gap_hi}).y) / 2;
  TrafficInput v = idle("v", {6.0, gy});
  TrafficInput plug = idle("plug", {g.cellCenter({wall, 0}).x, gy});
  plug.pose.theta = 0.0;  // lengthwise through the gap: its claim is 1.3 m wide of the 2.4 m
  tc.settle({v, plug});
  // Every cell west of the wall is to be kept clear: the only places are beyond the gap.
  std::vector<std::size_t> west;
  for (int y = 0; y < 40; ++y) {
    for (int x = 0; x < wall; ++x) west.push_back(g.index({x, y}));
  }
  const auto loose = tc.aside(v, west, 0, TrafficControl::AsideWalk::Squeeze);
  REQUIRE(loose.has_value());
  CHECK(loose->x > g.cellCenter({wall, 0}).x);
  CHECK_FALSE(tc.aside(v, west, 0, TrafficControl::AsideWalk::Clear).has_value());
  // With the gap free, the strict walk finds the same side.
  tc.settle({v});
  const auto strict = tc.aside(v, west, 0, TrafficControl::AsideWalk::Clear);
  REQUIRE(strict.has_value());
  CHECK(strict->x > g.cellCenter({wall, 0}).x);
}

TEST_CASE("traffic: at a crossing the higher priority goes first, the other waits short of it, no deadlock") {
  TrafficControl tc(hall(60, 60));
  std::vector<TrafficInput> in{driving("east", {3.0, 9.0}, {15.0, 9.0}, 1, 2), driving("north", {9.0, 7.0}, {9.0, 16.0}, 3, 1)};
  // "north" is 2 m below the crossing, "east" 6 m left of it: both claim towards it.
  in[0].pose.x = 6.5;
  in[0].path = line({6.5, 9.0}, {15.0, 9.0});
  const TrafficRound r = tc.settle(in);
  requireExclusive(r, tc.claims());
  CHECK(r.deadlocks.empty());
  CHECK_FALSE(r.vehicles[1].waiting);
  CHECK(r.vehicles[0].waiting_for == 1u);
  CHECK_FALSE(r.vehicles[0].yield_to);  // the other drives on: it waits, no one yields
  CHECK_FALSE(r.vehicles[1].yield_to);
  // Swapped priorities: the other way round.
  in[0].priority = 9;
  const TrafficRound r2 = tc.settle(in);
  CHECK_FALSE(r2.vehicles[0].waiting);
  CHECK(r2.vehicles[1].waiting_for == 0u);
}

TEST_CASE("traffic: an idle vehicle in the way yields, the chain of waits ends at it") {
  TrafficControl tc(hall(60, 60));
  std::vector<TrafficInput> in{driving("a", {2.0, 9.0}, {15.0, 9.0}, 0, 1), driving("b", {4.5, 9.0}, {15.0, 9.0}, 0, 2, 0.0),
                               idle("c", {7.0, 9.0})};
  // b waits for c (idle, in its way), a behind b waits for b.
  in[1].speed_m_s = 0.0;
  const TrafficRound r = tc.settle(in);
  requireExclusive(r, tc.claims());
  CHECK(r.deadlocks.empty());
  CHECK(r.vehicles[1].waiting_for == 2u);
  REQUIRE(r.vehicles[2].yield_to == 1u);
  REQUIRE(r.vehicles[2].aside);
  CHECK(std::abs(r.vehicles[2].aside->y - 9.0) > 0.6);  // off the line both drive
  CHECK_FALSE(r.vehicles[1].yield_to);
  CHECK_FALSE(r.vehicles[0].yield_to);
}

TEST_CASE("traffic: claims follow reported progress: cells passed are released, a late vehicle keeps what is ahead") {
  TrafficControl tc(hall(60, 60));
  auto v = driving("a", {2.0, 9.0}, {15.0, 9.0}, 0, 1);
  const auto first = tc.settle({v}).vehicles[0];
  const auto again = tc.settle({v}).vehicles[0];  // no progress: the same claim, however long
  CHECK(first.cells == again.cells);
  const auto start = tc.footprintCells(v.pose, v.half_length_m, v.half_width_m);
  v.pose.x = 6.0;
  v.path = line({6.0, 9.0}, {15.0, 9.0});
  const auto later = tc.settle({v}).vehicles[0];
  for (const auto c : start) {
    CHECK_FALSE(std::binary_search(later.cells.begin(), later.cells.end(), c));
    CHECK(tc.claims().owner(c) == ClaimTable::kNone);
  }
  // The claim ahead covers the braking distance and the look-ahead.
  CHECK(later.claimed_ahead_m >= tc.options().lookahead_m);
}

TEST_CASE("traffic: a single-vehicle zone is held whole by the vehicle inside, the next waits at its edge") {
  TrafficOptions o;
  o.single_vehicle_zones.push_back(TrafficZone{"dead end", 9.0, 6.0, 15.0, 12.0});
  TrafficControl tc(hall(60, 60), o);
  std::vector<TrafficInput> in{idle("inside", {14.0, 9.0}), driving("next", {6.5, 9.0}, {12.0, 9.0}, 9, 1)};
  const TrafficRound r = tc.settle(in);
  requireExclusive(r, tc.claims());
  CHECK(tc.claims().owner(tc.grid().index(*tc.grid().worldToCell({9.2, 6.2}))) == 0u);
  CHECK(r.vehicles[1].waiting_for == 0u);
  // Its claim stops short of the zone: its footprint plus margin stays left of x = 9.
  CHECK(r.vehicles[1].claimed_ahead_m < 9.0 - 6.5 - 0.75 + 0.15);
  CHECK(r.vehicles[1].waiting);
}

TEST_CASE("traffic: a same-direction zone: one following another may enter it, one coming the other way waits outside") {
  // A lane 1.5 m wide along y = 9 from x = 9 to x = 21 in an open hall (a one-lane aisle of racks).
  TrafficOptions o;
  o.same_direction_zones.push_back(TrafficZone{"lane", 9.0, 8.25, 21.0, 9.75});
  TrafficControl tc(hall(100, 60), o);
  const auto& g = tc.grid();
  const auto inLane = [&](const std::vector<std::size_t>& cells) {
    return std::any_of(cells.begin(), cells.end(), [&](std::size_t c) {
      const Point2 m = g.cellCenter(g.cellAt(c));
      return m.x >= 9.0 && m.x <= 21.0 && m.y >= 8.25 && m.y <= 9.75;
    });
  };
  // "east" drives in the lane towards +x; "west" comes towards it from beyond the far end, its
  // look-ahead reaching into the lane; "follower" comes behind "east".
  std::vector<TrafficInput> in{driving("east", {12.0, 9.0}, {28.0, 9.0}, 0, 1), driving("west", {22.5, 9.0}, {2.0, 9.0}, 5, 2),
                               driving("follower", {6.0, 9.0}, {28.0, 9.0}, 0, 3)};
  TrafficRound r = tc.settle(in);
  requireExclusive(r, tc.claims());
  // The higher-priority "west" still waits outside for "east", which is in the lane already.
  CHECK(r.vehicles[1].waiting_for == 0u);
  CHECK_FALSE(inLane(r.vehicles[1].cells));
  CHECK(r.vehicles[1].claimed_ahead_m < 22.5 - 21.0);
  // The follower enters behind it (up to the cells "east" holds).
  CHECK(inLane(r.vehicles[2].cells));
  // Without the zone, "west" claims into the lane towards "east" (the head-on the zone prevents).
  TrafficControl plain(hall(100, 60));
  const TrafficRound p = plain.settle(in);
  CHECK(inLane(p.vehicles[1].cells));
  // With the lane empty, the first to claim into it (in order of priority) sets its way: "west"
  // enters from the east end, and "east" now waits outside at the west end.
  in[0].pose = {6.0, 9.0, 0.0};
  in[0].path = line({6.0, 9.0}, {28.0, 9.0});
  in[1].pose = {22.8, 9.0, M_PI};
  in[1].path = line({22.8, 9.0}, {2.0, 9.0});
  in.pop_back();
  r = tc.settle(in);
  requireExclusive(r, tc.claims());
  CHECK(inLane(r.vehicles[1].cells));
  CHECK(r.vehicles[0].waiting_for == 1u);
  CHECK_FALSE(inLane(r.vehicles[0].cells));
  // No place aside in it: standing there would close it.
  TrafficInput v = idle("v", {15.0, 9.0});
  tc.settle({v});
  const auto aside = tc.aside(v, {}, 0);
  REQUIRE(aside.has_value());
  CHECK_FALSE(inLane(tc.footprintCells({aside->x, aside->y, 0.0}, 0.0, 0.0)));
}

TEST_CASE("traffic: a one-way aisle is closed at its far mouth from outside and at its near mouth from inside") {
  TrafficOptions o;
  o.one_way_aisles.push_back(agv::server::OneWayAisle{"aisle", 9.0, 6.0, 15.0, 7.5, 1.0, 0.0});  // driven towards +x
  TrafficControl tc(hall(60, 60), o);
  const auto& g = tc.grid();
  const auto rowAt = [&](double x) {  // the aisle's cells of the column at x
    std::set<std::size_t> out;
    for (int y = 0; y < g.height(); ++y) {
      const auto c = g.worldToCell({x, g.cellCenter({0, y}).y});
      const Point2 m = g.cellCenter(*c);
      if (m.y >= 6.0 && m.y <= 7.5) out.insert(g.index(*c));
    }
    return out;
  };
  const std::set<std::size_t> entry = rowAt(9.1), exit = rowAt(14.9);
  REQUIRE(entry.size() == 5);  // wall to wall: 1.5 m of 0.3 m cells
  REQUIRE(exit.size() == 5);
  SECTION("outside, on either side: the far mouth only, whole") {
    for (const Point2 at : {Point2{5.0, 7.0}, Point2{20.0, 7.0}, Point2{12.0, 12.0}}) {
      const auto b = tc.oneWayBarriers({at.x, at.y, 0.0}, 0.4, 0.3);
      CHECK(std::set<std::size_t>(b.begin(), b.end()) == exit);
    }
  }
  SECTION("inside: the near mouth, so that it cannot turn back") {
    const auto b = tc.oneWayBarriers({12.0, 6.75, 0.0}, 0.4, 0.3);
    CHECK(std::set<std::size_t>(b.begin(), b.end()) == entry);
    CHECK(tc.oneWayAisleAt({12.0, 6.75}) == 0u);
    CHECK_FALSE(tc.oneWayAisleAt({8.0, 6.75}).has_value());
  }
  SECTION("never a barrier under the vehicle itself: standing on the far mouth from outside") {
    const auto b = tc.oneWayBarriers({15.3, 6.75, 0.0}, 0.4, 0.3);
    CHECK(b.size() < exit.size());
    for (const std::size_t c : tc.footprintCells({15.3, 6.75, 0.0}, 0.4, 0.3)) CHECK(std::find(b.begin(), b.end(), c) == b.end());
  }
  SECTION("no place aside in it") {
    TrafficInput v = idle("v", {12.0, 6.75});
    const auto aside = tc.aside(v, {}, 0);
    REQUIRE(aside.has_value());
    CHECK_FALSE(tc.oneWayAisleAt(*aside).has_value());
  }
}

TEST_CASE("traffic: head-on in an aisle wide enough for two: one stands aside, the other drives round it, claims apart") {
  const OccupancyGrid g = wideAisle();
  TrafficOptions pass;
  pass.pass_by = true;
  TrafficControl tc(g, pass);
  const double ay = g.cellCenter({0, 12}).y;
  std::vector<TrafficInput> in{driving("high", {8.0, ay}, {22.0, ay}, 5, 1), driving("low", {12.0, ay}, {2.0, ay}, 0, 2)};
  // Off (the default), it backs out of the other's whole way as before.
  TrafficControl off(g);
  const TrafficRound r0 = off.settle(in);
  REQUIRE(r0.vehicles[1].aside);
  CHECK_FALSE(r0.vehicles[1].aside_theta);
  CHECK(r0.vehicles[1].pass_cells.empty());
  const TrafficRound r = tc.settle(in);
  requireExclusive(r, tc.claims());
  REQUIRE(r.deadlocks.size() == 1);
  REQUIRE(r.vehicles[1].yield_to == 0u);
  REQUIRE(r.vehicles[1].aside);
  REQUIRE(r.vehicles[1].aside_theta);
  REQUIRE_FALSE(r.vehicles[1].pass_cells.empty());
  CHECK_FALSE(r.vehicles[0].aside_theta);
  // It stays in the aisle, off its middle, heading along it.
  const Point2 at = *r.vehicles[1].aside;
  CHECK(at.x > 6.0);
  CHECK(at.x < 18.0);
  CHECK(std::abs(at.y - ay) > 0.5);
  CHECK(std::abs(std::sin(*r.vehicles[1].aside_theta)) < 0.1);

  // "low" stands there; "high" plans round the cells it was given (as its planner does) and
  // drives on: its claim reaches past "low" with no cell in common, and nobody waits.
  OccupancyGrid round_low = g;
  for (const std::size_t c : r.vehicles[1].pass_cells) round_low.setCost(g.cellAt(c), kLethalCost);
  auto planner = agv::planner::makePlanner(agv::planner::Algorithm::AStar, round_low, {});
  planner->setGoal(*g.worldToCell({22.0, ay}));
  planner->setStart(*g.worldToCell({8.0, ay}));
  const auto plan = planner->plan();
  REQUIRE(plan.found());
  in[1] = idle("low", at);
  in[1].pose.theta = *r.vehicles[1].aside_theta;
  const auto path = plan.world_path;
  for (std::size_t k = 0; k < path.size(); k += 4) {
    in[0].path.assign(path.begin() + static_cast<std::ptrdiff_t>(k), path.end());
    in[0].pose = {path[k].x, path[k].y, k + 1 < path.size() ? std::atan2(path[k + 1].y - path[k].y, path[k + 1].x - path[k].x) : 0.0};
    const TrafficRound step = tc.settle(in);
    requireExclusive(step, tc.claims());
    INFO("high at " << path[k].x << ", " << path[k].y);
    REQUIRE_FALSE(step.vehicles[0].waiting);
    CHECK(step.deadlocks.empty());
  }

  // In a one-lane aisle no such place lies in the aisle: it backs out of it first.
  const OccupancyGrid narrow = oneLaneAisle();
  TrafficControl one(narrow, pass);
  const double ny = narrow.cellCenter({0, 10}).y;
  const TrafficRound r2 = one.settle({driving("high", {9.0, ny}, {20.0, ny}, 5, 1), driving("low", {12.0, ny}, {2.0, ny}, 0, 2)});
  REQUIRE(r2.vehicles[1].aside);
  const Point2 out = *r2.vehicles[1].aside;
  INFO("aside at " << out.x << ", " << out.y);
  CHECK((out.x > 18.0 || std::abs(out.y - ny) > 1.5));
}
