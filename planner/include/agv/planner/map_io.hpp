#pragma once

#include <filesystem>
#include <iosfwd>
#include <limits>
#include <stdexcept>
#include <string>
#include <vector>

#include "agv/planner/occupancy_grid.hpp"

namespace agv::planner {

/// A map or scenario file that cannot be read: says which file, which line (0 if none) and what
/// was expected there.
class MapFormatError : public std::runtime_error {
 public:
  MapFormatError(std::string file, int line, const std::string& message);
  const std::string& file() const { return file_; }
  int line() const { return line_; }

 private:
  std::string file_;
  int line_;
};

// --- Moving AI benchmark formats (movingai.com/benchmarks/formats.html) -------------------------

/// Reads a Moving AI `.map` (`type octile`, `height`, `width`, `map`, then the rows). `.`, `G`, `S`
/// and `W` are passable (cost 0), `@`, `O` and `T` blocked (lethal). Row 0 is the first row.
OccupancyGrid readMovingAiMap(std::istream& in, const std::string& name = "<stream>",
                              double resolution_m = 0.30);
OccupancyGrid loadMovingAiMap(const std::filesystem::path& file, double resolution_m = 0.30);
/// Writes `.` for passable and unknown cells, `@` for inscribed and lethal ones.
void writeMovingAiMap(std::ostream& out, const OccupancyGrid& grid);
void saveMovingAiMap(const std::filesystem::path& file, const OccupancyGrid& grid);

/// One query of a `.scen` file: x is the column, y the row.
struct ScenarioQuery {
  int bucket = 0;
  std::string map;
  int map_width = 0;
  int map_height = 0;
  Cell start;
  Cell goal;
  double optimal_length = 0.0;  ///< in cells, octile moves, no corner cutting
  /// Half a unit of the last digit the file printed for optimal_length (0.005 for "16.24"): the
  /// precision an exact answer is compared at.
  double optimal_half_unit = 0.0;
  int line = 0;                 ///< line in the file, for messages
};

/// Half a unit of the last digit of a decimal number as printed: 0.5 for "16", 0.005 for
/// "16.24", 5e-7 for "1.5e-6". 0 if `text` is not a number.
double halfUnitOfLastDigit(const std::string& text);

std::vector<ScenarioQuery> readScenario(std::istream& in, const std::string& name = "<stream>");
std::vector<ScenarioQuery> loadScenario(const std::filesystem::path& file);
void writeScenario(std::ostream& out, const std::vector<ScenarioQuery>& queries);

/// A rectangular piece of map pasted over the base map by a dynamic scenario.
struct MapPatch {
  int width = 0;
  int height = 0;
  std::vector<std::uint8_t> costs;  ///< row-major, kFreeCost or kLethalCost
  /// Row-major, 1 where the patch has water (`W`: passable, but only from water); empty when
  /// it has none. A patch replaces the terrain too: its land cells turn water back into land.
  std::vector<std::uint8_t> water;
  bool isWater(int x, int y) const {
    return !water.empty() && water[static_cast<std::size_t>(y * width + x)] != 0;
  }
};

/// GPPC dynamic scenario (the GPPC 2023 dynamic track's start kit, `data/*.scen`):
///
///     version 2
///     height H
///     width W
///     cost K NAME...          K costs per query, one of them named `octile`
///     patch FILE              the patch file, relative to the scenario's folder
///     commands
///     Q BUCKET SX SY GX GY COST...   a query with its optimal cost(s), K of them
///     P BUCKET ID X Y                patch ID replaces the cells from (X, Y), its top left
///
/// Commands run in file order on a map of H x W cells that starts fully passable (the patches
/// build it). A patch must lie inside the map; so must every query's start and goal. A query whose
/// octile cost is negative (or `inf`) expects no path: the start kit does not say how such a
/// query is written, and this is how agvd reads and writes it.
struct DynamicEvent {
  enum class Kind { Patch, Query } kind = Kind::Query;
  int bucket = 0;
  int patch_id = 0;  ///< Patch: index into DynamicScenario::patches
  Cell at;           ///< Patch: top-left cell
  Cell start;        ///< Query
  Cell goal;         ///< Query
  double optimal_length = 0.0;     ///< Query: the octile cost; +infinity when no path is expected
  double optimal_half_unit = 0.0;  ///< as ScenarioQuery::optimal_half_unit
  int line = 0;
  bool expectsPath() const { return optimal_length != std::numeric_limits<double>::infinity(); }
};

struct DynamicScenario {
  int width = 0;
  int height = 0;
  std::vector<std::string> cost_names{"octile"};  ///< the `cost` line's names, in order
  std::string patch_file;  ///< as written in the header, relative to the scenario's folder
  std::vector<MapPatch> patches;
  std::vector<DynamicEvent> events;
};

/// The map a dynamic scenario starts from: height x width, every cell passable.
OccupancyGrid initialDynamicGrid(const DynamicScenario& dyn, double resolution_m);

/// Reads the scenario and the patch file it names (looked up next to the scenario).
DynamicScenario loadDynamicScenario(const std::filesystem::path& file);
DynamicScenario readDynamicScenario(std::istream& in, const std::string& name = "<stream>");
std::vector<MapPatch> readPatches(std::istream& in, const std::string& name = "<stream>");
void writeDynamicScenario(std::ostream& scen, std::ostream& patches, const DynamicScenario& dyn);
/// The cells a patch changes when pasted at `at` (top-left), with their new costs (cells outside
/// the grid are left out).
std::vector<CellChange> patchChanges(const OccupancyGrid& grid, const MapPatch& patch, Cell at);
/// A cell whose terrain a patch turns to water or back to land.
struct TerrainChange {
  Cell cell;
  bool water = false;
};
/// The terrain changes placing `patch` at `at` makes on `grid` (cells outside it are ignored).
std::vector<TerrainChange> patchTerrainChanges(const OccupancyGrid& grid, const MapPatch& patch, Cell at);

// --- ROS map_server (PGM image + YAML metadata) --------------------------------------------------

struct RosMapMetadata {
  std::string image;
  double resolution = 0.05;
  double origin_x = 0.0;
  double origin_y = 0.0;
  double origin_yaw = 0.0;
  double occupied_thresh = 0.65;
  double free_thresh = 0.196;
  bool negate = false;
  std::string mode = "trinary";  ///< trinary, scale or raw
};

/// Reads the YAML and the image it names (relative to the YAML's folder). Occupancy probability
/// p = (255 - v) / 255 (v / 255 when negated): p > occupied_thresh is lethal, p < free_thresh free,
/// else unknown (trinary), graded 1..252 (scale), or the value itself (raw).
OccupancyGrid loadRosMap(const std::filesystem::path& yaml_file);
RosMapMetadata readRosYaml(std::istream& in, const std::string& name = "<stream>");
/// Writes the YAML and `<stem>.pgm` beside it, trinary as map_saver does: lethal and inscribed 0,
/// unknown 205, free 254. Graded costs (1..252) are written as free.
void saveRosMap(const std::filesystem::path& yaml_file, const OccupancyGrid& grid);

}  // namespace agv::planner
