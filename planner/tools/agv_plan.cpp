// agv-plan: the planner tool. Benchmarks A*, D* and D* Lite on Moving AI maps and scenarios,
// runs GPPC dynamic scenarios and navigation in unknown terrain, converts and renders maps, and
// generates maps and scenarios of agvd's own. Each subcommand's last line on stdout is one JSON
// object, the summary; progress goes to stderr.

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <iostream>
#include <map>
#include <optional>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "agv/planner/inflation.hpp"
#include "agv/planner/map_generator.hpp"
#include "agv/planner/map_io.hpp"
#include "agv/planner/planner.hpp"
#include "agv/planner/scenario_runner.hpp"
#include "json_writer.hpp"
#include "render.hpp"

namespace {

using namespace agv::planner;
using agv::tools::JsonObject;

constexpr const char* kUsage = R"(agv-plan: grid path planning tool of agvd (A*, D*, D* Lite)

Usage:
  agv-plan bench    --map M.map --scen M.map.scen --algo astar|dstar|dstarlite [--limit N]
  agv-plan dynamic  --map BASE.map --scen DYN.scen --algo astar|dstar|dstarlite [--limit N]
  agv-plan navigate --map M.map --scen M.map.scen --algo dstarlite,dstar,astar
                    --sense-radius R [--limit N]
  agv-plan convert  --in FILE --out FILE [--resolution M]
  agv-plan show     --map FILE --out FILE.png|FILE.svg [--start X,Y --goal X,Y] [--algo A]
                    [--inflate] [--scale PX] [--weight W]
  agv-plan generate --out M.map [--kind warehouse|random] [--width W] [--height H] [--seed N]
                    [--density D] [--scen M.map.scen --queries N]
                    [--dynamic DYN.scen --goals G --steps K]

Subcommands:
  bench     solve every query of a Moving AI scenario, compare with the optimal length at
            the precision the file prints it (half a unit of its last digit, plus --tolerance
            relative); report the largest difference; exit status 1 on any mismatch
  dynamic   run a GPPC dynamic scenario (version 2, patch file); the planner keeps its state
            across patches, as D* is meant to
  navigate  navigation in unknown terrain: the vehicle knows no obstacles at first, senses the
            true map within R cells, moves one cell, re-plans when it learned something; every
            listed algorithm runs the same queries; exit status 1 if travelled costs differ
  convert   between map formats, chosen by extension: .map (Moving AI), .yaml (ROS map_server
            YAML + PGM)
  show      render a map (optionally inflated) and a planned path, the seed paper's Fig. 7 look
  generate  make a map of agvd's own, with a scenario and a dynamic scenario if asked

Options:
  --limit N          use N queries spread evenly over the scenario (default: all)
  --tolerance T      relative slack beyond the printed precision (default 1e-7)
  --weight W         cost weight of graded cells (default 0 for benchmarks: plain octile; 1 for show)
  --unknown-blocked  treat unknown cells as blocked (default: free-space assumption)
  --resolution M     metres per cell for Moving AI maps (default 0.30)
  --quiet            no progress on stderr
  -h, --help         this text

The last line on stdout is a JSON summary. Exit status: 0 ok, 1 check failed, 2 bad usage or input.
)";

struct UsageError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

/// `--key value` and `--flag` arguments.
class Args {
 public:
  Args(int argc, char** argv, int first, const std::set<std::string>& flags) {
    for (int i = first; i < argc; ++i) {
      std::string a = argv[i];
      if (a == "-h" || a == "--help") {
        help = true;
        continue;
      }
      if (a.rfind("--", 0) != 0) throw UsageError("unexpected argument '" + a + "'");
      a = a.substr(2);
      if (const auto eq = a.find('='); eq != std::string::npos) {
        values_[a.substr(0, eq)] = a.substr(eq + 1);
      } else if (flags.count(a) != 0) {
        values_[a] = "1";
      } else {
        if (i + 1 >= argc) throw UsageError("option --" + a + " needs a value");
        values_[a] = argv[++i];
      }
    }
  }
  bool help = false;

