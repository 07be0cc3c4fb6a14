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
#include <sstream>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>

#include "agv/cli/usage.hpp"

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

constexpr const char* kDescription =
    "agv-plan: grid path planning tool of agvd (A*, D*, D* Lite)";

constexpr const char* kFooter = R"(Synopsis:
  agv-plan bench    --map M.map --scen M.map.scen --algo astar|dstar|dstarlite [--limit N]
  agv-plan dynamic  --scen DYN.scen --algo astar|dstar|dstarlite [--map BASE.map] [--limit N]
  agv-plan navigate --map M.map --scen M.map.scen --algo dstarlite,dstar,astar
                    --sense-radius R [--limit N]
  agv-plan convert  --in FILE --out FILE [--resolution M]
  agv-plan show     --map FILE --out FILE.png|FILE.svg [--start X,Y --goal X,Y] [--algo A]
                    [--inflate] [--scale PX] [--weight W]
  agv-plan generate --out M.map [--kind warehouse|random] [--width W] [--height H] [--seed N]
                    [--density D] [--scen M.map.scen --queries N]
                    [--dynamic DYN.scen --goals G --steps K]

Common options (where they apply):
  --limit N          use N queries spread evenly over the scenario (default: all)
  --tolerance T      relative slack beyond the printed precision (default 1e-7)
  --weight W         cost weight of graded cells (default 0 for benchmarks: plain octile; 1 for show)
  --unknown-blocked  treat unknown cells as blocked (default: free-space assumption)
  --resolution M     metres per cell for Moving AI maps (default 0.30)
  --quiet            no progress on stderr
Options take their value as the next argument or after '=' (--limit=40).
'agv-plan SUBCOMMAND --help' lists the options of one subcommand.

The last line on stdout is a JSON summary. Exit status: 0 ok, 1 check failed, 2 bad usage or input.)";

constexpr int kUsageStatus = 2;

struct UsageError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

// Values are checked as agv-plan always has (strtod/strtol over the whole text, base 10), with its
// messages; a check then hands CLI11 the value in a canonical spelling, so CLI11's own conversion
// reads exactly the number the check accepted.

/// A finite number (optionally >= 0).
CLI::Validator numberCheck(bool non_negative = false) {
  return CLI::Validator(
      [non_negative](std::string& v) -> std::string {
        char* end = nullptr;
        const double d = std::strtod(v.c_str(), &end);
        if (v.empty() || *end != '\0' || !std::isfinite(d)) return "must be a number, got '" + v + "'";
        if (non_negative && d < 0) return "must not be negative";
        char buf[64];
        std::snprintf(buf, sizeof buf, "%a", d);  // exact
        v = buf;
        return {};
      },
      "");
}


bool parseCell(const std::string& v, Cell& cell) {
  int x = 0, y = 0;
  char comma = 0;
  std::istringstream ss(v);
  if (!(ss >> x >> comma >> y) || comma != ',' || !ss.eof()) return false;
  cell = {x, y};
  return true;
}

/// X,Y (column,row).
CLI::Validator cellCheck() {
  return CLI::Validator(
      [](std::string& v) -> std::string {
        Cell c{};
        return parseCell(v, c) ? std::string() : "must be X,Y (column,row), got '" + v + "'";
      },
      "");
}

/// The options every subcommand accepts (each uses some of them; the others are accepted and
/// ignored, as they always were, and not listed in the subcommand's help).
struct Common {
  double weight = 0.0;
  bool unknown_blocked = false;
  double resolution = 0.30;
  double tolerance = BenchOptions{}.tolerance;
  bool quiet = false;
  std::string ignored_value;
  bool ignored_flag = false;
};
enum Uses : unsigned { kWeight = 1, kUnknown = 2, kResolution = 4, kTolerance = 8, kQuiet = 16 };

