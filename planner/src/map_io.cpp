#include "agv/planner/map_io.hpp"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <fstream>
#include <istream>
#include <ostream>
#include <sstream>

namespace agv::planner {

MapFormatError::MapFormatError(std::string file, int line, const std::string& message)
    : std::runtime_error(file + (line > 0 ? ":" + std::to_string(line) : std::string()) + ": " +
                         message),
      file_(std::move(file)),
      line_(line) {}

namespace {

/// Reads lines, strips a trailing CR, counts line numbers.
class LineReader {
 public:
  LineReader(std::istream& in, std::string name) : in_(in), name_(std::move(name)) {}
  bool next(std::string& line) {
    if (!std::getline(in_, line)) return false;
    ++line_;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    return true;
  }
  /// The next line that is not blank.
  bool nextNonBlank(std::string& line) {
    while (next(line)) {
      if (line.find_first_not_of(" \t") != std::string::npos) return true;
    }
    return false;
  }
  [[noreturn]] void fail(const std::string& message) const {
    throw MapFormatError(name_, line_, message);
  }
  [[noreturn]] void failEof(const std::string& expected) const {
    throw MapFormatError(name_, line_ + 1, "unexpected end of file, expected " + expected);
  }
  int line() const { return line_; }
  const std::string& name() const { return name_; }

