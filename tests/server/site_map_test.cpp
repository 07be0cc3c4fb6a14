// The site map: placement answers, path lengths from cost fields, and their invalidation.
#include <catch2/catch.hpp>

#include <cmath>
#include <random>

#include "agv/server/site_map.hpp"

using agv::planner::CellChange;
using agv::planner::kInscribedCost;
using agv::planner::kLethalCost;
using agv::planner::OccupancyGrid;
using agv::planner::Pose2;
using agv::server::SiteMap;

namespace {

/// 20 x 10 cells of 0.5 m, a wall across x = 10 with a gap at the top rows (y cells 0..1).
OccupancyGrid walled() {
  OccupancyGrid g(20, 10, 0.5);
  for (int y = 2; y < 10; ++y) g.setCost({10, y}, kLethalCost);
  g.setCost({3, 3}, kInscribedCost);
  return g;
}

/// The centre of cell (cx, cy) in the map frame (rows may run against y: ask the grid).
Pose2 at(int cx, int cy) {
  const auto p = OccupancyGrid(20, 10, 0.5).cellCenter({cx, cy});
  return {p.x, p.y, 0.0};
}

}  // namespace

TEST_CASE("site map: a pose is placed only inside the map, off obstacles and their inscribed ring") {
  SiteMap site(walled(), {}, 0.0);
  CHECK_FALSE(site.blocked(at(1, 1)));
  CHECK(site.blocked({-0.1, 1.0, 0}) == std::optional<std::string>("outside the map"));
  CHECK(site.blocked({10.1, 1.0, 0}) == std::optional<std::string>("outside the map"));
  CHECK(site.blocked(at(10, 5)) == std::optional<std::string>("inside an obstacle"));
  CHECK(site.blocked(at(3, 3)) == std::optional<std::string>("too close to an obstacle for the vehicle"));
}

TEST_CASE("site map: path length goes round the wall through the gap, and none without a gap") {
  SiteMap site(walled(), {0.0, true}, 0.0);
  // Straight along row 0 when both ends are in it: 10 cells.
  const auto along = site.pathLength(at(5, 0), at(15, 0));
  REQUIRE(along);
  CHECK(*along == Approx(5.0).margin(1e-4));
  // From the bottom left to the bottom right: up to the gap, through, down again, longer than
  // the 10 cells as the crow flies.
  const auto round = site.pathLength(at(5, 9), at(15, 9));
  REQUIRE(round);
  CHECK(*round > 6.0);
  CHECK(*round < 12.0);
  // Off the map or into the wall: no path.
  CHECK_FALSE(site.pathLength(at(5, 9), {-1.0, 0.0, 0}));
  CHECK_FALSE(site.pathLength(at(5, 9), at(10, 5)));

  OccupancyGrid closed = walled();
  closed.setCost({10, 0}, kLethalCost);
  closed.setCost({10, 1}, kLethalCost);
  SiteMap sealed(closed, {0.0, true}, 0.0);
  CHECK_FALSE(sealed.pathLength(at(5, 9), at(15, 9)));
}

TEST_CASE("site map: a cost field serves every goal from one start until the grid changes") {
  SiteMap site(walled(), {0.0, true}, 0.0);
  REQUIRE(site.pathLength(at(2, 8), at(15, 9)));
  REQUIRE(site.pathLength(at(2, 8), at(18, 2)));
  REQUIRE(site.pathLength(at(2, 8), at(4, 4)));
  CHECK(site.fieldsComputed() == 1);
  // The gap closes (a scanner found a box in it): the field is dropped, the way is gone.
  const auto version = site.version();
  const auto news = site.apply({CellChange{{10, 0}, kLethalCost}, CellChange{{10, 1}, kLethalCost}, CellChange{{10, 5}, kLethalCost}});
  CHECK(news.size() == 2);  // (10, 5) was lethal already: no news
  CHECK(site.version() > version);
  CHECK_FALSE(site.pathLength(at(2, 8), at(15, 9)));
  CHECK(site.fieldsComputed() == 2);
  // The box is gone again: the way is back.
  site.apply({CellChange{{10, 0}, 0}, CellChange{{10, 1}, 0}});
  CHECK(site.pathLength(at(2, 8), at(15, 9)));
  // Placement is judged on the known map: what was sensed does not make a station unusable.
  site.apply({CellChange{{1, 1}, kLethalCost}});
  CHECK_FALSE(site.blocked(at(1, 1)));
  CHECK(site.grid().cost({1, 1}) == kLethalCost);
}

