#include "agv/planner/astar.hpp"

#include <algorithm>
#include <bit>

namespace agv::planner {

AStar::AStar(const OccupancyGrid& grid, const PlannerOptions& options)
    : Planner(grid, options), state_(graph_.nodeCount()), open_(graph_.nodeCount()) {}

std::size_t AStar::memoryBytes() const {
  return graph_.nodeCount() * (sizeof(State) + 2) + open_.memoryBytes();  // + cost and move bytes
}

bool AStar::search(Budget& budget) {
  if (++generation_ == 0) {  // wrapped: clear the stamps once every 2^32 searches
    for (State& st : state_) st.stamp = 0;
    generation_ = 1;
  }
  open_.clear();  // O(open states of the last search)
  const Node start = startNode();
  const Node goal = goalNode();
  const bool canonical = options().canonical_path;
  const auto tieOf = [canonical](Cost g) { return canonical ? g : kInfiniteCost - g; };

  state_[goal] = {0, generation_, kNoParent};
  const int sx = graph_.paddedX(start), sy = graph_.paddedY(start);
  open_.insert(goal, {graph_.heuristic(goal, start), tieOf(0)});
  while (!open_.empty()) {
    const Node v = open_.top();
    State& sv = state_[v];
    if (!budget.spend()) return false;
    open_.remove(v);
    sv.flags |= kClosed;
    if (v == start) return true;
    const Cost gv = sv.g;
    const int vx = graph_.paddedX(v), vy = graph_.paddedY(v);
    // The graph's move mask, in the same order of directions as before it: the same search.
    for (unsigned moves = graph_.moves(v); moves != 0; moves &= moves - 1) {
      const int d = std::countr_zero(moves);
      const Node u = graph_.neighbour(v, d);
      const Cost gu = gv + graph_.enterCost(v, d);
      State& su = state_[u];
      if (su.stamp == generation_ && ((su.flags & kClosed) != 0 || gu >= su.g)) continue;
      su = {gu, generation_, static_cast<std::uint8_t>(GridGraph::opposite(d))};
      const int ux = vx + GridGraph::kDx[static_cast<std::size_t>(d)];
      const int uy = vy + GridGraph::kDy[static_cast<std::size_t>(d)];
      open_.upsert(u, {gu + graph_.octile(ux, uy, sx, sy), tieOf(gu)});
    }
  }
  return true;  // open list exhausted: the start is unreachable
}

Cost AStar::costToGoal(Node node) const {
  // Only closed states are final; open ones are upper bounds, which the canonical descent never
  // mistakes for optimal ones (an over-estimate cannot tie with the optimum).
  return seen(node) ? state_[node].g : kInfiniteCost;
}

std::vector<GridGraph::Node> AStar::nativePath() const {
  std::vector<Node> path{startNode()};
  const Node goal = goalNode();
  Node at = startNode();
  while (at != goal) {
    const std::uint8_t dir = state_[at].flags & 0x0F;
    if (!seen(at) || dir == kNoParent || path.size() > graph_.nodeCount()) return {};
    at = graph_.neighbour(at, dir);
    path.push_back(at);
  }
  return path;
}

}  // namespace agv::planner
