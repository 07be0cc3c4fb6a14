#include "agv/planner/map_generator.hpp"

#include <algorithm>

namespace agv::planner {

namespace {

void fillBox(OccupancyGrid& grid, CellBox box, std::uint8_t cost) {
  box = box.clipped(grid.width(), grid.height());
  for (int y = box.y0; y < box.y1; ++y) {
    for (int x = box.x0; x < box.x1; ++x) grid.setCost({x, y}, cost);
  }
}

OccupancyGrid warehouse(const MapGeneratorOptions& o, SplitMix64& rng) {
  OccupancyGrid grid(o.width, o.height, o.resolution_m);
  const int w = o.width, h = o.height;
  // Outer walls.
  fillBox(grid, {0, 0, w, 1}, kLethalCost);
  fillBox(grid, {0, h - 1, w, h}, kLethalCost);
  fillBox(grid, {0, 0, 1, h}, kLethalCost);
  fillBox(grid, {w - 1, 0, w, h}, kLethalCost);
  // Racks (1.2 m deep: 4 cells) in rows along x with 2.4 m aisles (8 cells) between them, broken
  // by cross aisles; a loading dock free of racks along the bottom with a few pillars.
  const int margin = std::max(4, w / 20);
  const int dock = std::max(8, h / 6);
  const int depth = 4, aisle = 8, cross = 8;
  const int run = std::max(16, w / 5);
  for (int y = margin; y + depth <= h - dock; y += depth + aisle) {
    for (int x0 = margin; x0 < w - margin; x0 += run + cross) {
      const int x1 = std::min(w - margin, x0 + run);
      if (x1 - x0 >= 4) fillBox(grid, {x0, y, x1, y + depth}, kLethalCost);
    }
  }
  for (int i = 0; i < std::max(2, w / 16); ++i) {
    const int px = margin + rng.below(std::max(1, w - 2 * margin));
    const int py = h - dock + 3 + rng.below(std::max(1, dock - 6));
    fillBox(grid, {px, py, px + 2, py + 2}, kLethalCost);
  }
  // A few pallets left in the aisles.
  for (int i = 0; i < std::max(2, (w * h) / 4000); ++i) {
    const int gx = margin + rng.below(std::max(1, w - 2 * margin));
    const int gy = margin + rng.below(std::max(1, h - dock - margin));
    if (grid.cost({gx, gy}) == kFreeCost) fillBox(grid, {gx, gy, gx + 2, gy + 2}, kLethalCost);
  }
  return grid;
}

OccupancyGrid random(const MapGeneratorOptions& o, SplitMix64& rng) {
  OccupancyGrid grid(o.width, o.height, o.resolution_m);
  for (auto& c : grid.costs()) c = rng.uniform() < o.density ? kLethalCost : kFreeCost;
  return grid;
}

}  // namespace

OccupancyGrid generateMap(const MapGeneratorOptions& options) {
  SplitMix64 rng(options.seed);
  switch (options.kind) {
    case MapKind::Warehouse: return warehouse(options, rng);
    case MapKind::Random: return random(options, rng);
  }
  return {};
}

}  // namespace agv::planner