TEST_CASE("site map: what the others' scanners see at a vehicle's own place does not wall it in") {
  SiteMap site(OccupancyGrid(20, 10, 0.5), {0.0, true}, 0.6);
  // The vehicle at (5, 5), seen by another as an obstacle with its inflation around it.
  std::vector<CellChange> seen;
  for (int y = 4; y <= 6; ++y) {
    for (int x = 4; x <= 6; ++x) seen.push_back({{x, y}, kLethalCost});
  }
  site.apply(seen);
  const auto l = site.pathLength(at(5, 5), at(15, 5));
  REQUIRE(l);
  CHECK(*l == Approx(5.0).margin(0.01));
  // And a station with a vehicle parked on it can still be reached.
  const auto back = site.pathLength(at(15, 5), at(5, 5));
  REQUIRE(back);
  CHECK(*back == Approx(5.0).margin(0.6));
}

TEST_CASE("site map: the paths of many starts to one goal come from one field searched back from the goal, as long as each start's own") {
  SiteMap forward(walled(), {0.0, true}, 0.6);
  SiteMap backward(walled(), {0.0, true}, 0.6);
  // A vehicle's own place as the others' scanners see it: walled in by what they report.
  std::vector<CellChange> seen;
  for (int y = 6; y <= 8; ++y) {
    for (int x = 1; x <= 3; ++x) seen.push_back({{x, y}, kLethalCost});
  }
  forward.apply(seen);
  backward.apply(seen);
  const Pose2 goal = at(15, 9);
  std::vector<Pose2> starts;
  for (int y = 0; y < 10; y += 3) {
    for (int x = 0; x < 20; x += 4) starts.push_back(at(x, y));
  }
  starts.push_back(at(2, 7));   // inside what was sensed around it
  starts.push_back(at(10, 5));  // in the wall: no path
  const auto routes = backward.routesTo(goal, starts);
  REQUIRE(routes.size() == starts.size());
  CHECK(backward.fieldsComputed() == 1);
  int compared = 0, same = 0;
  for (std::size_t k = 0; k < starts.size(); ++k) {
    CAPTURE(k, starts[k].x, starts[k].y);
    const auto one = forward.route(starts[k], goal);
    REQUIRE(routes[k].has_value() == one.has_value());
    if (!one) continue;
    ++compared;
    // The same length, but for how each handles the far end's clearance (the forward field lets
    // a path leave the start through what was sensed there and ends at the nearest cell it
    // reached round the goal; this one the other way round): within a cell.
    CHECK(routes[k]->length_m == Approx(one->length_m).margin(0.5));
    if (std::abs(routes[k]->length_m - one->length_m) < 1e-3) ++same;
    // A chain of neighbouring cells that ends at the goal's cell.
    const auto& cells = routes[k]->cells;
    REQUIRE_FALSE(cells.empty());
    CHECK(cells.back() == *backward.cellAt({goal.x, goal.y}));
    for (std::size_t i = 1; i < cells.size(); ++i) {
      CHECK(std::max(std::abs(cells[i].x - cells[i - 1].x), std::abs(cells[i].y - cells[i - 1].y)) == 1);
    }
  }
  CHECK(compared >= 15);
  CHECK(same >= compared * 3 / 4);
  CHECK_FALSE(routes.back().has_value());
  // Asked again with nothing changed: the same field serves.
  backward.routesTo(goal, starts);
  CHECK(backward.fieldsComputed() == 1);
}

