// The Planner interface, driven the same way for A*, D* and D* Lite.
#include "agv/planner/planner.hpp"

#include <catch2/catch.hpp>
#include <algorithm>
#include <cmath>
#include <sstream>

#include "agv/planner/map_io.hpp"
#include "test_grids.hpp"

using namespace agv::planner;
using namespace agv::planner::test;

namespace {
Algorithm anyAlgorithm() {
  return GENERATE(Algorithm::AStar, Algorithm::DStar, Algorithm::DStarLite);
}
}  // namespace

TEST_CASE("planners find the optimal path and a valid one", "[planner][interface]") {
  const Algorithm algo = anyAlgorithm();
  const OccupancyGrid grid = gridFromAscii({
      "..........",
      "..######..",
      ".......#..",
      "######.#..",
      "..........",
  });
  auto p = makePlanner(algo, grid);
  CAPTURE(toString(algo));
  p->setGoal({0, 4});
  p->setStart({0, 0});
  const PlanResult r = p->plan();
  REQUIRE(r.found());
  CHECK(r.path.front() == Cell{0, 0});
  CHECK(r.path.back() == Cell{0, 4});
  CHECK(pathCost(p->graph(), r.path) == r.cost);
  CHECK(r.cost == referencePlan(grid, {0, 0}, {0, 4}).cost);
  CHECK(r.expansions > 0);
  // The same path in metres: cell centres in the map frame, 0.3 m apart (or 0.42 diagonally).
  REQUIRE(r.world_path.size() == r.path.size());
  for (std::size_t i = 0; i < r.path.size(); ++i) {
    CHECK(r.world_path[i].x == Approx(grid.cellCenter(r.path[i]).x));
    CHECK(r.world_path[i].y == Approx(grid.cellCenter(r.path[i]).y));
  }
  CHECK(r.world_path.front().y == Approx(0.3 * 4.5));  // row 0 is the top of a 5-row map
}

TEST_CASE("start equal to goal gives a one-cell path of cost 0", "[planner][interface]") {
  auto p = makePlanner(anyAlgorithm(), OccupancyGrid(4, 4));
  p->setGoal({2, 2});
  p->setStart({2, 2});
  const PlanResult r = p->plan();
  REQUIRE(r.found());
  CHECK(r.cost == 0);
  CHECK(r.path == std::vector<Cell>{{2, 2}});
}

TEST_CASE("blocked or outside start and goal are reported", "[planner][interface]") {
  const OccupancyGrid grid = gridFromAscii({"...", ".#.", "..."});
  auto p = makePlanner(anyAlgorithm(), grid);
  p->setGoal({1, 1});
  p->setStart({0, 0});
  CHECK(p->plan().status == PlanStatus::GoalBlocked);
  p->setGoal({2, 2});
  p->setStart({1, 1});
  CHECK(p->plan().status == PlanStatus::StartBlocked);
  p->setStart({5, 0});
  CHECK(p->plan().status == PlanStatus::OutOfBounds);
  p->setStart({0, 0});
  p->setGoal({-1, 2});
  CHECK(p->plan().status == PlanStatus::OutOfBounds);
}

TEST_CASE("an unreachable goal ends with NoPath, also after changes", "[planner][interface]") {
  const Algorithm algo = anyAlgorithm();
  const OccupancyGrid grid = gridFromAscii({
      "....#...",
      "....#...",
      "....#...",
  });
  auto p = makePlanner(algo, grid);
  p->setGoal({7, 1});
  p->setStart({0, 1});
  const PlanResult r = p->plan();
  CHECK(r.status == PlanStatus::NoPath);
  CHECK(r.path.empty());
  // Open the wall: found. Close it again: NoPath again, not a loop.
  p->updateCell({4, 2}, kFreeCost);
  const PlanResult open = p->plan();
  REQUIRE(open.found());
  OccupancyGrid opened = grid;
  opened.setCost({4, 2}, kFreeCost);
  CHECK(open.cost == referencePlan(opened, {0, 1}, {7, 1}).cost);
  p->updateCell({4, 2}, kLethalCost);
  CHECK(p->plan().status == PlanStatus::NoPath);
}

TEST_CASE("an expansion budget stops the search and says so", "[planner][interface]") {
  const Algorithm algo = anyAlgorithm();
  auto p = makePlanner(algo, OccupancyGrid(200, 200));
  p->setGoal({199, 199});
  p->setStart({0, 0});
  PlanBudget budget;
  budget.max_expansions = 50;
  const PlanResult r = p->plan(budget);
  CHECK(r.status == PlanStatus::BudgetExhausted);
  CHECK(r.expansions == 50);
  CHECK(r.path.empty());
  // Without a budget the same planner finishes (incremental ones resume where they stopped).
  const PlanResult done = p->plan();
  REQUIRE(done.found());
  CHECK(costInCells(done.cost) == Approx(199 * std::sqrt(2.0)).epsilon(1e-5));
}

