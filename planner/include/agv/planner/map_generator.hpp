#pragma once

#include <cstdint>

#include "agv/planner/occupancy_grid.hpp"

namespace agv::planner {

/// Maps of agvd's own making, deterministic for a seed (the same bytes on every platform).
enum class MapKind {
  Warehouse,  ///< outer walls, rows of racks with aisles and cross aisles, a few pillars
  Random,     ///< independent blocked cells with the given density
};

struct MapGeneratorOptions {
  MapKind kind = MapKind::Warehouse;
  int width = 256;
  int height = 256;
  double density = 0.2;  ///< Random: fraction of blocked cells
  std::uint32_t seed = 1;
  double resolution_m = 0.30;
};

OccupancyGrid generateMap(const MapGeneratorOptions& options);

/// A small deterministic pseudo-random generator (SplitMix64): unlike std distributions, the same
/// sequence everywhere.
class SplitMix64 {
 public:
  explicit SplitMix64(std::uint64_t seed) : state_(seed) {}
  std::uint64_t next() {
    std::uint64_t z = (state_ += 0x9E3779B97F4A7C15ULL);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
    return z ^ (z >> 31);
  }
  /// Uniform integer in [0, n).
  int below(int n) { return static_cast<int>(next() % static_cast<std::uint64_t>(n)); }
  /// Uniform in [0, 1).
  double uniform() { return static_cast<double>(next() >> 11) * 0x1.0p-53; }

 private:
  std::uint64_t state_;
};

}  // namespace agv::planner
