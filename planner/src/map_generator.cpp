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
  // Racks: double rows 2 cells deep, 3-cell aisles between them, running along x, broken by
  // cross aisles every so often; a loading zone free of racks along the bottom.
  const int margin = std::max(3, w / 16);
  const int dock = std::max(4, h / 8);
  const int cross_every = std::max(12, w / 6);
  for (int y = margin; y + 2 < h - dock; y += 5) {
    for (int x0 = margin; x0 < w - margin; x0 += cross_every) {
      const int x1 = std::min(w - margin, x0 + cross_every - 3);
      if (x1 - x0 >= 2) fillBox(grid, {x0, y, x1, y + 2}, kLethalCost);
    }
  }
  // Pillars in the loading zone and a few random gaps opened in the racks.
  for (int i = 0; i < std::max(2, w / 24); ++i) {
    const int px = margin + rng.below(std::max(1, w - 2 * margin));
    const int py = h - dock + 1 + rng.below(std::max(1, dock - 3));
    fillBox(grid, {px, py, px + 1, py + 1}, kLethalCost);
  }
  for (int i = 0; i < std::max(2, (w * h) / 2000); ++i) {
    const int gx = margin + rng.below(std::max(1, w - 2 * margin));
    const int gy = margin + rng.below(std::max(1, h - dock - margin));
    fillBox(grid, {gx, gy, gx + 2, gy + 2}, kFreeCost);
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
