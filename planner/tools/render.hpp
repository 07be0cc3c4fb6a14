#pragma once

#include <filesystem>
#include <vector>

#include "agv/planner/occupancy_grid.hpp"

namespace agv::tools {

struct RenderOptions {
  int pixels_per_cell = 4;
  std::vector<planner::Cell> path;  ///< drawn dotted, start and goal marked
};

/// Draws a cost grid the way the seed paper's Fig. 7 does: free cells white, graded costs darker
/// the costlier they are, inscribed cells dark grey, lethal cells hatched, unknown cells pale blue,
/// the path as dots. The format follows the extension: .png or .svg. Throws std::runtime_error
/// if the file cannot be written or the extension is neither.
void renderMap(const planner::OccupancyGrid& grid, const RenderOptions& options,
               const std::filesystem::path& file);

}  // namespace agv::tools