  void allow(const std::set<std::string>& known) const {
    for (const auto& [k, v] : values_) {
      if (known.count(k) == 0) throw UsageError("unknown option --" + k);
    }
  }
  bool has(const std::string& k) const { return values_.count(k) != 0; }
  std::string str(const std::string& k) const {
    const auto it = values_.find(k);
    if (it == values_.end()) throw UsageError("missing required option --" + k);
    return it->second;
  }
  std::string str(const std::string& k, const std::string& fallback) const {
    return has(k) ? str(k) : fallback;
  }
  double number(const std::string& k, double fallback) const {
    if (!has(k)) return fallback;
    const std::string v = str(k);
    char* end = nullptr;
    const double d = std::strtod(v.c_str(), &end);
    if (v.empty() || *end != '\0' || !std::isfinite(d)) {
      throw UsageError("--" + k + " must be a number, got '" + v + "'");
    }
    return d;
  }
  long integer(const std::string& k, long fallback, long min, long max) const {
    if (!has(k)) return fallback;
    const std::string v = str(k);
    char* end = nullptr;
    const long n = std::strtol(v.c_str(), &end, 10);
    if (v.empty() || *end != '\0' || n < min || n > max) {
      throw UsageError("--" + k + " must be an integer in " + std::to_string(min) + ".." +
                       std::to_string(max) + ", got '" + v + "'");
    }
    return n;
  }

 private:
  std::map<std::string, std::string> values_;
};

/// Throttled progress on stderr: at most one line a second.
class Progress {
 public:
  Progress(std::string what, bool quiet) : what_(std::move(what)), quiet_(quiet) {}
  ProgressFn fn() {
    if (quiet_) return {};
    return [this](std::size_t done, std::size_t total) {
      const auto now = std::chrono::steady_clock::now();
      if (done != total && now - last_ < std::chrono::seconds(1)) return;
      last_ = now;
      std::fprintf(stderr, "agv-plan %s: %zu/%zu queries (%.0f%%)\n", what_.c_str(), done, total,
                   total ? 100.0 * static_cast<double>(done) / static_cast<double>(total) : 100.0);
    };
  }

 private:
  std::string what_;
  bool quiet_;
  std::chrono::steady_clock::time_point last_ = std::chrono::steady_clock::now();
};