TEST_CASE("a cancel callback stops the search", "[planner][interface]") {
  auto p = makePlanner(anyAlgorithm(), OccupancyGrid(300, 300));
  p->setGoal({299, 150});
  p->setStart({0, 150});
  PlanBudget budget;
  int polls = 0;
  budget.cancel = [&polls] { return ++polls >= 1; };
  const PlanResult r = p->plan(budget);
  CHECK(r.status == PlanStatus::Cancelled);
  CHECK(polls == 1);
  CHECK(p->plan().found());
}

TEST_CASE("a time budget stops a long search", "[planner][interface]") {
  auto p = makePlanner(anyAlgorithm(), OccupancyGrid(2000, 2000));
  p->setGoal({1999, 1999});
  p->setStart({0, 0});
  PlanBudget budget;
  budget.max_seconds = 1e-6;
  const PlanResult r = p->plan(budget);
  CHECK(r.status == PlanStatus::BudgetExhausted);
  CHECK(r.expansions < 2000u * 2000u);
}

TEST_CASE("changes on the current path, increases and decreases, re-plan optimally",
          "[planner][interface]") {
  const Algorithm algo = anyAlgorithm();
  CAPTURE(toString(algo));
  OccupancyGrid truth(30, 20);
  auto p = makePlanner(algo, truth);
  p->setGoal({29, 10});
  p->setStart({0, 10});
  PlanResult r = p->plan();
  REQUIRE(r.found());
  // Block a cell in the middle of the current path, then a wall with a gap, then raise a cost.
  const Cell mid = r.path[r.path.size() / 2];
  truth.setCost(mid, kLethalCost);
  p->updateCell(mid, kLethalCost);
  r = p->plan();
  REQUIRE(r.found());
  CHECK(r.cost == referencePlan(truth, {0, 10}, {29, 10}).cost);
  for (int y = 0; y < 19; ++y) {
    truth.setCost({15, y}, kLethalCost);
    p->updateCell({15, y}, kLethalCost);
  }
  r = p->plan();
  REQUIRE(r.found());
  CHECK(r.cost == referencePlan(truth, {0, 10}, {29, 10}).cost);
  CHECK(std::find(r.path.begin(), r.path.end(), Cell{15, 19}) != r.path.end());
  // Open the wall again (cost decrease).
  for (int y = 0; y < 19; ++y) {
    truth.setCost({15, y}, kFreeCost);
    p->updateCell({15, y}, kFreeCost);
  }
  r = p->plan();
  REQUIRE(r.found());
  CHECK(r.cost == referencePlan(truth, {0, 10}, {29, 10}).cost);
  CHECK(pathCost(p->graph(), r.path) == r.cost);
}

TEST_CASE("moving the start keeps plans optimal", "[planner][interface]") {
  const Algorithm algo = anyAlgorithm();
  const OccupancyGrid grid = randomGrid(40, 40, 0.25, 5, false);
  auto p = makePlanner(algo, grid);
  p->setGoal({39, 39});
  Cell start{0, 0};
  p->setStart(start);
  std::vector<Cell> free;
  for (int y = 0; y < 40; ++y)
    for (int x = 0; x < 40; ++x)
      if (grid.cost({x, y}) == kFreeCost) free.push_back({x, y});
  for (std::size_t i = 0; i < free.size(); i += 37) {
    p->setStart(free[i]);
    const PlanResult r = p->plan();
    const PlanResult ref = referencePlan(grid, free[i], {39, 39});
    if (grid.cost({39, 39}) != kFreeCost) {
      CHECK(r.status == PlanStatus::GoalBlocked);
      continue;
    }
    REQUIRE(r.status == ref.status);
    CHECK(r.cost == ref.cost);
  }
}

TEST_CASE("canonical paths are identical across algorithms", "[planner][interface]") {
  const OccupancyGrid grid = randomGrid(60, 45, 0.2, 11, true);
  PlannerOptions o;
  o.canonical_path = true;
  std::vector<std::vector<Cell>> paths;
  for (Algorithm a : allAlgorithms()) {
    auto p = makePlanner(a, grid, o);
    p->setGoal({58, 43});
    p->setStart({1, 1});
    const PlanResult r = p->plan();
    if (r.status == PlanStatus::Found) paths.push_back(r.path);
  }
  REQUIRE(paths.size() == 3);
  CHECK(paths[0] == paths[1]);
  CHECK(paths[1] == paths[2]);
}

