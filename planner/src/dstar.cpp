#include "agv/planner/dstar.hpp"

#include <algorithm>

namespace agv::planner {

DStar::DStar(const OccupancyGrid& grid, const PlannerOptions& options)
    : Planner(grid, options),
      h_(graph_.nodeCount(), kInfiniteCost),
      tag_(graph_.nodeCount(), Tag::New),
      back_(graph_.nodeCount(), kNoPointer),
      open_(graph_.nodeCount()) {}

std::size_t DStar::memoryBytes() const {
  return graph_.nodeCount() * (sizeof(Cost) + 3) + open_.memoryBytes() +
         touched_.capacity() * sizeof(Node);
}

void DStar::reset() {
  for (Node n : touched_) {
    h_[n] = kInfiniteCost;
    tag_[n] = Tag::New;
    back_[n] = kNoPointer;
  }
  touched_.clear();
  open_.clear();
  initialised_ = false;
}

void DStar::insert(Node x, Cost h_new) {
  Cost k = h_new;
  switch (tag_[x]) {
    case Tag::New:
      touched_.push_back(x);
      break;
    case Tag::Open:
      k = std::min(open_.keyOf(x).k1, h_new);
      break;
    case Tag::Closed:
      k = std::min(h_[x], h_new);
      break;
  }
  h_[x] = h_new;
  tag_[x] = Tag::Open;
  open_.upsert(x, {k, 0});
}

bool DStar::processState() {
  if (open_.empty()) return false;
  const Node x = open_.top();
  const Cost k_old = open_.topKey().k1;
  open_.remove(x);
  tag_[x] = Tag::Closed;

  if (k_old < h_[x]) {
    // RAISE state: try to lower h(X) through a neighbour whose cost is known to be optimal.
    for (int d = 0; d < GridGraph::kDirections; ++d) {
      const Node y = graph_.neighbour(x, d);
      if (tag_[y] == Tag::New || h_[y] > k_old) continue;
      const Cost via = addCost(h_[y], arcFrom(x, d));
      if (h_[x] > via) {
        back_[x] = static_cast<std::uint8_t>(d);
        h_[x] = via;
      }
    }
  }
  if (k_old == h_[x]) {
    // LOWER state: pass the (now optimal) cost on to the neighbours.
    for (int d = 0; d < GridGraph::kDirections; ++d) {
      const Node y = graph_.neighbour(x, d);
      const Cost via = addCost(h_[x], arcTo(x, d));
      const bool is_new = tag_[y] == Tag::New;
      if (is_new && via == kInfiniteCost) continue;  // unreachable through X: stays NEW
      if (is_new || (pointsTo(y, d) && h_[y] != via) || (!pointsTo(y, d) && h_[y] > via)) {
        back_[y] = static_cast<std::uint8_t>(GridGraph::opposite(d));
        insert(y, via);
      }
    }
  } else {
    // RAISE state that could not be lowered: propagate the increase.
    for (int d = 0; d < GridGraph::kDirections; ++d) {
      const Node y = graph_.neighbour(x, d);
      const Cost via = addCost(h_[x], arcTo(x, d));
      const bool is_new = tag_[y] == Tag::New;
      if (is_new && via == kInfiniteCost) continue;
      if (is_new || (pointsTo(y, d) && h_[y] != via)) {
        back_[y] = static_cast<std::uint8_t>(GridGraph::opposite(d));
        insert(y, via);
      } else if (!pointsTo(y, d) && h_[y] > via) {
        insert(x, h_[x]);
      } else if (!pointsTo(y, d) && h_[x] > addCost(h_[y], arcFrom(x, d)) &&
                 tag_[y] == Tag::Closed && h_[y] > k_old) {
        insert(y, h_[y]);
      }
    }
  }
  return true;
}

void DStar::onCostChanged(Node node) {
  if (!initialised_) return;
  // MODIFY-COST for every arc that depends on this cell: the arcs into and out of it and the
  // diagonals past its corners. Each such arc ends at the cell or one of its 8 neighbours, and
  // MODIFY-COST(X, Y) puts X back on the OPEN list if it is CLOSED.
  if (tag_[node] == Tag::Closed) insert(node, h_[node]);
  for (int d = 0; d < GridGraph::kDirections; ++d) {
    const Node x = graph_.neighbour(node, d);
    if (tag_[x] == Tag::Closed) insert(x, h_[x]);
  }
}

bool DStar::search(Budget& budget) {
  const Node start = startNode();
  if (!initialised_) {
    initialised_ = true;
    insert(goalNode(), 0);
  }
  // First search: until the start is CLOSED. Re-plans: until k_min >= h(start).
  while (!open_.empty() && !(tag_[start] == Tag::Closed && kMin() >= h_[start])) {
    if (!budget.spend()) return false;
    processState();
  }
  return true;
}

std::vector<GridGraph::Node> DStar::nativePath() const {
  // Follow the back pointers from the start, as the robot of the paper does.
  std::vector<Node> path{startNode()};
  const Node goal = goalNode();
  Node at = startNode();
  while (at != goal) {
    if (back_[at] == kNoPointer || path.size() > graph_.nodeCount()) return {};
    at = graph_.neighbour(at, back_[at]);
    path.push_back(at);
  }
  return path;
}

}  // namespace agv::planner
