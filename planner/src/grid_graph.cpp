#include "agv/planner/grid_graph.hpp"

#include <cmath>

namespace agv::planner {

GridGraph::GridGraph(const OccupancyGrid& grid, const CostOptions& options)
    : width_(grid.width()), height_(grid.height()), stride_(grid.width() + 2), options_(options) {
  for (int d = 0; d < kDirections; ++d) {
    offset_[static_cast<std::size_t>(d)] =
        static_cast<std::int64_t>(kDy[static_cast<std::size_t>(d)]) * stride_ +
        kDx[static_cast<std::size_t>(d)];
  }
  const double lengths[2] = {1.0, std::sqrt(2.0)};
  diagonal_ = static_cast<Cost>(std::llround(lengths[1] * static_cast<double>(kCostScale)));
  for (int c = 0; c < 256; ++c) {
    const auto byte = static_cast<std::uint8_t>(c);
    passable_[static_cast<std::size_t>(c)] =
        byte < kInscribedCost || (byte == kUnknownCost && options.unknown_is_free);
    const double graded = byte <= kMaxGradedCost ? static_cast<double>(byte) : 0.0;
    for (int k = 0; k < 2; ++k) {
      const double factor = 1.0 + options.cost_weight * graded / kMaxGradedCost;
      move_cost_[static_cast<std::size_t>(k)][static_cast<std::size_t>(c)] = static_cast<Cost>(
          std::llround(lengths[k] * factor * static_cast<double>(kCostScale)));
    }
  }
  costs_.assign(static_cast<std::size_t>(stride_) * static_cast<std::size_t>(height_ + 2),
                kLethalCost);
  for (int y = 0; y < height_; ++y) {
    for (int x = 0; x < width_; ++x) costs_[node({x, y})] = grid.cost({x, y});
  }
  if (grid.hasWater()) {
    water_.assign(costs_.size(), 0);
    for (int y = 0; y < height_; ++y) {
      for (int x = 0; x < width_; ++x) water_[node({x, y})] = grid.water({x, y}) ? 1 : 0;
    }
  }
  moves_.assign(costs_.size(), 0);  // the padding has no moves
  for (int y = 0; y < height_; ++y) {
    for (int x = 0; x < width_; ++x) moves_[node({x, y})] = computeMoves(node({x, y}));
  }
}

Cost GridGraph::maxMoveCost() const {
  Cost most = 0;
  for (std::size_t c = 0; c < 256; ++c) {
    if (passable_[c] && move_cost_[1][c] > most) most = move_cost_[1][c];
  }
  return most;
}

std::uint8_t GridGraph::computeMoves(Node n) const {
  // arcCost(n, d) finite, worked out once per neighbour: the straight moves first, then each
  // diagonal from the two straight ones beside it (no corner cutting) and its own cell.
  if (!passable(n)) return 0;
  unsigned mask = 0;
  for (int d = 0; d < kDirections; d += 2) {
    const Node v = neighbour(n, d);
    if (passable(v) && sameTerrain(n, v)) mask |= 1U << d;
  }
  for (int d = 1; d < kDirections; d += 2) {
    const unsigned sides = (1U << (d - 1)) | (1U << ((d + 1) & 7));
    if ((mask & sides) != sides) continue;
    const Node v = neighbour(n, d);
    if (passable(v) && sameTerrain(n, v)) mask |= 1U << d;
  }
  return static_cast<std::uint8_t>(mask);
}

bool GridGraph::setWater(Cell c, bool water) {
  if (water_.empty()) {
    if (!water) return false;
    water_.assign(costs_.size(), 0);
  }
  std::uint8_t& slot = water_[node(c)];
  if ((slot != 0) == water) return false;
  slot = water ? 1 : 0;
  refreshMoves(c);
  return true;
}

void GridGraph::refreshMoves(Cell c) {
  // A node's moves depend on its eight neighbours (the diagonals' corners among them).
  for (int dy = -1; dy <= 1; ++dy) {
    for (int dx = -1; dx <= 1; ++dx) {
      const Cell n{c.x + dx, c.y + dy};
      if (inBounds(n)) moves_[node(n)] = computeMoves(node(n));
    }
  }
}

bool GridGraph::setCost(Cell c, std::uint8_t cost) {
  std::uint8_t& slot = costs_[node(c)];
  if (slot == cost) return false;
  const bool was_passable = passable_[slot];
  slot = cost;
  if (was_passable != passable_[cost]) refreshMoves(c);  // else the same moves, at another cost
  return true;
}

}  // namespace agv::planner
