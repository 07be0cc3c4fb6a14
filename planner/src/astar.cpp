#include "agv/planner/astar.hpp"

#include <algorithm>

namespace agv::planner {

namespace {
// Min-heap order on (f, tie).
bool after(Cost fa, Cost ta, Cost fb, Cost tb) { return fa > fb || (fa == fb && ta > tb); }
}  // namespace

AStar::AStar(const OccupancyGrid& grid, const PlannerOptions& options)
    : Planner(grid, options),
      g_(graph_.nodeCount(), kInfiniteCost),
      stamp_(graph_.nodeCount(), 0),
      flags_(graph_.nodeCount(), kNoParent) {}

std::size_t AStar::memoryBytes() const {
  return graph_.nodeCount() * (sizeof(Cost) + sizeof(std::uint32_t) + 2) +
         open_.capacity() * sizeof(OpenEntry);
}

void AStar::push(OpenEntry entry) {
  open_.push_back(entry);
  std::size_t i = open_.size() - 1;
  while (i > 0) {
    const std::size_t parent = (i - 1) / 2;
    if (!after(open_[parent].f, open_[parent].tie, entry.f, entry.tie)) break;
    open_[i] = open_[parent];
    i = parent;
  }
  open_[i] = entry;
}

AStar::OpenEntry AStar::pop() {
  const OpenEntry top = open_.front();
  const OpenEntry last = open_.back();
  open_.pop_back();
  const std::size_t n = open_.size();
  if (n == 0) return top;
  std::size_t i = 0;
  while (true) {
    std::size_t child = 2 * i + 1;
    if (child >= n) break;
    if (child + 1 < n && after(open_[child].f, open_[child].tie, open_[child + 1].f,
                               open_[child + 1].tie)) {
      ++child;
    }
    if (!after(last.f, last.tie, open_[child].f, open_[child].tie)) break;
    open_[i] = open_[child];
    i = child;
  }
  open_[i] = last;
  return top;
}

bool AStar::search(Budget& budget) {
  if (++generation_ == 0) {  // wrapped: clear the stamps once every 2^32 searches
    std::fill(stamp_.begin(), stamp_.end(), 0);
    generation_ = 1;
  }
  open_.clear();
  const Node start = startNode();
  const Node goal = goalNode();
  const bool canonical = options().canonical_path;
  const auto tieOf = [canonical](Cost g) { return canonical ? g : kInfiniteCost - g; };

  stamp_[goal] = generation_;
  g_[goal] = 0;
  flags_[goal] = kNoParent;
  const int sx = graph_.paddedX(start), sy = graph_.paddedY(start);
  push({graph_.heuristic(goal, start), tieOf(0), goal});
  while (!open_.empty()) {
    const OpenEntry top = pop();
    const Node v = top.node;
    if ((flags_[v] & kClosed) != 0 || top.tie != tieOf(g_[v])) continue;  // stale entry
    if (!budget.spend()) return false;
    flags_[v] |= kClosed;
    if (v == start) return true;
    const Cost gv = g_[v];
    const int vx = graph_.paddedX(v), vy = graph_.paddedY(v);
    for (int d = 0; d < GridGraph::kDirections; ++d) {
      const Node u = graph_.neighbour(v, d);
      if (!graph_.passable(u)) continue;
      if ((d & 1) != 0 && !graph_.diagonalClear(v, d)) continue;
      const Cost gu = gv + graph_.enterCost(v, d);
      if (seen(u)) {
        if ((flags_[u] & kClosed) != 0 || gu >= g_[u]) continue;
      } else {
        stamp_[u] = generation_;
      }
      g_[u] = gu;
      flags_[u] = static_cast<std::uint8_t>(GridGraph::opposite(d));
      const int ux = vx + GridGraph::kDx[static_cast<std::size_t>(d)];
      const int uy = vy + GridGraph::kDy[static_cast<std::size_t>(d)];
      push({gu + graph_.octile(ux, uy, sx, sy), tieOf(gu), u});
    }
  }
  return true;  // open list exhausted: the start is unreachable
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
    const std::uint8_t dir = flags_[at] & 0x0F;
    if (!seen(at) || dir == kNoParent || path.size() > graph_.nodeCount()) return {};
    at = graph_.neighbour(at, dir);
    path.push_back(at);
  }
  return path;
}

}  // namespace agv::planner