void addCommon(CLI::App* sub, Common& c, unsigned uses) {
  if (uses & kWeight) {
    sub->add_option("--weight", c.weight, "cost weight of graded cells")
        ->type_name("W")->check(numberCheck(true))->capture_default_str();
  } else {
    sub->add_option("--weight", c.ignored_value)->group("");
  }
  if (uses & kUnknown) {
    sub->add_flag("--unknown-blocked", c.unknown_blocked,
                  "treat unknown cells as blocked (default: free-space assumption)");
  } else {
    sub->add_flag("--unknown-blocked", c.ignored_flag)->group("");
  }
  if (uses & kResolution) {
    sub->add_option("--resolution", c.resolution, "metres per cell for Moving AI maps")
        ->type_name("M")->check(numberCheck())->capture_default_str();
  } else {
    sub->add_option("--resolution", c.ignored_value)->group("");
  }
  if (uses & kTolerance) {
    sub->add_option("--tolerance", c.tolerance, "relative slack beyond the printed precision")
        ->type_name("T")->check(numberCheck())->capture_default_str();
  } else {
    sub->add_option("--tolerance", c.ignored_value)->group("");
  }
  if (uses & kQuiet) {
    sub->add_flag("--quiet", c.quiet, "no progress on stderr");
  } else {
    sub->add_flag("--quiet", c.ignored_flag)->group("");
  }
}

struct BenchArgs {
  std::string map, scen, algo;
  long limit = 0;
  Common common;
};

struct NavigateArgs {
  std::string map, scen, algo = "dstarlite,dstar,astar";
  long sense_radius = 10;
  long limit = 0;
  Common common;
};

struct ConvertArgs {
  std::string in, out;
  Common common;
};

struct ShowArgs {
  std::string map, out, start, goal, algo = "dstarlite";
  bool inflate = false;
  double inscribed_radius = InflationOptions{}.inscribed_radius_m;
  double inflation_radius = InflationOptions{}.inflation_radius_m;
  double scaling = InflationOptions{}.cost_scaling_factor;
  long scale = 4;
  bool has_path = false;  // --start or --goal given
  Common common;
};