TEST_CASE("canonical paths go straight on open ground", "[planner][interface]") {
  PlannerOptions o;
  o.canonical_path = true;
  auto p = makePlanner(Algorithm::DStarLite, OccupancyGrid(30, 30), o);
  p->setGoal({25, 10});
  p->setStart({0, 0});
  const PlanResult r = p->plan();
  REQUIRE(r.found());
  int turns = 0;
  for (std::size_t i = 2; i < r.path.size(); ++i) {
    turns += directionOf(r.path[i - 2], r.path[i - 1]) != directionOf(r.path[i - 1], r.path[i]) ? 1 : 0;
  }
  CHECK(turns == 1);  // straight, then one turn onto the diagonal (or the other way round)
}

TEST_CASE("algorithm names parse and print", "[planner][interface]") {
  Algorithm a{};
  for (Algorithm b : allAlgorithms()) {
    REQUIRE(parseAlgorithm(toString(b), a));
    CHECK(a == b);
  }
  CHECK_FALSE(parseAlgorithm("dijkstra", a));
  CHECK(toString(PlanStatus::GoalBlocked) == "goal blocked");
}

TEST_CASE("pathCost rejects invalid paths", "[planner][interface]") {
  const GridGraph g(gridFromAscii({"..", "#."}), CostOptions{});
  CHECK(pathCost(g, std::vector<Cell>{{0, 0}, {1, 0}, {1, 1}}) == 2 * kCostScale);
  CHECK(pathCost(g, std::vector<Cell>{{0, 0}, {1, 1}}) == kInfiniteCost);   // corner cut
  CHECK(pathCost(g, std::vector<Cell>{{0, 0}, {0, 1}}) == kInfiniteCost);   // blocked cell
  CHECK(pathCost(g, std::vector<Cell>{{0, 0}, {1, 1}, {0, 0}, {2, 0}}) == kInfiniteCost);
  CHECK(pathCost(g, std::vector<Cell>{}) == kInfiniteCost);
}

TEST_CASE("Moving AI terrain: . G S passable, @ O T blocked, W passable only from W", "[planner][interface][terrain]") {
  const Algorithm algo = anyAlgorithm();
  CAPTURE(toString(algo));
  const auto read = [](const std::string& rows, int w, int h) {
    std::istringstream in("type octile\nheight " + std::to_string(h) + "\nwidth " + std::to_string(w) + "\nmap\n" + rows);
    return readMovingAiMap(in);
  };
  PlannerOptions o;
  o.cost.cost_weight = 0.0;
  const auto cost = [&](const OccupancyGrid& g, Cell from, Cell to) {
    auto p = makePlanner(algo, g, o);
    p->setGoal(to);
    p->setStart(from);
    const PlanResult r = p->plan();
    return r.found() ? r.costCells() : -1.0;
  };
  SECTION("G and S are land like '.'; @, O and T block") {
    const OccupancyGrid g = read(".GS.\n@OT.\n", 4, 2);
    CHECK(cost(g, {0, 0}, {3, 0}) == Approx(3.0));
    CHECK(cost(g, {0, 0}, {3, 1}) == Approx(4.0));  // no diagonal past the T's corner
    CHECK(cost(g, {0, 0}, {0, 1}) == -1.0);  // @ is not a goal one reaches
    CHECK(g.water({0, 0}) == false);
  }
  SECTION("a river of water between two banks: no way across from land") {
    const OccupancyGrid g = read("..W..\n..W..\n..W..\n", 5, 3);
    CHECK(g.hasWater());
    CHECK(g.water({2, 1}));
    CHECK(cost(g, {0, 1}, {4, 1}) == -1.0);
    CHECK(cost(g, {0, 1}, {2, 1}) == -1.0);  // nor into it
    CHECK(cost(g, {2, 0}, {2, 2}) == Approx(2.0));  // along it, from water
    CHECK(cost(g, {2, 0}, {1, 0}) == -1.0);  // nor out of it
  }
  SECTION("a diagonal between two water cells is a corner cut, for land and water alike") {
    const OccupancyGrid g = read(".W\nW.\n", 2, 2);
    CHECK(cost(g, {0, 0}, {1, 1}) == -1.0);
    CHECK(cost(g, {1, 0}, {0, 1}) == -1.0);
  }
  SECTION("the same map without water: the way across is open") {
    const OccupancyGrid g = read("..S..\n..S..\n..S..\n", 5, 3);
    CHECK_FALSE(g.hasWater());
    CHECK(cost(g, {0, 1}, {4, 1}) == Approx(4.0));
  }
}
