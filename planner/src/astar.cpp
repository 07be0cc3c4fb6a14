#include "agv/planner/astar.hpp"

#include <algorithm>
#include <bit>

namespace agv::planner {

AStar::AStar(const OccupancyGrid& grid, const PlannerOptions& options)
    : Planner(grid, options),
      tag_(graph_.nodeCount(), 0),
      g_(graph_.nodeCount(), kInfiniteCost),
      // Open f values span at most two moves: f(u) = f(v) + c(v, u) + h(u) - h(v) <= f(v) + 2 c.
      open_(2 * graph_.maxMoveCost()) {}

std::size_t AStar::memoryBytes() const {
  // Tag and g; the graph's cost and move bytes; the open list.
  return graph_.nodeCount() * (sizeof(Tag) + sizeof(Cost) + 2) + open_.memoryBytes();
}

bool AStar::search(Budget& budget) {
  open_.clear();
  if (++generation_ == kGenerations) {  // wrapped: clear the tags once every 4095 searches
    std::fill(tag_.begin(), tag_.end(), Tag{0});
    generation_ = 1;
  }
  const Node start = startNode();
  const Node goal = goalNode();
  const bool canonical = options().canonical_path;
  const auto stamp = static_cast<Tag>(generation_ << kGenerationShift);

  g_[goal] = 0;
  tag_[goal] = stamp;
  const int sx = graph_.paddedX(start), sy = graph_.paddedY(start);
  open_.push(goal, graph_.heuristic(goal, start));
  Cost optimal = kInfiniteCost;  // the start's f once closed (canonical: settle the rest of it)
  while (!open_.empty()) {
    if (optimal != kInfiniteCost && open_.minF() > optimal) return true;
    const Node v = open_.pop();
    if (closed(v)) continue;  // an older entry of a state whose cost dropped since
    if (!budget.spend()) return false;
    tag_[v] = static_cast<Tag>(tag_[v] | kClosed);
    const Cost gv = g_[v];
    if (v == start) {
      if (!canonical) return true;
      optimal = gv;
      continue;
    }
    const int vx = graph_.paddedX(v), vy = graph_.paddedY(v);
    for (unsigned moves = graph_.moves(v); moves != 0; moves &= moves - 1) {
      const int d = std::countr_zero(moves);
      const Node u = graph_.neighbour(v, d);
      const Tag tag = tag_[u];
      const bool known = (tag >> kGenerationShift) == generation_;
      if (known && (tag & kClosed) != 0) continue;
      const Cost gu = gv + graph_.enterCost(v, d);
      if (known && gu >= g_[u]) continue;
      g_[u] = gu;
      tag_[u] = static_cast<Tag>(stamp | GridGraph::opposite(d));
      const int ux = vx + GridGraph::kDx[static_cast<std::size_t>(d)];
      const int uy = vy + GridGraph::kDy[static_cast<std::size_t>(d)];
      open_.push(u, gu + graph_.octile(ux, uy, sx, sy));
    }
  }
  return true;  // open list exhausted: the start is unreachable, or (canonical) its f settled
}

Cost AStar::costToGoal(Node node) const {
  // Only closed states are final; open ones are upper bounds, which the canonical descent never
  // mistakes for optimal ones (an over-estimate cannot tie with the optimum).
  return seen(node) ? g_[node] : kInfiniteCost;
}

std::vector<GridGraph::Node> AStar::nativePath() const {
  std::vector<Node> path{startNode()};
  const Node goal = goalNode();
  Node at = startNode();
  while (at != goal) {
    if (!seen(at) || path.size() > graph_.nodeCount()) return {};
    at = graph_.neighbour(at, tag_[at] & kDirection);
    path.push_back(at);
  }
  return path;
}

}  // namespace agv::planner
