#include "agv/planner/astar.hpp"

#include <algorithm>
#include <bit>

namespace agv::planner {

AStar::AStar(const OccupancyGrid& grid, const PlannerOptions& options)
    : Planner(grid, options), tag_(graph_.nodeCount(), 0), g_(graph_.nodeCount(), kInfiniteCost) {
  // Open f values span at most two moves: f(u) = f(v) + c(v, u) + h(u) - h(v) <= f(v) + 2 c.
  const Cost window = 2 * graph_.maxMoveCost();
  std::size_t buckets = 4;
  while (buckets < (window >> kBucketShift) + 3) buckets *= 2;
  buckets_.resize(buckets);
  bucket_mask_ = buckets - 1;
}

std::size_t AStar::memoryBytes() const {
  // Tag and g; the graph's cost and move bytes; the open list.
  std::size_t runs = 0;
  for (const auto& b : buckets_) runs += b.capacity();
  return graph_.nodeCount() * (sizeof(Tag) + sizeof(Cost) + 2) + items_.capacity() * sizeof(Item) +
         runs * sizeof(Run) + buckets_.size() * sizeof(buckets_[0]);
}

void AStar::push(Node id, Cost f) {
  const auto item = static_cast<std::uint32_t>(items_.size());
  std::vector<Run>& runs = buckets_[(f >> kBucketShift) & bucket_mask_];
  ++queued_;
  // Runs are in decreasing f, the smallest at the back; a bucket rarely holds more than two.
  std::size_t i = runs.size();
  while (i > 0 && runs[i - 1].f < f) --i;
  if (i > 0 && runs[i - 1].f == f) {
    items_.push_back({id, runs[i - 1].head});
    runs[i - 1].head = item;
    return;
  }
  items_.push_back({id, kNone});
  runs.insert(runs.begin() + static_cast<std::ptrdiff_t>(i), Run{f, item});
}

Cost AStar::minF() {
  while (buckets_[cursor_ & bucket_mask_].empty()) ++cursor_;
  return buckets_[cursor_ & bucket_mask_].back().f;
}

GridGraph::Node AStar::pop() {
  minF();
  std::vector<Run>& runs = buckets_[cursor_ & bucket_mask_];
  Run& run = runs.back();
  const Item item = items_[run.head];
  run.head = item.next;
  if (run.head == kNone) runs.pop_back();
  --queued_;
  return item.id;
}

bool AStar::search(Budget& budget) {
  for (auto& b : buckets_) b.clear();
  items_.clear();
  queued_ = 0;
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
  const Cost f_goal = graph_.heuristic(goal, start);
  cursor_ = f_goal >> kBucketShift;
  push(goal, f_goal);
  Cost optimal = kInfiniteCost;  // the start's f once closed (canonical: settle the rest of it)
  while (queued_ != 0) {
    if (optimal != kInfiniteCost && minF() > optimal) return true;
    const Node v = pop();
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
      push(u, gu + graph_.octile(ux, uy, sx, sy));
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
