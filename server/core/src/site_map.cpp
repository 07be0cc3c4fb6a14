#include "agv/server/site_map.hpp"

#include <algorithm>
#include <cassert>
#include <cmath>
#include <functional>
#include <limits>
#include <stdexcept>
#include <utility>

#include "agv/planner/bucket_queue.hpp"

namespace agv::server {

using planner::Cost;
using planner::GridGraph;

SiteMap::SiteMap(planner::OccupancyGrid inflated, planner::CostOptions cost, double clearance_m, std::size_t cached_fields)
    : cost_(cost), clearance_m_(clearance_m), cached_fields_(std::max<std::size_t>(1, cached_fields)) {
  // A negative weight makes moves cheaper than their length: the searches' bounds would fail.
  if (cost.cost_weight < 0.0) throw std::invalid_argument("site map: the cost weight must not be negative");
  reset(std::move(inflated));
}

void SiteMap::reset(planner::OccupancyGrid inflated) {
  std::lock_guard lock(mutex_);
  known_ = inflated;
  grid_ = std::move(inflated);
  graph_ = GridGraph(grid_, cost_);
  ++version_;
  fields_.clear();
  // The searches' scratch, made (its pages written) with the map and not at the first choice
  // of a vehicle: on the 100 m hall its 2.5 MB of page faults took 5.9 ms of that choice.
  const std::size_t nodes = graph_.nodeCount();
  stamp_.assign(nodes, 0);
  generation_ = 0;
  g_.assign(nodes, 0);
  h_.assign(nodes, 0);
  scratch_.metres.assign(nodes, 0.0f);
  scratch_.from.assign(nodes, 0);
  near_start_.assign(nodes, 0);
}

std::optional<std::string> SiteMap::blocked(const planner::Pose2& p) const {
  std::lock_guard lock(mutex_);
  const auto c = known_.worldToCell({p.x, p.y});
  if (!c) return "outside the map";
  const auto cost = known_.cost(*c);
  if (cost == planner::kLethalCost) return "inside an obstacle";
  if (cost == planner::kInscribedCost) return "too close to an obstacle for the vehicle";
  return std::nullopt;
}

std::vector<planner::CellChange> SiteMap::apply(const std::vector<planner::CellChange>& changes) {
  std::vector<planner::CellChange> news;
  std::lock_guard lock(mutex_);
  for (const auto& c : changes) {
    if (!grid_.inBounds(c.cell) || grid_.cost(c.cell) == c.cost) continue;
    grid_.setCost(c.cell, c.cost);
    graph_.setCost(c.cell, c.cost);
    news.push_back(c);
  }
  if (!news.empty()) {
    ++version_;
    fields_.clear();
  }
  return news;
}

planner::OccupancyGrid SiteMap::grid() const {
  std::lock_guard lock(mutex_);
  return grid_;
}

std::optional<planner::Cell> SiteMap::cellAt(planner::Point2 p) const {
  std::lock_guard lock(mutex_);
  return grid_.worldToCell(p);
}

double SiteMap::resolution() const {
  std::lock_guard lock(mutex_);
  return grid_.resolution();
}

std::uint64_t SiteMap::version() const {
  std::lock_guard lock(mutex_);
  return version_;
}

std::uint64_t SiteMap::fieldsComputed() const {
  std::lock_guard lock(mutex_);
  return fields_computed_;
}

bool SiteMap::knownPassable(planner::Cell c) const {
  if (!known_.inBounds(c)) return false;
  const auto cost = known_.cost(c);
  if (cost == planner::kUnknownCost) return cost_.unknown_is_free;
  return cost < planner::kInscribedCost;
}

int SiteMap::clearanceCells() const {
  return static_cast<int>(std::ceil(clearance_m_ / grid_.resolution()));
}

std::size_t SiteMap::search(Field& f, GridGraph::Node start, bool towards,
                            const std::function<bool(GridGraph::Node, Cost, Cost)>& settled, bool whole,
                            const std::function<Cost(GridGraph::Node)>& heuristic) {
  const std::size_t nodes = graph_.nodeCount();
  if (whole) {
    f.metres.assign(nodes, -1.0f);
    f.from.assign(nodes, 0);
  } else if (f.metres.size() != nodes) {
    f.metres.resize(nodes);
    f.from.resize(nodes);
  }
  assert(stamp_.size() == nodes && "the scratch is made with the map (reset)");
  if (++generation_ == 0) {  // wrapped: every old stamp could pass for the new generation
    std::fill(stamp_.begin(), stamp_.end(), 0U);
    generation_ = 1;
  }
  const std::uint32_t gen = generation_;
  const bool informed = static_cast<bool>(heuristic);
  stamp_[start] = gen;
  g_[start] = 0;
  h_[start] = informed ? heuristic(start) : 0;
  f.metres[start] = 0.0f;
  const planner::Cell sc = graph_.cell(start);
  const int near = clearanceCells();
  const auto nearStart = [&](planner::Cell c) { return std::abs(c.x - sc.x) <= near && std::abs(c.y - sc.y) <= near; };
  const auto allowed = [&](GridGraph::Node n) {
    if (graph_.passable(n)) return true;
    const planner::Cell c = graph_.cell(n);
    return nearStart(c) && knownPassable(c);
  };
  const float straight = static_cast<float>(grid_.resolution());
  const float diagonal = static_cast<float>(grid_.resolution() * std::sqrt(2.0));
  const double worst = 1.0 + cost_.cost_weight;
  // Never less than the octile distance of the move (rounded, then at least it): a heuristic
  // of octile distances stays consistent over these moves too.
  const Cost worst_move[2] = {
      std::max(static_cast<Cost>(std::llround(static_cast<double>(planner::kCostScale) * worst)), graph_.octile(0, 0, 1, 0)),
      std::max(static_cast<Cost>(std::llround(static_cast<double>(planner::kCostScale) * std::sqrt(2.0) * worst)),
               graph_.octile(0, 0, 1, 1))};
  // A bucket queue: every key pushed lies within a move plus the heuristic's rise along it (at
  // most another move) of the smallest open one. Its span depends on the cost options only, the
  // same for every search.
  if (!open_) open_.emplace(2 * std::max(worst_move[1], graph_.maxMoveCost()));
  planner::BucketQueue& open = *open_;
  open.clear();
  open.push(start, h_[start]);
  std::size_t count = 0;
  while (!open.empty()) {
    const Cost key = open.minF();
    const GridGraph::Node u = open.pop();
    const Cost gu = g_[u];  // u is stamped: it was pushed
    if (key != gu + h_[u]) continue;  // an older entry of a cell reached more cheaply since
    ++count;
    if (!settled(u, gu, key)) break;
    for (int d = 0; d < GridGraph::kDirections; ++d) {
      const GridGraph::Node v = graph_.neighbour(u, d);
      if (!allowed(v)) continue;
      const bool diag = (d & 1) != 0;
      if (diag && !(allowed(graph_.neighbour(u, (d + 7) & 7)) && allowed(graph_.neighbour(u, (d + 1) & 7)))) continue;
      const GridGraph::Node entered = towards ? u : v;
      const Cost step = graph_.passable(entered) ? graph_.enterCost(entered, d) : worst_move[diag ? 1 : 0];
      const Cost gv = gu + step;
      const bool first = stamp_[v] != gen;
      if (first || gv < g_[v]) {
        if (first) {
          stamp_[v] = gen;
          h_[v] = informed ? heuristic(v) : 0;
        }
        g_[v] = gv;
        f.metres[v] = f.metres[u] + (diag ? diagonal : straight);
        f.from[v] = static_cast<std::uint8_t>(d);
        open.push(v, gv + h_[v]);
      }
    }
  }
  return count;
}

const SiteMap::Field& SiteMap::fieldFrom(GridGraph::Node start, bool towards) {
  for (auto it = fields_.begin(); it != fields_.end(); ++it) {
    if (it->start == start && it->towards == towards && it->version == version_) {
      fields_.splice(fields_.begin(), fields_, it);
      return fields_.front();
    }
  }
  // Dijkstra from the start over the planner's graph (its move costs, no corner cutting), the
  // metres of the cheapest path riding along. Around the start only the known map counts: what
  // the scanners saw there is the vehicle itself (the others see it as an obstacle).
  // Towards `start` (backwards): the same moves taken the other way. A move's cost is that of
  // entering its end cell, and a diagonal's corners are the same two cells from either end, so
  // relaxing u from v costs what the move u -> v costs: entering v.
  Field f;
  f.start = start;
  f.towards = towards;
  f.version = version_;
  search(f, start, towards, [](GridGraph::Node, Cost, Cost) { return true; });
  ++fields_computed_;
  fields_.push_front(std::move(f));
  while (fields_.size() > cached_fields_) fields_.pop_back();
  return fields_.front();
}

std::vector<planner::Cell> SiteMap::backTo(const Field& f, GridGraph::Node from, std::optional<GridGraph::Node> start) const {
  // Along the directions each cell was reached by, to the search's start.
  const GridGraph::Node end = start.value_or(f.start);
  std::vector<planner::Cell> cells;
  for (GridGraph::Node n = from;; n = graph_.neighbour(n, GridGraph::opposite(f.from[n]))) {
    cells.push_back(graph_.cell(n));
    if (n == end || cells.size() > graph_.nodeCount()) break;
  }
  return cells;
}

std::optional<double> SiteMap::nearestReached(const Field& f, planner::Cell around, planner::Cell& at) const {
  const int near = clearanceCells();
  std::optional<double> best;
  for (int dy = -near; dy <= near; ++dy) {
    for (int dx = -near; dx <= near; ++dx) {
      const planner::Cell c{around.x + dx, around.y + dy};
      if (!grid_.inBounds(c)) continue;
      const float m = f.metres[graph_.node(c)];
      if (m < 0.0f) continue;
      const double total = static_cast<double>(m) + std::hypot(dx, dy) * grid_.resolution();
      if (!best || total < *best) {
        best = total;
        at = c;
      }
    }
  }
  return best;
}

std::vector<std::optional<SiteMap::Route>> SiteMap::routesTo(const planner::Pose2& to, const std::vector<planner::Pose2>& from) {
  std::lock_guard lock(mutex_);
  std::vector<std::optional<Route>> out(from.size());
  const auto b = grid_.worldToCell({to.x, to.y});
  if (!b || !knownPassable(*b)) return out;
  const Field& f = fieldFrom(graph_.node(*b), true);
  for (std::size_t k = 0; k < from.size(); ++k) {
    const auto a = grid_.worldToCell({from[k].x, from[k].y});
    if (!a || !knownPassable(*a)) continue;
    // Around the start only the known map counts (the vehicle there is what the others' scanners
    // saw): the nearest cell the field reached within the clearance, plus the straight way.
    planner::Cell begin = *a;
    const std::optional<double> best = nearestReached(f, *a, begin);
    if (!best) continue;
    Route r;
    r.length_m = *best;
    r.cells = backTo(f, graph_.node(begin));
    out[k] = std::move(r);
  }
  return out;
}

void SiteMap::guideChoices(bool on) {
  std::lock_guard lock(mutex_);
  guided_ = on;
}

std::optional<SiteMap::Choice> SiteMap::cheapestTo(const planner::Pose2& to, const std::vector<planner::Pose2>& from,
                                                   const std::function<double(std::size_t, const Route&)>& extra) {
  std::lock_guard lock(mutex_);
  const auto b = grid_.worldToCell({to.x, to.y});
  if (!b || !knownPassable(*b)) return std::nullopt;
  const GridGraph::Node goal = graph_.node(*b);
  const double res = grid_.resolution();
  const double metres_per_cost = res / static_cast<double>(planner::kCostScale);  // free floor
  const int near = clearanceCells();
  constexpr double kNone = std::numeric_limits<double>::infinity();
  // Each start's way in: of the cells within the clearance round it (where only the known map
  // counts), the one whose cost plus the straight way from the start is least.
  struct Start {
    planner::Cell at;
    double entry = kNone;
    GridGraph::Node entry_node = 0;
    bool done = false;
  };
  std::vector<Start> starts(from.size());
  std::vector<std::pair<GridGraph::Node, std::size_t>> round;  // (cell near a start, which start), by cell
  std::size_t pending = 0;
  for (std::size_t k = 0; k < from.size(); ++k) {
    const auto a = grid_.worldToCell({from[k].x, from[k].y});
    if (!a || !knownPassable(*a)) {
      starts[k].done = true;
      continue;
    }
    starts[k].at = *a;
    ++pending;
    for (int dy = -near; dy <= near; ++dy) {
      for (int dx = -near; dx <= near; ++dx) {
        const planner::Cell c{a->x + dx, a->y + dy};
        if (grid_.inBounds(c)) round.emplace_back(graph_.node(c), k);
      }
    }
  }
  if (pending == 0) return std::nullopt;  // none on the map's free floor: no way for any
  std::sort(round.begin(), round.end());
  for (const auto& r : round) near_start_[r.first] = 1;

  // The field is scratch: written where the search reaches, read only there (the starts' entry
  // cells and the ways back from them).
  Field& f = scratch_;
  std::optional<Choice> best;
  double lowest_pending = kNone;  // the least entry of the starts not yet decided
  // A start is decided once its entry is at most the search's bound: no cell settled later can
  // give it a cheaper one.
  const auto decide = [&](double settled_up_to) {
    if (lowest_pending > settled_up_to) return;
    lowest_pending = kNone;
    for (std::size_t k = 0; k < starts.size(); ++k) {
      Start& s = starts[k];
      if (s.done || s.entry == kNone) continue;
      if (s.entry > settled_up_to) {
        lowest_pending = std::min(lowest_pending, s.entry);
        continue;
      }
      s.done = true;
      --pending;
      Route r;
      const planner::Cell e = graph_.cell(s.entry_node);
      r.length_m = static_cast<double>(f.metres[s.entry_node]) + std::hypot(e.x - s.at.x, e.y - s.at.y) * res;
      r.cells = backTo(f, s.entry_node, goal);
      const double added = extra ? std::max(0.0, extra(k, r)) : 0.0;
      if (!best || s.entry + added < best->cost_m + best->extra_m) {
        best = Choice{k, std::move(r), s.entry, added, 0};
      }
    }
  };
  // A* towards the nearest start: a start's cost is at least the octile distance to one of the
  // cells round it, so at least the octile distance to it less that of the round's corner. The
  // least of these over the starts is a consistent lower bound (each is; the least of such is),
  // and the search then reaches out towards the vehicles instead of round the goal alike.
  std::vector<std::pair<int, int>> targets;  // the starts' padded coordinates
  for (const Start& s : starts) {
    if (s.done) continue;
    const GridGraph::Node n = graph_.node(s.at);
    targets.emplace_back(graph_.paddedX(n), graph_.paddedY(n));
  }
  const Cost corner = graph_.octile(0, 0, near, near);
  const auto heuristic = [&](GridGraph::Node n) {
    const int x = graph_.paddedX(n), y = graph_.paddedY(n);
    Cost least = planner::kInfiniteCost;
    for (const auto& [tx, ty] : targets) least = std::min(least, graph_.octile(x, y, tx, ty));
    return least > corner ? least - corner : Cost{0};
  };
  bool stopped = false;
  const std::size_t expanded = search(f, goal, true, [&](GridGraph::Node u, Cost gu, Cost bound) {
    const double cost = static_cast<double>(gu) * metres_per_cost;
    // Every way to a start through a cell not yet settled costs at least this much.
    const double settled_up_to = static_cast<double>(bound) * metres_per_cost;
    decide(settled_up_to);
    // Every start still open costs at least this much (extra adds, never takes away).
    stopped = pending == 0 || (best && best->cost_m + best->extra_m <= settled_up_to);
    if (stopped) return false;
    if (near_start_[u]) {
      const planner::Cell c = graph_.cell(u);
      for (auto it = std::lower_bound(round.begin(), round.end(), std::make_pair(u, std::size_t{0})); it != round.end() && it->first == u; ++it) {
        Start& s = starts[it->second];
        if (s.done) continue;
        const double entry = cost + std::hypot(c.x - s.at.x, c.y - s.at.y) * res;
        if (entry < s.entry) {
          s.entry = entry;
          s.entry_node = u;
          lowest_pending = std::min(lowest_pending, entry);
        }
      }
    }
    return true;
  }, false, guided_ ? std::function<Cost(GridGraph::Node)>(heuristic) : nullptr);
  if (!stopped) decide(kNone);  // the search ran out: what was reached is final
  for (const auto& r : round) near_start_[r.first] = 0;
  if (best) best->expanded = expanded;
  return best;
}

std::optional<double> SiteMap::pathLength(const planner::Pose2& from, const planner::Pose2& to) {
  std::lock_guard lock(mutex_);
  const auto r = routeLocked(from, to, false);
  if (!r) return std::nullopt;
  return r->length_m;
}

std::optional<SiteMap::Route> SiteMap::route(const planner::Pose2& from, const planner::Pose2& to) {
  std::lock_guard lock(mutex_);
  return routeLocked(from, to, true);
}

std::optional<SiteMap::Route> SiteMap::routeLocked(const planner::Pose2& from, const planner::Pose2& to, bool cells) {
  const auto a = grid_.worldToCell({from.x, from.y}), b = grid_.worldToCell({to.x, to.y});
  if (!a || !b || !knownPassable(*a) || !knownPassable(*b)) return std::nullopt;
  const Field& f = fieldFrom(graph_.node(*a));
  // At the goal, too, what was sensed may be a vehicle standing there: the nearest reached cell
  // within the clearance, plus the straight way from it.
  planner::Cell end = *b;
  const std::optional<double> best = nearestReached(f, *b, end);
  if (!best) return std::nullopt;
  Route r;
  r.length_m = *best;
  if (cells) {
    r.cells = backTo(f, graph_.node(end));
    std::reverse(r.cells.begin(), r.cells.end());
  }
  return r;
}

}  // namespace agv::server