 private:
  std::istream& in_;
  std::string name_;
  int line_ = 0;
};

std::vector<std::string> splitWords(const std::string& line) {
  std::vector<std::string> words;
  std::istringstream ss(line);
  std::string w;
  while (ss >> w) words.push_back(w);
  return words;
}

bool parseInt(const std::string& s, int& out) {
  const char* end = s.data() + s.size();
  auto [p, ec] = std::from_chars(s.data(), end, out);
  return ec == std::errc() && p == end;
}

bool parseDouble(const std::string& s, double& out) {
  if (s.empty()) return false;
  char* end = nullptr;
  errno = 0;
  out = std::strtod(s.c_str(), &end);
  return end == s.c_str() + s.size() && errno == 0 && std::isfinite(out);
}

/// Expects `keyword N` with N a positive integer at most `max`.
int expectDimension(LineReader& r, const std::string& keyword, int max) {
  std::string line;
  if (!r.nextNonBlank(line)) r.failEof("'" + keyword + " N'");
  const auto w = splitWords(line);
  int v = 0;
  if (w.size() != 2 || w[0] != keyword || !parseInt(w[1], v) || v <= 0 || v > max) {
    r.fail("expected '" + keyword + " N' with N in 1.." + std::to_string(max) + ", got '" + line +
           "'");
  }
  return v;
}

constexpr int kMaxMapSide = 1 << 15;

std::ifstream openInput(const std::filesystem::path& file) {
  std::ifstream in(file, std::ios::binary);
  if (!in) throw MapFormatError(file.string(), 0, "cannot open file for reading");
  return in;
}

std::ofstream openOutput(const std::filesystem::path& file) {
  std::ofstream out(file, std::ios::binary | std::ios::trunc);
  if (!out) throw MapFormatError(file.string(), 0, "cannot open file for writing");
  return out;
}

void finishOutput(std::ofstream& out, const std::filesystem::path& file) {
  out.flush();
  if (!out) throw MapFormatError(file.string(), 0, "write failed");
}

bool movingAiPassable(char c, bool& known) {
  known = true;
  switch (c) {
    case '.': case 'G': case 'S': case 'W': return true;
    case '@': case 'O': case 'T': return false;
    default: known = false; return false;
  }
}

}  // namespace

// --- Moving AI map --------------------------------------------------------------------------------

OccupancyGrid readMovingAiMap(std::istream& in, const std::string& name, double resolution_m) {
  LineReader r(in, name);
  std::string line;
  if (!r.nextNonBlank(line)) r.failEof("'type octile'");
  {
    const auto w = splitWords(line);
    if (w.size() != 2 || w[0] != "type") r.fail("expected 'type octile', got '" + line + "'");
    if (w[1] != "octile") r.fail("unsupported map type '" + w[1] + "', expected 'octile'");
  }
  const int height = expectDimension(r, "height", kMaxMapSide);
  const int width = expectDimension(r, "width", kMaxMapSide);
  if (!r.nextNonBlank(line)) r.failEof("'map'");
  if (splitWords(line) != std::vector<std::string>{"map"}) {
    r.fail("expected 'map', got '" + line + "'");
  }
  OccupancyGrid grid(width, height, resolution_m);
  for (int y = 0; y < height; ++y) {
    if (!r.next(line)) {
      r.failEof("row " + std::to_string(y + 1) + " of " + std::to_string(height) + " (" +
                std::to_string(width) + " characters)");
    }
    if (static_cast<int>(line.size()) != width) {
      r.fail("map row " + std::to_string(y + 1) + " has " + std::to_string(line.size()) +
             " characters, expected " + std::to_string(width));
    }
    for (int x = 0; x < width; ++x) {
      bool known = false;
      const bool open = movingAiPassable(line[static_cast<std::size_t>(x)], known);
      if (!known) {
        r.fail("unknown terrain character '" + std::string(1, line[static_cast<std::size_t>(x)]) +
               "' at column " + std::to_string(x + 1) + " (expected one of . G S W @ O T)");
      }
      grid.setCost({x, y}, open ? kFreeCost : kLethalCost);
      if (line[static_cast<std::size_t>(x)] == 'W') grid.setWater({x, y}, true);
    }
  }
  while (r.next(line)) {
    if (line.find_first_not_of(" \t") != std::string::npos) {
      r.fail("unexpected content after the " + std::to_string(height) + " map rows");
    }
  }
  return grid;
}

OccupancyGrid loadMovingAiMap(const std::filesystem::path& file, double resolution_m) {
  auto in = openInput(file);
  return readMovingAiMap(in, file.string(), resolution_m);
}

void writeMovingAiMap(std::ostream& out, const OccupancyGrid& grid) {
  out << "type octile\nheight " << grid.height() << "\nwidth " << grid.width() << "\nmap\n";
  std::string row(static_cast<std::size_t>(grid.width()), '.');
  for (int y = 0; y < grid.height(); ++y) {
    for (int x = 0; x < grid.width(); ++x) {
      const std::uint8_t c = grid.cost({x, y});
      const bool blocked = c == kInscribedCost || c == kLethalCost;
      row[static_cast<std::size_t>(x)] = blocked ? '@' : grid.water({x, y}) ? 'W' : '.';
    }
    out << row << '\n';
  }
}

void saveMovingAiMap(const std::filesystem::path& file, const OccupancyGrid& grid) {
  auto out = openOutput(file);
  writeMovingAiMap(out, grid);
  finishOutput(out, file);
}

// --- Moving AI scenario ---------------------------------------------------------------------------

std::vector<ScenarioQuery> readScenario(std::istream& in, const std::string& name) {
  LineReader r(in, name);
  std::string line;
  if (!r.nextNonBlank(line)) r.failEof("'version 1'");
  {
    const auto w = splitWords(line);
    double version = 0;
    if (w.size() != 2 || w[0] != "version" || !parseDouble(w[1], version)) {
      r.fail("expected 'version 1', got '" + line + "'");
    }
    if (version != 1.0) r.fail("unsupported scenario version '" + w[1] + "', expected 1");
  }
  std::vector<ScenarioQuery> queries;
  while (r.next(line)) {
    if (line.find_first_not_of(" \t") == std::string::npos) continue;
    const auto w = splitWords(line);
    if (w.size() != 9) {
      r.fail("expected 9 fields (bucket map width height startX startY goalX goalY optimal), got " +
             std::to_string(w.size()));
    }
    ScenarioQuery q;
    q.map = w[1];
    q.line = r.line();
    if (!parseInt(w[0], q.bucket)) r.fail("bucket '" + w[0] + "' is not an integer");
    if (!parseInt(w[2], q.map_width) || !parseInt(w[3], q.map_height) || q.map_width <= 0 ||
        q.map_height <= 0) {
      r.fail("map width and height must be positive integers");
    }
    if (!parseInt(w[4], q.start.x) || !parseInt(w[5], q.start.y) || !parseInt(w[6], q.goal.x) ||
        !parseInt(w[7], q.goal.y)) {
      r.fail("start and goal coordinates must be integers");
    }
    if (!parseDouble(w[8], q.optimal_length) || q.optimal_length < 0) {
      r.fail("optimal length '" + w[8] + "' is not a non-negative number");
    }
    q.optimal_half_unit = halfUnitOfLastDigit(w[8]);
    queries.push_back(std::move(q));
  }
  return queries;
}

double halfUnitOfLastDigit(const std::string& text) {
  double value = 0.0;
  if (!parseDouble(text, value)) return 0.0;
  const auto e = text.find_first_of("eE");
  const std::string mantissa = text.substr(0, e);
  int exponent = 0;
  if (e != std::string::npos && !parseInt(text.substr(e + 1), exponent)) return 0.0;
  const auto dot = mantissa.find('.');
  const int decimals = dot == std::string::npos ? 0 : static_cast<int>(mantissa.size() - dot - 1);
  return 0.5 * std::pow(10.0, exponent - decimals);
}

std::vector<ScenarioQuery> loadScenario(const std::filesystem::path& file) {
  auto in = openInput(file);
  return readScenario(in, file.string());
}

void writeScenario(std::ostream& out, const std::vector<ScenarioQuery>& queries) {
  out << "version 1\n";
  char buf[64];
  for (const ScenarioQuery& q : queries) {
    std::snprintf(buf, sizeof buf, "%.8f", q.optimal_length);
    out << q.bucket << '\t' << q.map << '\t' << q.map_width << '\t' << q.map_height << '\t'
        << q.start.x << '\t' << q.start.y << '\t' << q.goal.x << '\t' << q.goal.y << '\t' << buf
        << '\n';
  }
}

// --- GPPC dynamic scenario ------------------------------------------------------------------------

std::vector<MapPatch> readPatches(std::istream& in, const std::string& name) {
  LineReader r(in, name);
  std::string line;
  if (!r.nextNonBlank(line)) r.failEof("'type patch'");
  if (splitWords(line) != std::vector<std::string>{"type", "patch"}) {
    r.fail("expected 'type patch', got '" + line + "'");
  }
  const int count = expectDimension(r, "patches", 1 << 20);
  std::vector<MapPatch> patches;
  patches.reserve(static_cast<std::size_t>(count));
  for (int i = 0; i < count; ++i) {
    if (!r.nextNonBlank(line)) r.failEof("'patch " + std::to_string(i) + "'");
    const auto w = splitWords(line);
    int id = -1;
    if (w.size() != 2 || w[0] != "patch" || !parseInt(w[1], id) || id != i) {
      r.fail("expected 'patch " + std::to_string(i) + "', got '" + line + "'");
    }
    MapPatch p;
    p.height = expectDimension(r, "height", kMaxMapSide);
    p.width = expectDimension(r, "width", kMaxMapSide);
    if (!r.nextNonBlank(line)) r.failEof("'map'");
    if (splitWords(line) != std::vector<std::string>{"map"}) {
      r.fail("expected 'map', got '" + line + "'");
    }
    p.costs.reserve(static_cast<std::size_t>(p.width) * static_cast<std::size_t>(p.height));
    for (int y = 0; y < p.height; ++y) {
      if (!r.next(line)) r.failEof("row " + std::to_string(y + 1) + " of patch " + std::to_string(i));
      if (static_cast<int>(line.size()) != p.width) {
        r.fail("patch " + std::to_string(i) + " row " + std::to_string(y + 1) + " has " +
               std::to_string(line.size()) + " characters, expected " + std::to_string(p.width));
      }
      for (char c : line) {
        bool known = false;
        const bool open = movingAiPassable(c, known);
        if (!known) r.fail("unknown terrain character '" + std::string(1, c) + "' in patch");
        p.costs.push_back(open ? kFreeCost : kLethalCost);
        if (c == 'W') {
          if (p.water.empty()) p.water.reserve(p.costs.capacity());
          p.water.resize(p.costs.size(), 0);
          p.water.back() = 1;
        }
      }
    }
    if (!p.water.empty()) p.water.resize(p.costs.size(), 0);
    patches.push_back(std::move(p));
  }
  return patches;
}

namespace {

/// A query's cost as the file prints it: a non-negative number, or no path (negative, `inf`).
bool parseQueryCost(const std::string& text, double& cost) {
  if (text == "inf" || text == "infinity" || text == "-1") {
    cost = std::numeric_limits<double>::infinity();
    return true;
  }
  if (!parseDouble(text, cost)) return false;
  if (cost < 0) cost = std::numeric_limits<double>::infinity();
  return true;
}

}  // namespace

DynamicScenario readDynamicScenario(std::istream& in, const std::string& name) {
  LineReader r(in, name);
  std::string line;
  if (!r.nextNonBlank(line)) r.failEof("'version 2'");
  if (splitWords(line) != std::vector<std::string>{"version", "2"}) {
    r.fail("expected 'version 2' (a GPPC dynamic scenario), got '" + line + "'");
  }
  DynamicScenario dyn;
  dyn.height = expectDimension(r, "height", kMaxMapSide);
  dyn.width = expectDimension(r, "width", kMaxMapSide);
  std::size_t octile = 0;
  {
    if (!r.nextNonBlank(line)) r.failEof("'cost K NAME...'");
    const auto w = splitWords(line);
    int k = 0;
    if (w.size() < 2 || w[0] != "cost" || !parseInt(w[1], k) || k < 1 ||
        w.size() != static_cast<std::size_t>(k) + 2) {
      r.fail("expected 'cost K NAME...' with K >= 1 names (e.g. 'cost 1 octile'), got '" + line + "'");
    }
    dyn.cost_names.assign(w.begin() + 2, w.end());
    const auto n = std::count(dyn.cost_names.begin(), dyn.cost_names.end(), "octile");
    if (n != 1) {
      r.fail(n == 0 ? "no 'octile' cost among the cost names" : "the 'octile' cost is named twice");
    }
    octile = static_cast<std::size_t>(
        std::find(dyn.cost_names.begin(), dyn.cost_names.end(), "octile") - dyn.cost_names.begin());
  }
  if (!r.nextNonBlank(line)) r.failEof("'patch FILE'");
  {
    const auto w = splitWords(line);
    if (w.size() != 2 || w[0] != "patch") r.fail("expected 'patch FILE', got '" + line + "'");
    dyn.patch_file = w[1];
  }
  if (!r.nextNonBlank(line)) r.failEof("'commands'");
  if (splitWords(line) != std::vector<std::string>{"commands"}) {
    r.fail("expected 'commands', got '" + line + "'");
  }
  const std::size_t costs = dyn.cost_names.size();
  auto inside = [&](Cell c) { return c.x >= 0 && c.y >= 0 && c.x < dyn.width && c.y < dyn.height; };
  while (r.next(line)) {
    if (line.find_first_not_of(" \t") == std::string::npos) continue;
    const auto w = splitWords(line);
    DynamicEvent e;
    e.line = r.line();
    if (w[0] == "P") {
      e.kind = DynamicEvent::Kind::Patch;
      if (w.size() != 5 || !parseInt(w[1], e.bucket) || !parseInt(w[2], e.patch_id) ||
          !parseInt(w[3], e.at.x) || !parseInt(w[4], e.at.y) || e.patch_id < 0) {
        r.fail("expected 'P BUCKET ID X Y' with integers, got '" + line + "'");
      }
      if (!inside(e.at)) {
        r.fail("patch position (" + w[3] + ", " + w[4] + ") is outside the " +
               std::to_string(dyn.width) + " x " + std::to_string(dyn.height) + " map");
      }
    } else if (w[0] == "Q") {
      e.kind = DynamicEvent::Kind::Query;
      if (w.size() != 6 + costs || !parseInt(w[1], e.bucket) || !parseInt(w[2], e.start.x) ||
          !parseInt(w[3], e.start.y) || !parseInt(w[4], e.goal.x) || !parseInt(w[5], e.goal.y)) {
        r.fail("expected 'Q BUCKET SX SY GX GY' and " + std::to_string(costs) +
               " cost(s) with integer coordinates, got '" + line + "'");
      }
      for (std::size_t i = 0; i < costs; ++i) {
        double v = 0;
        if (!parseQueryCost(w[6 + i], v)) {
          r.fail("cost '" + w[6 + i] + "' (" + dyn.cost_names[i] + ") is not a number");
        }
        if (i == octile) e.optimal_length = v;
      }
      e.optimal_half_unit = halfUnitOfLastDigit(w[6 + octile]);
      for (Cell c : {e.start, e.goal}) {
        if (!inside(c)) {
          r.fail("query cell (" + std::to_string(c.x) + ", " + std::to_string(c.y) +
                 ") is outside the " + std::to_string(dyn.width) + " x " +
                 std::to_string(dyn.height) + " map");
        }
      }
    } else {
      r.fail("expected a 'P' (patch) or 'Q' (query) command, got '" + w[0] + "'");
    }
    dyn.events.push_back(e);
  }
  return dyn;
}

DynamicScenario loadDynamicScenario(const std::filesystem::path& file) {
  auto in = openInput(file);
  DynamicScenario dyn = readDynamicScenario(in, file.string());
  const std::filesystem::path patch_path = std::filesystem::path(dyn.patch_file).is_absolute()
                                               ? std::filesystem::path(dyn.patch_file)
                                               : file.parent_path() / dyn.patch_file;
  auto pin = openInput(patch_path);
  dyn.patches = readPatches(pin, patch_path.string());
  for (const DynamicEvent& e : dyn.events) {
    if (e.kind != DynamicEvent::Kind::Patch) continue;
    if (e.patch_id >= static_cast<int>(dyn.patches.size())) {
      throw MapFormatError(file.string(), e.line,
                           "patch id " + std::to_string(e.patch_id) + " not in " +
                               patch_path.string() + " (" + std::to_string(dyn.patches.size()) +
                               " patches)");
    }
    const MapPatch& p = dyn.patches[static_cast<std::size_t>(e.patch_id)];
    if (e.at.x + p.width > dyn.width || e.at.y + p.height > dyn.height) {
      throw MapFormatError(file.string(), e.line,
                           "patch " + std::to_string(e.patch_id) + " (" + std::to_string(p.width) +
                               " x " + std::to_string(p.height) + ") at (" + std::to_string(e.at.x) +
                               ", " + std::to_string(e.at.y) + ") reaches outside the " +
                               std::to_string(dyn.width) + " x " + std::to_string(dyn.height) + " map");
    }
  }
  return dyn;
}

OccupancyGrid initialDynamicGrid(const DynamicScenario& dyn, double resolution_m) {
  return OccupancyGrid(dyn.width, dyn.height, resolution_m, {}, kFreeCost);
}

void writeDynamicScenario(std::ostream& scen, std::ostream& patches, const DynamicScenario& dyn) {
  scen << "version 2\nheight " << dyn.height << "\nwidth " << dyn.width << "\ncost 1 octile\npatch "
       << dyn.patch_file << "\ncommands\n";
  char buf[64];
  for (const DynamicEvent& e : dyn.events) {
    if (e.kind == DynamicEvent::Kind::Patch) {
      scen << "P " << e.bucket << ' ' << e.patch_id << ' ' << e.at.x << ' ' << e.at.y << '\n';
    } else {
      if (e.expectsPath()) {
        std::snprintf(buf, sizeof buf, "%.8f", e.optimal_length);
      } else {
        std::snprintf(buf, sizeof buf, "-1");
      }
      scen << "Q " << e.bucket << ' ' << e.start.x << ' ' << e.start.y << ' ' << e.goal.x << ' '
           << e.goal.y << ' ' << buf << '\n';
    }
  }
  patches << "type patch\npatches " << dyn.patches.size() << '\n';
  for (std::size_t i = 0; i < dyn.patches.size(); ++i) {
    const MapPatch& p = dyn.patches[i];
    patches << "patch " << i << "\nheight " << p.height << "\nwidth " << p.width << "\nmap\n";
    for (int y = 0; y < p.height; ++y) {
      for (int x = 0; x < p.width; ++x) {
        const std::uint8_t c = p.costs[static_cast<std::size_t>(y * p.width + x)];
        patches << (c == kLethalCost ? '@' : p.isWater(x, y) ? 'W' : '.');
      }
      patches << '\n';
    }
  }
}

std::vector<CellChange> patchChanges(const OccupancyGrid& grid, const MapPatch& patch, Cell at) {
  std::vector<CellChange> changes;
  for (int y = 0; y < patch.height; ++y) {
    for (int x = 0; x < patch.width; ++x) {
      const Cell c{at.x + x, at.y + y};
      if (!grid.inBounds(c)) continue;
      const std::uint8_t cost = patch.costs[static_cast<std::size_t>(y * patch.width + x)];
      if (grid.cost(c) != cost) changes.push_back({c, cost});
    }
  }
  return changes;
}

std::vector<TerrainChange> patchTerrainChanges(const OccupancyGrid& grid, const MapPatch& patch, Cell at) {
  std::vector<TerrainChange> changes;
  if (patch.water.empty() && !grid.hasWater()) return changes;  // land on land
  for (int y = 0; y < patch.height; ++y) {
    for (int x = 0; x < patch.width; ++x) {
      const Cell c{at.x + x, at.y + y};
      if (!grid.inBounds(c)) continue;
      const bool water = patch.isWater(x, y);
      if (grid.water(c) != water) changes.push_back({c, water});
    }
  }
  return changes;
}

// --- ROS map_server -------------------------------------------------------------------------------

RosMapMetadata readRosYaml(std::istream& in, const std::string& name) {
  LineReader r(in, name);
  RosMapMetadata meta;
  bool have_image = false, have_resolution = false, have_origin = false;
  std::string line;
  while (r.next(line)) {
    const auto hash = line.find('#');
    if (hash != std::string::npos) line.erase(hash);
    if (line.find_first_not_of(" \t") == std::string::npos) continue;
    const auto colon = line.find(':');
    if (colon == std::string::npos) r.fail("expected 'key: value', got '" + line + "'");
    auto trim = [](std::string s) {
      const auto b = s.find_first_not_of(" \t");
      const auto e = s.find_last_not_of(" \t");
      return b == std::string::npos ? std::string() : s.substr(b, e - b + 1);
    };
    const std::string key = trim(line.substr(0, colon));
    std::string value = trim(line.substr(colon + 1));
    if (value.size() >= 2 && (value.front() == '"' || value.front() == '\'') &&
        value.back() == value.front()) {
      value = value.substr(1, value.size() - 2);
    }
    auto number = [&](double& out) {
      if (!parseDouble(value, out)) r.fail("'" + key + "' must be a number, got '" + value + "'");
    };
    if (key == "image") {
      meta.image = value;
      have_image = !value.empty();
    } else if (key == "resolution") {
      number(meta.resolution);
      if (meta.resolution <= 0) r.fail("'resolution' must be positive");
      have_resolution = true;
    } else if (key == "origin") {
      if (value.size() < 2 || value.front() != '[' || value.back() != ']') {
        r.fail("'origin' must be a list [x, y, yaw]");
      }
      std::string inner = value.substr(1, value.size() - 2);
      std::replace(inner.begin(), inner.end(), ',', ' ');
      const auto w = splitWords(inner);
      if (w.size() != 3 || !parseDouble(w[0], meta.origin_x) || !parseDouble(w[1], meta.origin_y) ||
          !parseDouble(w[2], meta.origin_yaw)) {
        r.fail("'origin' must be a list of three numbers [x, y, yaw]");
      }
      have_origin = true;
    } else if (key == "occupied_thresh") {
      number(meta.occupied_thresh);
    } else if (key == "free_thresh") {
      number(meta.free_thresh);
    } else if (key == "negate") {
      if (value == "0" || value == "false") {
        meta.negate = false;
      } else if (value == "1" || value == "true") {
        meta.negate = true;
      } else {
        r.fail("'negate' must be 0 or 1, got '" + value + "'");
      }
    } else if (key == "mode") {
      if (value != "trinary" && value != "scale" && value != "raw") {
        r.fail("'mode' must be trinary, scale or raw, got '" + value + "'");
      }
      meta.mode = value;
    }  // other keys (e.g. unknown future ones) are ignored, as map_server does
  }
  if (!have_image) throw MapFormatError(name, 0, "missing required key 'image'");
  if (!have_resolution) throw MapFormatError(name, 0, "missing required key 'resolution'");
  if (!have_origin) throw MapFormatError(name, 0, "missing required key 'origin'");
  if (!(meta.free_thresh >= 0 && meta.free_thresh < meta.occupied_thresh &&
        meta.occupied_thresh <= 1)) {
    throw MapFormatError(name, 0, "thresholds must satisfy 0 <= free_thresh < occupied_thresh <= 1");
  }
  return meta;
}

namespace {

struct PgmImage {
  int width = 0;
  int height = 0;
  int maxval = 255;
  std::vector<int> pixels;
};

PgmImage readPgm(const std::filesystem::path& file) {
  auto in = openInput(file);
  const std::string name = file.string();
  std::ostringstream buffer;
  buffer << in.rdbuf();
  const std::string data = buffer.str();
  std::size_t pos = 0;
  int line = 1;
  auto skipSpaceAndComments = [&] {
    while (pos < data.size()) {
      if (data[pos] == '#') {
        while (pos < data.size() && data[pos] != '\n') ++pos;
      } else if (std::isspace(static_cast<unsigned char>(data[pos])) != 0) {
        if (data[pos] == '\n') ++line;
        ++pos;
      } else {
        break;
      }
    }
  };
  auto token = [&](const char* what) {
    skipSpaceAndComments();
    const std::size_t b = pos;
    while (pos < data.size() && std::isspace(static_cast<unsigned char>(data[pos])) == 0) ++pos;
    if (b == pos) throw MapFormatError(name, line, std::string("unexpected end of file, expected ") + what);
    return data.substr(b, pos - b);
  };
  const std::string magic = token("PGM magic P5 or P2");
  if (magic != "P5" && magic != "P2") {
    throw MapFormatError(name, line, "not a PGM image: magic '" + magic + "', expected P5 or P2");
  }
  PgmImage img;
  auto positive = [&](const char* what, int max) {
    int v = 0;
    const std::string t = token(what);
    if (!parseInt(t, v) || v <= 0 || v > max) {
      throw MapFormatError(name, line, std::string(what) + " must be 1.." + std::to_string(max) +
                                           ", got '" + t + "'");
    }
    return v;
  };
  img.width = positive("width", kMaxMapSide);
  img.height = positive("height", kMaxMapSide);
  img.maxval = positive("maxval", 65535);
  const std::size_t count = static_cast<std::size_t>(img.width) * static_cast<std::size_t>(img.height);
  img.pixels.resize(count);
  if (magic == "P5") {
    ++pos;  // exactly one whitespace byte before the raster
    const std::size_t bytes = img.maxval > 255 ? 2 : 1;
    if (data.size() < pos + count * bytes) {
      throw MapFormatError(name, line, "raster truncated: expected " + std::to_string(count * bytes) +
                                           " bytes, found " + std::to_string(data.size() - std::min(pos, data.size())));
    }
    for (std::size_t i = 0; i < count; ++i) {
      const auto b0 = static_cast<unsigned char>(data[pos + i * bytes]);
      img.pixels[i] = bytes == 1 ? b0 : (b0 << 8) | static_cast<unsigned char>(data[pos + i * bytes + 1]);
    }
  } else {
    for (std::size_t i = 0; i < count; ++i) {
      int v = 0;
      const std::string t = token("pixel value");
      if (!parseInt(t, v) || v < 0 || v > img.maxval) {
        throw MapFormatError(name, line, "pixel value '" + t + "' outside 0..maxval");
      }
      img.pixels[i] = v;
    }
  }
  return img;
}

}  // namespace

OccupancyGrid loadRosMap(const std::filesystem::path& yaml_file) {
  auto in = openInput(yaml_file);
  const RosMapMetadata meta = readRosYaml(in, yaml_file.string());
  std::filesystem::path image = meta.image;
  if (image.is_relative()) image = yaml_file.parent_path() / image;
  const std::string ext = image.extension().string();
  if (ext != ".pgm" && ext != ".PGM") {
    throw MapFormatError(yaml_file.string(), 0,
                         "image '" + meta.image + "': only PGM images are supported");
  }
  const PgmImage img = readPgm(image);
  OccupancyGrid grid(img.width, img.height, meta.resolution, {meta.origin_x, meta.origin_y});
  const double maxval = img.maxval;
  for (int y = 0; y < img.height; ++y) {
    for (int x = 0; x < img.width; ++x) {
      const int v = img.pixels[static_cast<std::size_t>(y * img.width + x)];
      std::uint8_t cost = kUnknownCost;
      if (meta.mode == "raw") {
        cost = static_cast<std::uint8_t>(std::min(v, 255));
      } else {
        const double p = meta.negate ? v / maxval : (maxval - v) / maxval;
        if (p > meta.occupied_thresh) {
          cost = kLethalCost;
        } else if (p < meta.free_thresh) {
          cost = kFreeCost;
        } else if (meta.mode == "scale") {
          const double t = (p - meta.free_thresh) / (meta.occupied_thresh - meta.free_thresh);
          cost = static_cast<std::uint8_t>(1 + std::lround(t * (kMaxGradedCost - 1)));
        }
      }
      grid.setCost({x, y}, cost);
    }
  }
  return grid;
}

void saveRosMap(const std::filesystem::path& yaml_file, const OccupancyGrid& grid) {
  std::filesystem::path pgm = yaml_file;
  pgm.replace_extension(".pgm");
  {
    auto out = openOutput(pgm);
    out << "P5\n# agvd map\n" << grid.width() << ' ' << grid.height() << "\n255\n";
    std::string raster(grid.size(), '\0');
    for (std::size_t i = 0; i < grid.size(); ++i) {
      const std::uint8_t c = grid.costs()[i];
      const int v = (c == kLethalCost || c == kInscribedCost) ? 0 : c == kUnknownCost ? 205 : 254;
      raster[i] = static_cast<char>(v);
    }
    out.write(raster.data(), static_cast<std::streamsize>(raster.size()));
    finishOutput(out, pgm);
  }
  auto out = openOutput(yaml_file);
  char buf[256];
  std::snprintf(buf, sizeof buf,
                "image: %s\nmode: trinary\nresolution: %.6g\norigin: [%.6g, %.6g, 0.0]\n"
                "negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n",
                pgm.filename().string().c_str(), grid.resolution(), grid.origin().x,
                grid.origin().y);
  out << buf;
  finishOutput(out, yaml_file);
}

}  // namespace agv::planner
