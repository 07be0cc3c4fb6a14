#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <vector>

#include "agv/planner/occupancy_grid.hpp"

namespace agv::planner {

/// Path costs are integers: one straight move over a free cell costs kCostScale, a diagonal one
/// round(sqrt(2) * kCostScale). Integers make costs exactly comparable across algorithms (D* and
/// D* Lite compare sums for equality). The scale is fine enough that a path's cost in cells is
/// exact to the 8 decimals benchmark files print: the rounding error is 3.7e-10 per diagonal
/// move (2e-7 over a 1000-cell path), and two paths' costs can only swap order when they differ
/// by more than 30000 diagonal moves. A path of 10^9 cells at the highest graded cost still fits.
using Cost = std::uint64_t;
inline constexpr Cost kCostScale = 1'000'000'000;
inline constexpr Cost kInfiniteCost = std::numeric_limits<Cost>::max();

/// Saturating addition: anything plus infinity is infinity.
inline Cost addCost(Cost a, Cost b) {
  return (a == kInfiniteCost || b == kInfiniteCost) ? kInfiniteCost : a + b;
}
/// A cost in cells (one straight move = 1.0), the unit of Moving AI benchmark lengths.
inline double costInCells(Cost c) {
  return c == kInfiniteCost ? std::numeric_limits<double>::infinity()
                            : static_cast<double>(c) / static_cast<double>(kCostScale);
}

/// How cell costs turn into move costs.
struct CostOptions {
  /// A move of length L (1 or sqrt(2) cells) into a cell of cost c (0..252) costs
  /// L * (1 + cost_weight * c / 252). 0 gives plain octile distance.
  double cost_weight = 1.0;
  /// Unknown cells (255) are traversable at cost 0 (the free-space assumption), or blocked.
  bool unknown_is_free = true;
};

/// The 8-connected search graph over an OccupancyGrid.
///
/// Cells are addressed by a *node index* into a grid padded with one blocked cell on every side, so
/// that neighbour lookups never need bounds checks. Directions 0..7 are E, NE, N, NW, W, SW, S, SE
/// (N is towards row 0); even directions are straight, odd ones diagonal. A diagonal move is allowed
/// only when both straight cells beside it are passable (no corner cutting). Not thread-safe.
class GridGraph {
 public:
  using Node = std::uint32_t;
  static constexpr int kDirections = 8;
  static constexpr std::array<int, 8> kDx = {1, 1, 0, -1, -1, -1, 0, 1};
  static constexpr std::array<int, 8> kDy = {0, -1, -1, -1, 0, 1, 1, 1};
  static constexpr int opposite(int d) { return (d + 4) & 7; }

  GridGraph() = default;
  GridGraph(const OccupancyGrid& grid, const CostOptions& options);

  int width() const { return width_; }
  int height() const { return height_; }
  /// Node indices per row (the padded width): neighbour(n, d) - n is dy * stride() + dx.
  int stride() const { return stride_; }
  /// Number of node indices (the padded grid).
  std::size_t nodeCount() const { return costs_.size(); }
  const CostOptions& options() const { return options_; }

  bool inBounds(Cell c) const { return c.x >= 0 && c.y >= 0 && c.x < width_ && c.y < height_; }
  Node node(Cell c) const {
    return static_cast<Node>((c.y + 1) * stride_ + (c.x + 1));
  }
  Cell cell(Node n) const {
    return {static_cast<int>(n) % stride_ - 1, static_cast<int>(n) / stride_ - 1};
  }
  Node neighbour(Node n, int d) const {
    return static_cast<Node>(static_cast<std::int64_t>(n) + offset_[static_cast<std::size_t>(d)]);
  }

  std::uint8_t cost(Node n) const { return costs_[n]; }
  std::uint8_t cost(Cell c) const { return costs_[node(c)]; }
  bool passable(Node n) const { return passable_[costs_[n]]; }
  bool passable(Cell c) const { return inBounds(c) && passable(node(c)); }
  /// Sets the cost of a cell; returns whether it changed. Keeps moves() true for the cell and
  /// its neighbours.
  bool setCost(Cell c, std::uint8_t cost);
  /// Makes a cell water (Moving AI `W`) or land; returns whether it changed. Keeps moves() true.
  bool setWater(Cell c, bool water);
  /// The moves allowed out of `n`: bit d is set when arcCost(n, d) is finite. One byte per node,
  /// kept up to date by setCost, so that a search's neighbour loop reads one byte instead of
  /// checking passability, terrain and corners cell by cell. Moves are symmetric: bit d of n is
  /// bit opposite(d) of neighbour(n, d).
  std::uint8_t moves(Node n) const { return moves_[n]; }