TEST_CASE("site map: the cheapest of many starts to one goal is the one each start's own search finds cheapest, found early, with extra cost counted") {
  OccupancyGrid g = walled();
  for (int y = 0; y < 10; ++y) {  // graded floor beside the wall and in its gap: cost and metres part ways
    g.setCost({9, y}, 120);
    g.setCost({11, y}, 120);
  }
  for (int y = 0; y < 2; ++y) g.setCost({10, y}, 120);
  SiteMap site(g, {2.0, true}, 0.6);
  const Pose2 goal = at(15, 9);
  std::vector<Pose2> starts;
  for (int y = 0; y < 10; y += 3) {
    for (int x = 0; x < 20; x += 4) starts.push_back(at(x, y));
  }
  starts.push_back(at(10, 5));  // in the wall: no path
  // Each start alone: its cost, and the cells its search settled.
  std::vector<std::optional<SiteMap::Choice>> alone;
  for (const Pose2& s : starts) alone.push_back(site.cheapestTo(goal, {s}, nullptr));
  CHECK_FALSE(alone.back().has_value());
  std::size_t win = starts.size();
  for (std::size_t k = 0; k < starts.size(); ++k) {
    if (alone[k] && (win == starts.size() || alone[k]->cost_m < alone[win]->cost_m)) win = k;
  }
  REQUIRE(win < starts.size());
  const auto all = site.cheapestTo(goal, starts, nullptr);
  REQUIRE(all);
  CHECK(all->index == win);
  CHECK(all->cost_m == Approx(alone[win]->cost_m));
  CHECK(all->extra_m == 0.0);
  // Its path: a chain of neighbouring cells to the goal, as long as routesTo's for that start.
  const auto routes = site.routesTo(goal, starts);
  REQUIRE(routes[win]);
  CHECK(all->route.length_m == Approx(routes[win]->length_m).margin(0.5));
  CHECK(all->route.cells.back() == *site.cellAt({goal.x, goal.y}));
  for (std::size_t i = 1; i < all->route.cells.size(); ++i) {
    const auto a = all->route.cells[i - 1], b = all->route.cells[i];
    CHECK(std::max(std::abs(a.x - b.x), std::abs(a.y - b.y)) == 1);
  }
  // Found early: no more cells settled than for the winner alone, fewer than for the farthest.
  std::size_t farthest = 0;
  for (const auto& c : alone) farthest = std::max(farthest, c ? c->expanded : 0);
  CHECK(all->expanded <= alone[win]->expanded);
  CHECK(all->expanded < farthest);
  // The costs of a path and its metres differ on graded floor (the cost weighs it).
  bool differ = false;
  for (const auto& c : alone) differ = differ || (c && c->cost_m > c->route.length_m + 0.1);
  CHECK(differ);
  // An extra cost on the winner (waiting on its way): the next cheapest wins.
  std::size_t second = starts.size();
  for (std::size_t k = 0; k < starts.size(); ++k) {
    if (k != win && alone[k] && (second == starts.size() || alone[k]->cost_m < alone[second]->cost_m)) second = k;
  }
  const auto other = site.cheapestTo(goal, starts, [&](std::size_t k, const SiteMap::Route&) { return k == win ? 100.0 : 0.0; });
  REQUIRE(other);
  CHECK(other->index == second);
  CHECK(other->cost_m == Approx(alone[second]->cost_m));
  const auto penalised = site.cheapestTo(goal, {starts[win]}, [](std::size_t, const SiteMap::Route&) { return 3.5; });
  REQUIRE(penalised);
  CHECK(penalised->extra_m == 3.5);
  // None of them with a path: nothing.
  CHECK_FALSE(site.cheapestTo(goal, {starts.back()}, nullptr));
  CHECK_FALSE(site.cheapestTo({-5.0, 1.0, 0.0}, starts, nullptr));
}

