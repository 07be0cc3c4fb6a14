#pragma once

#include <cstdint>
#include <vector>

#include "agv/planner/indexed_heap.hpp"
#include "agv/planner/planner.hpp"

namespace agv::planner {

/// D* as the seed paper describes it (Stentz, "Optimal and Efficient Path Planning for Partially-
/// Known Environments", ICRA 1994).
///
/// Every state X has a tag t(X) (NEW, OPEN, CLOSED), a path cost h(X) to the goal, a key k(X)
/// (the smallest h(X) since it was last put on the OPEN list) and a back pointer b(X) to the next
/// state towards the goal. PROCESS-STATE expands the OPEN state with the smallest key k_min: as a
/// LOWER state (k = h) it propagates cost reductions, as a RAISE state (k < h) it first tries to
/// lower itself from neighbours and then passes the increase on. MODIFY-COST puts the ends of a
/// changed arc back on the OPEN list, so that only the affected area is recomputed. There is no
/// heuristic: the first search is a Dijkstra search from the goal that stops once the start is
/// CLOSED; a re-plan stops once k_min >= h(start).
///
/// In Stentz's notation c(X, Y) is the cost of the arc from Y to X.
class DStar final : public Planner {
 public:
  DStar(const OccupancyGrid& grid, const PlannerOptions& options = {});
  std::string_view name() const override { return "dstar"; }
  std::size_t memoryBytes() const override;

  enum class Tag : std::uint8_t { New, Open, Closed };
  Tag tag(Cell c) const { return tag_[graph_.node(c)]; }

 protected:
  void reset() override;
  void onCostChanged(Node node) override;
  bool search(Budget& budget) override;
  Cost costToGoal(Node node) const override { return tag_[node] == Tag::New ? kInfiniteCost : h_[node]; }
  std::vector<Node> nativePath() const override;

 private:
  static constexpr std::uint8_t kNoPointer = 0xFF;

  /// INSERT(X, h_new) of the paper.
  void insert(Node x, Cost h_new);
  /// PROCESS-STATE of the paper; returns false if the OPEN list was empty.
  bool processState();
  Cost kMin() const { return open_.empty() ? kInfiniteCost : open_.topKey().k1; }
  /// c(Y, X) for Y the neighbour of X in direction d: the arc from X to Y.
  Cost arcFrom(Node x, int d) const { return graph_.arcCost(x, d); }
  /// c(X, Y) for Y the neighbour of X in direction d: the arc from Y to X.
  Cost arcTo(Node x, int d) const {
    return graph_.arcCost(graph_.neighbour(x, d), GridGraph::opposite(d));
  }
  bool pointsTo(Node y, int d_from_x_to_y) const {
    return back_[y] == static_cast<std::uint8_t>(GridGraph::opposite(d_from_x_to_y));
  }

  std::vector<Cost> h_;
  std::vector<Tag> tag_;
  std::vector<std::uint8_t> back_;  ///< b(X) as the direction from X to the next state
  std::vector<Node> touched_;
  IndexedHeap open_;
  bool initialised_ = false;
};

}  // namespace agv::planner