  /// Cost of entering node `v` by a move in direction `d`, not checking passability.
  Cost enterCost(Node v, int d) const { return move_cost_[static_cast<std::size_t>(d & 1)][costs_[v]]; }
  /// Whether the two straight cells beside the diagonal move from `u` in direction `d` are passable
  /// (and of u's terrain: a diagonal between water and land cuts a corner too).
  bool diagonalClear(Node u, int d) const {
    const Node a = neighbour(u, (d + 7) & 7), b = neighbour(u, (d + 1) & 7);
    return passable(a) && passable(b) && sameTerrain(u, a) && sameTerrain(u, b);
  }
  /// Whether a move between `u` and `v` stays on one terrain: water is entered only from water
  /// and left only to water (Moving AI `W`). Always true on a grid without water.
  bool sameTerrain(Node u, Node v) const { return water_.empty() || water_[u] == water_[v]; }
  /// Cost of the move from `u` in direction `d`; infinite if either end is blocked, a corner is
  /// cut or the move changes terrain.
  Cost arcCost(Node u, int d) const {
    const Node v = neighbour(u, d);
    if (!passable(u) || !passable(v) || !sameTerrain(u, v)) return kInfiniteCost;
    if ((d & 1) != 0 && !diagonalClear(u, d)) return kInfiniteCost;
    return enterCost(v, d);
  }
  /// The moves out of a node whose cost or existence depends on its neighbour in direction `d`:
  /// the move into it and, for a straight neighbour, the two diagonals past its corner (the
  /// sides diagonalClear checks), as a mask of directions.
  static constexpr unsigned movesThrough(int d) {
    return (d & 1) != 0 ? 1U << d : (1U << d) | (1U << ((d + 1) & 7)) | (1U << ((d + 7) & 7));
  }
  /// Whether a cell's cost going from `from` to `to` makes no move cheaper and none possible
  /// that was not: it blocks the cell, or keeps it passable at no lower cost.
  bool noCheaper(std::uint8_t from, std::uint8_t to) const {
    return !passable_[to] || (passable_[from] && move_cost_[0][to] >= move_cost_[0][from] && move_cost_[1][to] >= move_cost_[1][from]);
  }
  /// The dearest single move on this graph (a diagonal into the dearest passable cell).
  Cost maxMoveCost() const;
  /// Octile distance in cost units, a consistent lower bound on the cost between two nodes.
  Cost heuristic(Node a, Node b) const {
    return octile(static_cast<int>(a) % stride_, static_cast<int>(a) / stride_,
                  static_cast<int>(b) % stride_, static_cast<int>(b) / stride_);
  }
  /// The same from padded coordinates (node % stride, node / stride), without divisions.
  Cost octile(int ax, int ay, int bx, int by) const {
    const auto dx = static_cast<Cost>(ax > bx ? ax - bx : bx - ax);
    const auto dy = static_cast<Cost>(ay > by ? ay - by : by - ay);
    return dx > dy ? dy * diagonal_ + (dx - dy) * kCostScale : dx * diagonal_ + (dy - dx) * kCostScale;
  }
  /// Padded coordinates of a node, for octile().
  int paddedX(Node n) const { return static_cast<int>(n) % stride_; }
  int paddedY(Node n) const { return static_cast<int>(n) / stride_; }

 private:
  int width_ = 0;
  int height_ = 0;
  int stride_ = 2;
  CostOptions options_{};
  Cost diagonal_ = 1'414'213'562;
  std::array<std::int64_t, 8> offset_{};
  std::array<bool, 256> passable_{};
  std::array<std::array<Cost, 256>, 2> move_cost_{};
  std::vector<std::uint8_t> costs_;
  std::vector<std::uint8_t> water_;  ///< per node 1 for water; empty when the grid has none
  std::vector<std::uint8_t> moves_;  ///< per node the mask of allowed moves (see moves())

  std::uint8_t computeMoves(Node n) const;
  void refreshMoves(Cell c);  ///< moves of `c` and its neighbours, after `c` changed
};

}  // namespace agv::planner