bool endsWith(const std::string& s, const std::string& suffix) {
  return s.size() >= suffix.size() && s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

OccupancyGrid loadMap(const std::string& file, double resolution_m) {
  if (endsWith(file, ".yaml") || endsWith(file, ".yml")) return loadRosMap(file);
  if (endsWith(file, ".map")) return loadMovingAiMap(file, resolution_m);
  throw UsageError("map '" + file + "': expected a .map (Moving AI) or .yaml (ROS) file");
}

Algorithm algorithmArg(const std::string& name) {
  Algorithm a{};
  if (!parseAlgorithm(name, a)) {
    throw UsageError("unknown algorithm '" + name + "' (expected astar, dstar or dstarlite)");
  }
  return a;
}

Cell cellArg(const Args& args, const std::string& key) {
  const std::string v = args.str(key);
  int x = 0, y = 0;
  char comma = 0;
  std::istringstream ss(v);
  if (!(ss >> x >> comma >> y) || comma != ',' || !ss.eof()) {
    throw UsageError("--" + key + " must be X,Y (column,row), got '" + v + "'");
  }
  return {x, y};
}

CostOptions costArgs(const Args& args, double default_weight) {
  CostOptions c;
  c.cost_weight = args.number("weight", default_weight);
  if (c.cost_weight < 0) throw UsageError("--weight must not be negative");
  c.unknown_is_free = !args.has("unknown-blocked");
  return c;
}

std::string mismatchesJson(const std::vector<Mismatch>& list) {
  std::string out = "[";
  for (const Mismatch& m : list) {
    if (out.size() > 1) out += ',';
    JsonObject o;
    o.add("line", m.line).add("startX", m.start.x).add("startY", m.start.y).add("goalX", m.goal.x)
        .add("goalY", m.goal.y).add("expected", m.expected).add("got", m.got)
        .add("status", toString(m.status));
    out += o.str();
  }
  return out + "]";
}

JsonObject benchJson(const std::string& command, const std::string& algo, const BenchSummary& s) {
  JsonObject o;
  o.add("command", command).add("algo", algo).add("queries", s.queries).add("solved", s.solved)
      .add("mismatches", s.mismatches).add("maxAbsError", s.max_abs_error).add("maxExcessRelative", s.max_excess_relative).add("medianUs", s.median_us)
      .add("p99Us", s.p99_us).add("expansionsPerSec", s.expansions_per_sec).add("expansions", s.expansions)
      .add("totalMs", s.total_ms).add("stateBytesPerCell", s.state_bytes_per_cell)
      .addRaw("firstMismatches", mismatchesJson(s.first_mismatches));
  return o;
}

const std::set<std::string> kCommon = {"quiet", "weight", "unknown-blocked", "resolution", "tolerance"};
std::set<std::string> with(std::set<std::string> extra) {
  extra.insert(kCommon.begin(), kCommon.end());
  return extra;
}

int cmdBench(const Args& args, bool dynamic) {
  args.allow(with({"map", "scen", "algo", "limit"}));
  const std::string map_file = args.str("map"), scen_file = args.str("scen");
  BenchOptions o;
  o.algorithm = algorithmArg(args.str("algo"));
  o.planner.cost = costArgs(args, 0.0);
  o.limit = static_cast<std::size_t>(args.integer("limit", 0, 0, 1L << 40));
  o.tolerance = args.number("tolerance", BenchOptions{}.tolerance);
  const OccupancyGrid grid = loadMap(map_file, args.number("resolution", 0.30));
  Progress progress(dynamic ? "dynamic" : "bench", args.has("quiet"));
  o.progress = progress.fn();
  BenchSummary s;
  if (dynamic) {
    s = runDynamic(grid, loadDynamicScenario(scen_file), o);
  } else {
    const auto queries = loadScenario(scen_file);
    checkScenarioFits(grid, queries, scen_file);
    s = runBench(grid, queries, o);
  }
  for (const Mismatch& m : s.first_mismatches) {
    std::fprintf(stderr, "agv-plan: mismatch at %s:%d: (%d,%d)->(%d,%d) expected %.5f, got %.5f (%s)\n",
                 scen_file.c_str(), m.line, m.start.x, m.start.y, m.goal.x, m.goal.y, m.expected,
                 m.got, std::string(toString(m.status)).c_str());
  }
  JsonObject o2 = benchJson(dynamic ? "dynamic" : "bench", args.str("algo"), s);
  o2.add("map", map_file).add("scen", scen_file);
  std::cout << o2.str() << std::endl;
  return s.mismatches == 0 ? 0 : 1;
}

int cmdNavigate(const Args& args) {
  args.allow(with({"map", "scen", "algo", "limit", "sense-radius"}));
  const std::string map_file = args.str("map"), scen_file = args.str("scen");
  NavigateOptions o;
  o.algorithms.clear();
  std::stringstream list(args.str("algo", "dstarlite,dstar,astar"));
  std::string name;
  while (std::getline(list, name, ',')) {
    if (!name.empty()) o.algorithms.push_back(algorithmArg(name));
  }
  if (o.algorithms.empty()) throw UsageError("--algo needs at least one algorithm");
  o.sense_radius = static_cast<int>(args.integer("sense-radius", 10, 1, 10000));
  o.limit = static_cast<std::size_t>(args.integer("limit", 0, 0, 1L << 40));
  o.cost = costArgs(args, 0.0);
  const OccupancyGrid grid = loadMap(map_file, args.number("resolution", 0.30));
  auto queries = loadScenario(scen_file);
  checkScenarioFits(grid, queries, scen_file);
  Progress progress("navigate", args.has("quiet"));
  o.progress = progress.fn();
  const NavigateReport report = runNavigate(grid, queries, o);
  JsonObject algos;
  bool all_reached = true;
  for (const NavigateSummary& s : report.algorithms) {
    JsonObject a;
    a.add("queries", s.queries).add("reached", s.reached).add("replans", s.replans)
        .add("totalPlanMs", s.total_plan_ms).add("medianReplanUs", s.median_replan_us)
        .add("p99ReplanUs", s.p99_replan_us).add("expansions", s.expansions)
        .add("travelledCells", s.travelled_cells);
    if (s.algorithm != "astar" && s.speedup_vs_astar > 0) a.add("speedupVsAstar", s.speedup_vs_astar);
    algos.add(s.algorithm, a);
    all_reached = all_reached && s.reached == s.queries;
  }
  JsonObject out;
  out.add("command", "navigate").add("map", map_file).add("scen", scen_file)
      .add("senseRadius", o.sense_radius).add("queries", report.queries)
      .add("travelMismatches", report.travel_mismatches)
      .add("travelledCostEqual", report.travel_mismatches == 0).add("algorithms", algos);
  std::cout << out.str() << std::endl;
  return report.travel_mismatches == 0 && all_reached ? 0 : 1;
}

int cmdConvert(const Args& args) {
  args.allow(with({"in", "out"}));
  const std::string in = args.str("in"), out = args.str("out");
  const OccupancyGrid grid = loadMap(in, args.number("resolution", 0.30));
  if (endsWith(out, ".map")) {
    saveMovingAiMap(out, grid);
  } else if (endsWith(out, ".yaml") || endsWith(out, ".yml")) {
    saveRosMap(out, grid);
  } else {
    throw UsageError("--out '" + out + "': expected a .map or .yaml file");
  }
  JsonObject o;
  o.add("command", "convert").add("in", in).add("out", out).add("width", grid.width())
      .add("height", grid.height()).add("resolution", grid.resolution());
  std::cout << o.str() << std::endl;
  return 0;
}

int cmdShow(const Args& args) {
  args.allow(with({"map", "out", "start", "goal", "algo", "inflate", "scale", "inscribed-radius",
                   "inflation-radius", "scaling"}));
  const std::string map_file = args.str("map"), out = args.str("out");
  OccupancyGrid grid = loadMap(map_file, args.number("resolution", 0.30));
  if (args.has("inflate")) {
    InflationOptions io;
    io.inscribed_radius_m = args.number("inscribed-radius", io.inscribed_radius_m);
    io.inflation_radius_m = args.number("inflation-radius", io.inflation_radius_m);
    io.cost_scaling_factor = args.number("scaling", io.cost_scaling_factor);
    grid = Inflator(io, grid.resolution()).inflate(grid);
  }
  agv::tools::RenderOptions ro;
  ro.pixels_per_cell = static_cast<int>(args.integer("scale", 4, 1, 64));
  JsonObject o;
  o.add("command", "show").add("map", map_file).add("out", out);
  if (args.has("start") || args.has("goal")) {
    PlannerOptions po;
    po.cost = costArgs(args, 1.0);
    auto planner = makePlanner(algorithmArg(args.str("algo", "dstarlite")), grid, po);
    planner->setGoal(cellArg(args, "goal"));
    planner->setStart(cellArg(args, "start"));
    const PlanResult r = planner->plan();
    o.add("status", toString(r.status)).add("pathCells", r.path.size()).add("cost", r.costCells())
        .add("lengthM", r.costCells() * grid.resolution()).add("expansions", r.expansions);
    ro.path = r.path;
  }
  agv::tools::renderMap(grid, ro, out);
  std::cout << o.str() << std::endl;
  return 0;
}

int cmdGenerate(const Args& args) {
  args.allow(with({"out", "kind", "width", "height", "seed", "density", "scen", "queries", "dynamic",
                   "goals", "steps"}));
  MapGeneratorOptions g;
  const std::string kind = args.str("kind", "warehouse");
  if (kind == "warehouse") {
    g.kind = MapKind::Warehouse;
  } else if (kind == "random") {
    g.kind = MapKind::Random;
  } else {
    throw UsageError("--kind must be warehouse or random, got '" + kind + "'");
  }
  g.width = static_cast<int>(args.integer("width", 256, 8, 1 << 14));
  g.height = static_cast<int>(args.integer("height", 256, 8, 1 << 14));
  g.seed = static_cast<std::uint32_t>(args.integer("seed", 1, 0, 0xFFFFFFFFL));
  g.density = args.number("density", 0.2);
  g.resolution_m = args.number("resolution", 0.30);
  const std::string out = args.str("out");
  const OccupancyGrid grid = generateMap(g);
  saveMovingAiMap(out, grid);
  JsonObject o;
  o.add("command", "generate").add("map", out).add("width", g.width).add("height", g.height);
  const std::string map_name = std::filesystem::path(out).filename().string();
  if (args.has("scen")) {
    const auto n = static_cast<std::size_t>(args.integer("queries", 200, 1, 1000000));
    const auto queries = generateQueries(grid, map_name, n, g.seed + 1);
    std::ofstream f(args.str("scen"), std::ios::trunc);
    if (!f) throw MapFormatError(args.str("scen"), 0, "cannot open file for writing");
    writeScenario(f, queries);
    o.add("scen", args.str("scen")).add("queries", queries.size());
  }
  if (args.has("dynamic")) {
    const std::filesystem::path dyn_path = args.str("dynamic");
    std::filesystem::path patch_path = dyn_path;
    patch_path.replace_extension(".patch");
    const auto goals = static_cast<std::size_t>(args.integer("goals", 20, 1, 100000));
    const auto steps = static_cast<std::size_t>(args.integer("steps", 10, 1, 100000));
    const DynamicScenario dyn =
        generateDynamicScenario(grid, patch_path.filename().string(), goals, steps, g.seed + 2);
    std::ofstream fs(dyn_path, std::ios::trunc), fp(patch_path, std::ios::trunc);
    if (!fs || !fp) throw MapFormatError(dyn_path.string(), 0, "cannot open file for writing");
    writeDynamicScenario(fs, fp, dyn);
    std::size_t queries = 0;
    for (const DynamicEvent& e : dyn.events) queries += e.kind == DynamicEvent::Kind::Query ? 1 : 0;
    o.add("dynamic", dyn_path.string()).add("patchFile", patch_path.string())
        .add("patches", dyn.patches.size()).add("dynamicQueries", queries);
  }
  std::cout << o.str() << std::endl;
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2 || std::string(argv[1]) == "-h" || std::string(argv[1]) == "--help") {
    std::cout << kUsage;
    return argc < 2 ? 2 : 0;
  }
  const std::string command = argv[1];
  try {
    const std::set<std::string> flags = {"quiet", "inflate", "unknown-blocked"};
    const Args args(argc, argv, 2, flags);
    if (args.help) {
      std::cout << kUsage;
      return 0;
    }
    if (command == "bench") return cmdBench(args, false);
    if (command == "dynamic") return cmdBench(args, true);
    if (command == "navigate") return cmdNavigate(args);
    if (command == "convert") return cmdConvert(args);
    if (command == "show") return cmdShow(args);
    if (command == "generate") return cmdGenerate(args);
    throw UsageError("unknown subcommand '" + command + "'");
  } catch (const UsageError& e) {
    std::fprintf(stderr, "agv-plan: error: %s\n(run 'agv-plan --help' for usage)\n", e.what());
  } catch (const std::exception& e) {
    std::fprintf(stderr, "agv-plan: error: %s\n", e.what());
  }
  JsonObject err;
  err.add("command", command).add("error", true);
  std::cout << err.str() << std::endl;
  return 2;
}