TEST_CASE("site map: one site map's searches, one after another, answer as a fresh site map does (the scratch kept between them)") {
  OccupancyGrid g = walled();
  SiteMap kept(g, {1.0, true}, 0.6);
  std::vector<Pose2> starts;
  for (int y = 0; y < 10; y += 3) {
    for (int x = 0; x < 20; x += 5) starts.push_back(at(x, y));
  }
  // Goals near and far of the starts: searches stopped early (the cheapest found) and searches
  // that run over the map, in turn; then the grid changes (a new wall) and it goes on.
  const std::vector<Pose2> goals{at(19, 9), at(1, 1), at(12, 0), at(19, 0), at(0, 9), at(19, 9)};
  for (int round = 0; round < 2; ++round) {
    if (round == 1) {
      std::vector<CellChange> wall;
      for (int x = 12; x < 20; ++x) wall.push_back({{x, 4}, kLethalCost});
      kept.apply(wall);
      for (const CellChange& c : wall) g.setCost(c.cell, c.cost);
    }
    for (const Pose2& goal : goals) {
      SiteMap fresh(g, {1.0, true}, 0.6);
      const auto a = kept.cheapestTo(goal, starts, nullptr);
      const auto b = fresh.cheapestTo(goal, starts, nullptr);
      INFO("round " << round << ", goal (" << goal.x << ", " << goal.y << ")");
      REQUIRE(a.has_value() == b.has_value());
      if (!a) continue;
      CHECK(a->index == b->index);
      CHECK(a->cost_m == b->cost_m);
      CHECK(a->expanded == b->expanded);
      CHECK(a->route.cells == b->route.cells);
      // A whole field between them (routesTo) does not disturb the next.
      const auto routes = kept.routesTo(goal, starts);
      REQUIRE(routes[a->index]);
    }
  }
  // A new map of another size (an activated map): the scratch is made again for it.
  OccupancyGrid wider(30, 12, 0.5);
  for (int y = 0; y < 9; ++y) wider.setCost({20, y}, kLethalCost);
  kept.reset(wider);
  SiteMap fresh(wider, {1.0, true}, 0.6);
  const Pose2 goal{wider.cellCenter({28, 1}).x, wider.cellCenter({28, 1}).y, 0.0};
  const auto a = kept.cheapestTo(goal, starts, nullptr);
  const auto b = fresh.cheapestTo(goal, starts, nullptr);
  REQUIRE(a);
  REQUIRE(b);
  CHECK(a->index == b->index);
  CHECK(a->cost_m == b->cost_m);
  CHECK(a->route.cells == b->route.cells);
}

TEST_CASE("site map: the cheapest start found by A* towards the starts is the one Dijkstra round the goal finds, from fewer cells") {
  // Random floors of walls and graded cells, random goals and sets of starts, with and without
  // an extra cost per start: the guided search must choose as the plain one does (the same
  // cost; the same start unless two cost the same), and settle fewer cells over all.
  std::mt19937 rng(7);
  std::size_t guided_cells = 0, plain_cells = 0, chosen = 0;
  for (int trial = 0; trial < 60; ++trial) {
    OccupancyGrid g(48, 32, 0.3);
    std::uniform_int_distribution<int> x_of(0, 47), y_of(0, 31), kind(0, 9);
    for (int y = 0; y < 32; ++y) {
      for (int x = 0; x < 48; ++x) {
        const int k = kind(rng);
        if (k == 0) g.setCost({x, y}, kLethalCost);
        if (k == 1) g.setCost({x, y}, 90);
      }
    }
    for (int y = 4; y < 28; ++y) g.setCost({24, y}, kLethalCost);  // a long wall: ways round it
    SiteMap guided(g, {2.0, true}, 0.3);
    SiteMap plain(g, {2.0, true}, 0.3);
    plain.guideChoices(false);
    const auto pose = [&](int x, int y) {
      const auto p = g.cellCenter({x, y});
      return Pose2{p.x, p.y, 0.0};
    };
    const auto anywhere = [&] {  // x drawn before y, whatever the compiler's order of arguments
      const int x = x_of(rng);
      const int y = y_of(rng);
      return pose(x, y);
    };
    const Pose2 goal = anywhere();
    std::vector<Pose2> starts;
    const int n = 1 + trial % 12;
    for (int k = 0; k < n; ++k) starts.push_back(anywhere());
    const bool with_extra = trial % 2 == 1;
    const auto extra = [&](std::size_t k, const SiteMap::Route&) { return with_extra ? 1.5 * static_cast<double>(k % 3) : 0.0; };
    const auto a = guided.cheapestTo(goal, starts, extra);
    const auto b = plain.cheapestTo(goal, starts, extra);
    INFO("trial " << trial);
    REQUIRE(a.has_value() == b.has_value());
    if (!a) continue;
    ++chosen;
    CHECK(a->cost_m + a->extra_m == Approx(b->cost_m + b->extra_m).epsilon(1e-9));
    if (a->index != b->index) {  // a tie: each start's own cost says so
      const auto ra = plain.cheapestTo(goal, {starts[a->index]}, nullptr);
      REQUIRE(ra);
      CHECK(ra->cost_m + extra(a->index, ra->route) == Approx(b->cost_m + b->extra_m).epsilon(1e-9));
    }
    CHECK(a->route.cells.back() == *guided.cellAt({goal.x, goal.y}));
    guided_cells += a->expanded;
    plain_cells += b->expanded;
  }
  CHECK(chosen > 40);
  CHECK(guided_cells < plain_cells);
}