struct GenerateArgs {
  std::string out, kind = "warehouse", scen, dynamic;
  long width = 256, height = 256, seed = 1;
  double density = 0.2;
  long queries = 200, goals = 20, steps = 10;
  bool has_scen = false, has_dynamic = false;
  Common common;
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

Cell cellArg(const std::string& v) {
  Cell c{};
  parseCell(v, c);  // checked by cellCheck() while parsing
  return c;
}

CostOptions costArgs(const Common& common) {
  CostOptions c;
  c.cost_weight = common.weight;
  c.unknown_is_free = !common.unknown_blocked;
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

int cmdBench(const BenchArgs& args, bool dynamic) {
  const std::string& map_file = args.map;
  const std::string& scen_file = args.scen;
  BenchOptions o;
  o.algorithm = algorithmArg(args.algo);
  o.planner.cost = costArgs(args.common);
  o.limit = static_cast<std::size_t>(args.limit);
  o.tolerance = args.common.tolerance;
  Progress progress(dynamic ? "dynamic" : "bench", args.common.quiet);
  o.progress = progress.fn();
  BenchSummary s;
  if (dynamic) {
    const DynamicScenario dyn = loadDynamicScenario(scen_file);
    if (map_file.empty()) {
      s = runDynamic(initialDynamicGrid(dyn, args.common.resolution), dyn, o);
    } else {
      const OccupancyGrid grid = loadMap(map_file, args.common.resolution);
      if (grid.width() != dyn.width || grid.height() != dyn.height) {
        throw MapFormatError(scen_file, 0,
                             "the scenario's map is " + std::to_string(dyn.width) + " x " +
                                 std::to_string(dyn.height) + " cells, " + map_file + " is " +
                                 std::to_string(grid.width()) + " x " + std::to_string(grid.height()));
      }
      s = runDynamic(grid, dyn, o);
    }
  } else {
    const OccupancyGrid grid = loadMap(map_file, args.common.resolution);
    const auto queries = loadScenario(scen_file);
    checkScenarioFits(grid, queries, scen_file);
    s = runBench(grid, queries, o);
  }
  for (const Mismatch& m : s.first_mismatches) {
    std::fprintf(stderr, "agv-plan: mismatch at %s:%d: (%d,%d)->(%d,%d) expected %.5f, got %.5f (%s)\n",
                 scen_file.c_str(), m.line, m.start.x, m.start.y, m.goal.x, m.goal.y, m.expected,
                 m.got, std::string(toString(m.status)).c_str());
  }
  JsonObject o2 = benchJson(dynamic ? "dynamic" : "bench", args.algo, s);
  if (!map_file.empty()) o2.add("map", map_file);
  o2.add("scen", scen_file);
  std::cout << o2.str() << std::endl;
  return s.mismatches == 0 ? 0 : 1;
}

int cmdNavigate(const NavigateArgs& args) {
  const std::string& map_file = args.map;
  const std::string& scen_file = args.scen;
  NavigateOptions o;
  o.algorithms.clear();
  std::stringstream list(args.algo);
  std::string name;
  while (std::getline(list, name, ',')) {
    if (!name.empty()) o.algorithms.push_back(algorithmArg(name));
  }
  if (o.algorithms.empty()) throw UsageError("--algo needs at least one algorithm");
  o.sense_radius = static_cast<int>(args.sense_radius);
  o.limit = static_cast<std::size_t>(args.limit);
  o.cost = costArgs(args.common);
  const OccupancyGrid grid = loadMap(map_file, args.common.resolution);
  auto queries = loadScenario(scen_file);
  checkScenarioFits(grid, queries, scen_file);
  Progress progress("navigate", args.common.quiet);
  o.progress = progress.fn();
  const NavigateReport report = runNavigate(grid, queries, o);
  JsonObject algos;
  bool all_reached = true;
  for (const NavigateSummary& s : report.algorithms) {
    JsonObject a;
    a.add("queries", s.queries).add("reached", s.reached).add("replans", s.replans)
        .add("totalPlanMs", s.total_plan_ms).add("firstPlanMs", s.first_plan_ms)
        .add("medianReplanUs", s.median_replan_us)
        .add("p99ReplanUs", s.p99_replan_us).add("expansions", s.expansions)
        .add("firstExpansions", s.first_expansions).add("travelledCells", s.travelled_cells);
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

int cmdConvert(const ConvertArgs& args) {
  const std::string& in = args.in;
  const std::string& out = args.out;
  const OccupancyGrid grid = loadMap(in, args.common.resolution);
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

int cmdShow(const ShowArgs& args) {
  const std::string& map_file = args.map;
  const std::string& out = args.out;
  OccupancyGrid grid = loadMap(map_file, args.common.resolution);
  if (args.inflate) {
    InflationOptions io;
    io.inscribed_radius_m = args.inscribed_radius;
    io.inflation_radius_m = args.inflation_radius;
    io.cost_scaling_factor = args.scaling;
    grid = Inflator(io, grid.resolution()).inflate(grid);
  }
  agv::tools::RenderOptions ro;
  ro.pixels_per_cell = static_cast<int>(args.scale);
  JsonObject o;
  o.add("command", "show").add("map", map_file).add("out", out);
  if (args.has_path) {
    PlannerOptions po;
    po.cost = costArgs(args.common);
    auto planner = makePlanner(algorithmArg(args.algo), grid, po);
    planner->setGoal(cellArg(args.goal));
    planner->setStart(cellArg(args.start));
    const PlanResult r = planner->plan();
    o.add("status", toString(r.status)).add("pathCells", r.path.size()).add("cost", r.costCells())
        .add("lengthM", r.costCells() * grid.resolution()).add("expansions", r.expansions);
    ro.path = r.path;
  }
  agv::tools::renderMap(grid, ro, out);
  std::cout << o.str() << std::endl;
  return 0;
}

int cmdGenerate(const GenerateArgs& args) {
  MapGeneratorOptions g;
  const std::string& kind = args.kind;
  if (kind == "warehouse") {
    g.kind = MapKind::Warehouse;
  } else if (kind == "random") {
    g.kind = MapKind::Random;
  } else {
    throw UsageError("--kind must be warehouse or random, got '" + kind + "'");
  }
  g.width = static_cast<int>(args.width);
  g.height = static_cast<int>(args.height);
  g.seed = static_cast<std::uint32_t>(args.seed);
  g.density = args.density;
  g.resolution_m = args.common.resolution;
  const std::string& out = args.out;
  const OccupancyGrid grid = generateMap(g);
  saveMovingAiMap(out, grid);
  JsonObject o;
  o.add("command", "generate").add("map", out).add("width", g.width).add("height", g.height);
  const std::string map_name = std::filesystem::path(out).filename().string();
  if (args.has_scen) {
    const auto n = static_cast<std::size_t>(args.queries);
    const auto queries = generateQueries(grid, map_name, n, g.seed + 1);
    std::ofstream f(args.scen, std::ios::trunc);
    if (!f) throw MapFormatError(args.scen, 0, "cannot open file for writing");
    writeScenario(f, queries);
    o.add("scen", args.scen).add("queries", queries.size());
  }
  if (args.has_dynamic) {
    const std::filesystem::path dyn_path = args.dynamic;
    std::filesystem::path patch_path = dyn_path;
    patch_path.replace_extension(".patch");
    const auto goals = static_cast<std::size_t>(args.goals);
    const auto steps = static_cast<std::size_t>(args.steps);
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



CLI::Option* mapOption(CLI::App* sub, std::string& var, const std::string& what) {
  return sub->add_option("--map", var, what)->type_name("FILE")->required();
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app(kDescription, "agv-plan");
  app.footer(kFooter);
  app.require_subcommand(1);
  app.option_defaults()->multi_option_policy(CLI::MultiOptionPolicy::TakeLast);  // the last one counts
  app.get_formatter()->column_width(28);

  BenchArgs bench_args, dynamic_args;
  CLI::App* bench = app.add_subcommand(
      "bench",
      "solve every query of a Moving AI scenario, compare with the optimal length at the precision\n"
      "the file prints it (half a unit of its last digit, plus --tolerance relative); report the\n"
      "largest difference; exit status 1 on any mismatch");
  CLI::App* dynamic = app.add_subcommand(
      "dynamic",
      "run a GPPC dynamic scenario (the GPPC 2023 dynamic track's format: version 2, height,\n"
      "width, cost, patch FILE, commands); the map starts fully passable and the patches build it;\n"
      "the planner keeps its state across patches, as D* is meant to; exit status 1 on any mismatch");
  for (auto [sub, args] : {std::pair{bench, &bench_args}, std::pair{dynamic, &dynamic_args}}) {
    const bool dyn = sub == dynamic;
    if (dyn) {
      sub->add_option("--map", args->map,
                      "optional: a map of the scenario's size to start from instead of the format's\n"
                      "fully passable one (Moving AI .map or ROS .yaml)")
          ->type_name("FILE");
    } else {
      mapOption(sub, args->map, "map (Moving AI .map or ROS .yaml)");
    }
    sub->add_option("--scen", args->scen, dyn ? "GPPC dynamic scenario (version 2)" : "Moving AI scenario")
        ->type_name("FILE")->required();
    sub->add_option("--algo", args->algo, "astar, dstar or dstarlite")->type_name("ALGO")->required();
    sub->add_option("--limit", args->limit, "use N queries spread evenly over the scenario (0: all)")
        ->type_name("N")->check(agv::cli::integerIn(0, 1L << 40, true))->capture_default_str();
    addCommon(sub, args->common, kWeight | kUnknown | kResolution | kTolerance | kQuiet);
  }

  NavigateArgs navigate_args;
  CLI::App* navigate = app.add_subcommand(
      "navigate",
      "navigation in unknown terrain: the vehicle knows no obstacles at first, senses the true map\n"
      "within R cells, moves one cell, re-plans when it learned something; every listed algorithm\n"
      "runs the same queries; exit status 1 if travelled costs differ");
  mapOption(navigate, navigate_args.map, "true map (Moving AI .map or ROS .yaml)");
  navigate->add_option("--scen", navigate_args.scen, "Moving AI scenario")->type_name("FILE")->required();
  navigate->add_option("--algo", navigate_args.algo, "comma-separated list of astar, dstar, dstarlite")
      ->type_name("A,B,..")->capture_default_str();
  navigate->add_option("--sense-radius", navigate_args.sense_radius, "cells the vehicle senses around it (1..10000)")
      ->type_name("R")->check(agv::cli::integerIn(1, 10000, true))->capture_default_str();
  navigate->add_option("--limit", navigate_args.limit, "use N queries spread evenly over the scenario (0: all)")
      ->type_name("N")->check(agv::cli::integerIn(0, 1L << 40, true))->capture_default_str();
  addCommon(navigate, navigate_args.common, kWeight | kUnknown | kResolution | kQuiet);

  ConvertArgs convert_args;
  CLI::App* convert = app.add_subcommand(
      "convert", "between map formats, chosen by extension: .map (Moving AI), .yaml (ROS map_server YAML + PGM)");
  convert->add_option("--in", convert_args.in, "map to read (.map or .yaml)")->type_name("FILE")->required();
  convert->add_option("--out", convert_args.out, "map to write (.map or .yaml)")->type_name("FILE")->required();
  addCommon(convert, convert_args.common, kResolution);

  ShowArgs show_args;
  show_args.common.weight = 1.0;
  CLI::App* show = app.add_subcommand(
      "show", "render a map (optionally inflated) and a planned path, the seed paper's Fig. 7 look");
  mapOption(show, show_args.map, "map (Moving AI .map or ROS .yaml)");
  show->add_option("--out", show_args.out, "picture to write (.png or .svg)")->type_name("FILE")->required();
  CLI::Option* start = show->add_option("--start", show_args.start, "plan a path from this cell (column,row)")
                           ->type_name("X,Y")->check(cellCheck());
  CLI::Option* goal = show->add_option("--goal", show_args.goal, "to this cell (column,row)")
                          ->type_name("X,Y")->check(cellCheck());
  start->needs(goal);
  goal->needs(start);
  show->add_option("--algo", show_args.algo, "astar, dstar or dstarlite")->type_name("ALGO")->capture_default_str();
  show->add_flag("--inflate", show_args.inflate, "inflate the obstacles first (costmap_2d style)");
  show->add_option("--inscribed-radius", show_args.inscribed_radius, "with --inflate: inscribed radius, m")
      ->type_name("M")->check(numberCheck())->capture_default_str();
  show->add_option("--inflation-radius", show_args.inflation_radius, "with --inflate: inflation radius, m")
      ->type_name("M")->check(numberCheck())->capture_default_str();
  show->add_option("--scaling", show_args.scaling, "with --inflate: cost scaling factor")
      ->type_name("F")->check(numberCheck())->capture_default_str();
  show->add_option("--scale", show_args.scale, "pixels per cell (1..64)")
      ->type_name("PX")->check(agv::cli::integerIn(1, 64, true))->capture_default_str();
  addCommon(show, show_args.common, kWeight | kUnknown | kResolution);

  GenerateArgs generate_args;
  CLI::App* generate =
      app.add_subcommand("generate", "make a map of agvd's own, with a scenario and a dynamic scenario if asked");
  generate->add_option("--out", generate_args.out, "map to write (Moving AI .map)")->type_name("FILE")->required();
  generate->add_option("--kind", generate_args.kind, "warehouse or random")
      ->type_name("KIND")
      ->check(CLI::Validator(
          [](std::string& v) -> std::string {
            return v == "warehouse" || v == "random" ? std::string() : "must be warehouse or random, got '" + v + "'";
          },
          ""))
      ->capture_default_str();
  generate->add_option("--width", generate_args.width, "cells (8..16384)")
      ->type_name("W")->check(agv::cli::integerIn(8, 1 << 14, true))->capture_default_str();
  generate->add_option("--height", generate_args.height, "cells (8..16384)")
      ->type_name("H")->check(agv::cli::integerIn(8, 1 << 14, true))->capture_default_str();
  generate->add_option("--seed", generate_args.seed, "random seed (0..4294967295)")
      ->type_name("N")->check(agv::cli::integerIn(0, 0xFFFFFFFFL, true))->capture_default_str();
  generate->add_option("--density", generate_args.density, "obstacle density")
      ->type_name("D")->check(numberCheck())->capture_default_str();
  CLI::Option* scen = generate->add_option("--scen", generate_args.scen, "also write a Moving AI scenario")
                          ->type_name("FILE");
  generate->add_option("--queries", generate_args.queries, "with --scen: queries (1..1000000)")
      ->type_name("N")->check(agv::cli::integerIn(1, 1000000, true))->capture_default_str();
  CLI::Option* dyn = generate->add_option("--dynamic", generate_args.dynamic,
                                          "also write a GPPC dynamic scenario (and its .patch file)")
                         ->type_name("FILE");
  generate->add_option("--goals", generate_args.goals, "with --dynamic: goals (1..100000)")
      ->type_name("G")->check(agv::cli::integerIn(1, 100000, true))->capture_default_str();
  generate->add_option("--steps", generate_args.steps, "with --dynamic: steps between patches (1..100000)")
      ->type_name("K")->check(agv::cli::integerIn(1, 100000, true))->capture_default_str();
  addCommon(generate, generate_args.common, kResolution);

  for (CLI::App* sub : {bench, dynamic, navigate, convert, show, generate}) {
    sub->footer("The last line on stdout is a JSON summary. Exit status: 0 ok, 1 check failed, 2 bad usage or input.");
  }
  if (argc < 2) {
    std::cout << app.help();
    return kUsageStatus;
  }
  const std::string command = argv[1];
  std::string help_command = "agv-plan";
  try {
    try {
      app.parse(argc, argv);
    } catch (const CLI::CallForHelp&) {
      std::cout << app.help();  // the selected subcommand's, if there is one
      return 0;
    } catch (const CLI::ParseError& e) {
      if (!app.get_subcommands().empty()) help_command += " " + app.get_subcommands().front()->get_name();
      throw UsageError(agv::cli::usageMessage(app, e, command, {.subcommands = true, .negative_numbers = true}));
    }
    if (bench->parsed()) return cmdBench(bench_args, false);
    if (dynamic->parsed()) return cmdBench(dynamic_args, true);
    if (navigate->parsed()) return cmdNavigate(navigate_args);
    if (convert->parsed()) return cmdConvert(convert_args);
    if (show->parsed()) {
      show_args.has_path = start->count() > 0 || goal->count() > 0;
      return cmdShow(show_args);
    }
    if (generate->parsed()) {
      generate_args.has_scen = scen->count() > 0;
      generate_args.has_dynamic = dyn->count() > 0;
      return cmdGenerate(generate_args);
    }
    throw UsageError("unknown subcommand '" + command + "'");
  } catch (const UsageError& e) {
    std::fprintf(stderr, "agv-plan: error: %s\n(run '%s --help' for usage)\n", e.what(), help_command.c_str());
  } catch (const std::exception& e) {
    std::fprintf(stderr, "agv-plan: error: %s\n", e.what());
  }
  JsonObject err;
  err.add("command", command).add("error", true);
  std::cout << err.str() << std::endl;
  return kUsageStatus;
}
