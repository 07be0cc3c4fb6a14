#include "agv/planner/map_io.hpp"

#include <catch2/catch.hpp>
#include <filesystem>
#include <fstream>
#include <limits>
#include <sstream>

#include "test_grids.hpp"

using namespace agv::planner;
using namespace agv::planner::test;
namespace fs = std::filesystem;

namespace {

fs::path tempDir(const std::string& name) {
  const fs::path dir = fs::temp_directory_path() / ("agv_map_io_" + name + "_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  return dir;
}

/// Expects `text` to be rejected by `read` at `line` with a message containing `what`.
template <typename Read>
void expectRejected(const std::string& text, Read read, int line, const std::string& what) {
  std::istringstream in(text);
  try {
    read(in);
    FAIL("accepted malformed input:\n" << text);
  } catch (const MapFormatError& e) {
    CHECK(e.line() == line);
    CHECK_THAT(e.what(), Catch::Contains(what));
    CHECK_THAT(e.what(), Catch::Contains("test.txt"));
  }
}

}  // namespace

TEST_CASE("Moving AI maps read and write back the same", "[planner][mapio]") {
  const std::string text = "type octile\nheight 3\nwidth 4\nmap\n.@T.\nGSWO\n....\n";
  std::istringstream in(text);
  const OccupancyGrid g = readMovingAiMap(in);
  REQUIRE(g.width() == 4);
  REQUIRE(g.height() == 3);
  CHECK(g.cost({1, 0}) == kLethalCost);
  CHECK(g.cost({2, 0}) == kLethalCost);
  CHECK(g.cost({0, 1}) == kFreeCost);   // G
  CHECK(g.cost({2, 1}) == kFreeCost);   // W
  CHECK(g.cost({3, 1}) == kLethalCost); // O
  CHECK(g.resolution() == Approx(0.30));
  std::ostringstream out;
  writeMovingAiMap(out, g);
  CHECK(g.water({2, 1}));
  CHECK_FALSE(g.water({1, 1}));  // S is land
  CHECK(out.str() == "type octile\nheight 3\nwidth 4\nmap\n.@@.\n..W@\n....\n");
  std::istringstream again(out.str());
  CHECK(readMovingAiMap(again) == g);
}

TEST_CASE("Moving AI maps with CRLF line ends are read", "[planner][mapio]") {
  std::istringstream in("type octile\r\nheight 1\r\nwidth 2\r\nmap\r\n.@\r\n");
  CHECK(readMovingAiMap(in).cost({1, 0}) == kLethalCost);
}

TEST_CASE("malformed Moving AI maps are rejected with the line number", "[planner][mapio]") {
  auto read = [](std::istream& in) { return readMovingAiMap(in, "test.txt"); };
  expectRejected("type hex\nheight 1\nwidth 1\nmap\n.\n", read, 1, "unsupported map type");
  expectRejected("type octile\nheight x\nwidth 1\nmap\n.\n", read, 2, "height N");
  expectRejected("type octile\nheight 2\nwidth 3\nmap\n...\n..\n", read, 6, "has 2 characters, expected 3");
  expectRejected("type octile\nheight 2\nwidth 3\nmap\n...\n.x.\n", read, 6, "unknown terrain character 'x' at column 2");
  expectRejected("type octile\nheight 3\nwidth 1\nmap\n.\n.\n", read, 7, "unexpected end of file");
  expectRejected("type octile\nheight 1\nwidth 1\nmapp\n.\n", read, 4, "expected 'map'");
  expectRejected("type octile\nheight 1\nwidth 1\nmap\n.\n..\n", read, 6, "unexpected content");
}

TEST_CASE("scenarios read, write and reject bad lines", "[planner][mapio]") {
  const std::string text =
      "version 1\n0\tmaps/a.map\t49\t49\t1\t11\t1\t12\t1\n3\ta.map\t49\t49\t3\t4\t20\t30\t25.41421356\n";
  std::istringstream in(text);
  const auto q = readScenario(in);
  REQUIRE(q.size() == 2);
  CHECK(q[1].bucket == 3);
  CHECK(q[1].start == Cell{3, 4});
  CHECK(q[1].goal == Cell{20, 30});
  CHECK(q[1].optimal_length == Approx(25.41421356));
  CHECK(q[1].line == 3);
  std::ostringstream out;
  writeScenario(out, q);
  std::istringstream again(out.str());
  const auto q2 = readScenario(again);
  REQUIRE(q2.size() == 2);
  CHECK(q2[1].goal == q[1].goal);
  CHECK(q2[1].optimal_length == Approx(q[1].optimal_length));
  auto read = [](std::istream& s) { return readScenario(s, "test.txt"); };
  expectRejected("version 2\n", read, 1, "unsupported scenario version");
  expectRejected("version 1\n0 a.map 4 4 1 1 2\n", read, 2, "expected 9 fields");
  expectRejected("version 1\n0 a.map 4 4 1 1 2 2 1\n0 a.map 4 4 1 one 2 2 1\n", read, 3, "coordinates must be integers");
  expectRejected("version 1\n0 a.map 4 4 1 1 2 2 -3\n", read, 2, "non-negative");
}

TEST_CASE("GPPC dynamic scenarios and patch files round-trip", "[planner][mapio]") {
  DynamicScenario dyn;
  dyn.width = 4;
  dyn.height = 4;
  dyn.patch_file = "x.patch";
  dyn.patches.push_back({2, 1, {kLethalCost, kFreeCost}, {}});
  dyn.patches.push_back({1, 2, {kLethalCost, kLethalCost}, {}});
  dyn.patches.push_back({3, 1, {kFreeCost, kFreeCost, kLethalCost}, {1, 0, 0}});  // "W.@"
  dyn.events.push_back({DynamicEvent::Kind::Query, 0, 0, {}, {0, 0}, {3, 3}, 4.24264069, 0});
  dyn.events.push_back({DynamicEvent::Kind::Patch, 0, 1, {2, 1}, {}, {}, 0.0, 0});
  dyn.events.push_back({DynamicEvent::Kind::Query, 0, 0, {}, {1, 1}, {3, 3}, 2.82842712, 0});
  dyn.events.push_back({DynamicEvent::Kind::Query, 1, 0, {}, {1, 1}, {3, 0},
                        std::numeric_limits<double>::infinity(), 0});
  const fs::path dir = tempDir("dyn");
  {
    std::ofstream s(dir / "x.scen"), p(dir / "x.patch");
    writeDynamicScenario(s, p, dyn);
  }
  {
    // What we write is the start kit's layout, header line by line.
    std::ifstream s(dir / "x.scen");
    std::string l[6];
    for (auto& x : l) std::getline(s, x);
    CHECK(l[0] == "version 2");
    CHECK(l[1] == "height 4");
    CHECK(l[2] == "width 4");
    CHECK(l[3] == "cost 1 octile");
    CHECK(l[4] == "patch x.patch");
    CHECK(l[5] == "commands");
  }
  const DynamicScenario back = loadDynamicScenario(dir / "x.scen");
  CHECK(back.width == 4);
  CHECK(back.height == 4);
  REQUIRE(back.patches.size() == 3);
  CHECK(back.patches[0].costs == dyn.patches[0].costs);
  CHECK(back.patches[0].water.empty());
  CHECK(back.patches[1].height == 2);
  CHECK(back.patches[2].costs == dyn.patches[2].costs);
  CHECK(back.patches[2].water == std::vector<std::uint8_t>{1, 0, 0});  // W, then land again
  REQUIRE(back.events.size() == 4);
  CHECK(back.events[1].kind == DynamicEvent::Kind::Patch);
  CHECK(back.events[1].at == Cell{2, 1});
  CHECK(back.events[1].line == 8);
  CHECK(back.events[2].start == Cell{1, 1});
  CHECK(back.events[2].optimal_length == Approx(2.82842712));
  CHECK(back.events[2].expectsPath());
  CHECK_FALSE(back.events[3].expectsPath());
  const OccupancyGrid start = initialDynamicGrid(back, 0.3);
  CHECK(start.width() == 4);
  CHECK(start.height() == 4);
  CHECK(start.cost({3, 3}) == kFreeCost);
  // Pasting: cells outside the grid are left out, unchanged cells not reported.
  OccupancyGrid g(3, 3);
  const auto changes = patchChanges(g, dyn.patches[1], {2, 2});
  REQUIRE(changes.size() == 1);
  CHECK(changes[0].cell == Cell{2, 2});
  fs::remove_all(dir);
}

TEST_CASE("GPPC dynamic scenarios as the start kit writes them: several costs, octile picked",
          "[planner][mapio]") {
  // Written from the start kit's ScenarioLoader rules (data/*.scen): K named costs per query,
  // the one named octile is the optimum; blank lines and CRLF line ends are tolerated.
  std::istringstream in(
      "version 2\r\nheight 209\r\nwidth 281\r\ncost 2 euclidean octile\r\npatch dao_arena2.patch\r\n"
      "commands\r\nQ 0 6 144 277 165 272.1 279.69848480984\r\n\r\nP 1 0 81 162\r\n"
      "Q 1 156 156 157 155 1.41 1.4142135623731\r\n");
  const DynamicScenario dyn = readDynamicScenario(in, "dao.scen");
  CHECK(dyn.width == 281);
  CHECK(dyn.height == 209);
  CHECK(dyn.cost_names == std::vector<std::string>{"euclidean", "octile"});
  CHECK(dyn.patch_file == "dao_arena2.patch");
  REQUIRE(dyn.events.size() == 3);
  CHECK(dyn.events[0].optimal_length == Approx(279.69848480984));
  CHECK(dyn.events[0].optimal_half_unit == Approx(0.5e-11));
  CHECK(dyn.events[1].kind == DynamicEvent::Kind::Patch);
  CHECK(dyn.events[1].at == Cell{81, 162});
  CHECK(dyn.events[1].line == 9);
  CHECK(dyn.events[2].goal == Cell{157, 155});
  CHECK(dyn.events[2].optimal_length == Approx(1.4142135623731));
}

TEST_CASE("malformed dynamic scenarios are rejected with the line number", "[planner][mapio]") {
  auto read = [](std::istream& s) { return readDynamicScenario(s, "test.txt"); };
  const std::string head = "version 2\nheight 4\nwidth 5\ncost 1 octile\npatch p\ncommands\n";
  expectRejected("version 1\n", read, 1, "expected 'version 2'");
  expectRejected("version 2\npatch p\n", read, 2, "expected 'height N'");
  expectRejected("version 2\nheight 4\nwidth 0\n", read, 3, "expected 'width N'");
  expectRejected("version 2\nheight 4\nwidth 5\ncost 2 octile\n", read, 4, "cost K NAME");
  expectRejected("version 2\nheight 4\nwidth 5\ncost 1 euclid\n", read, 4, "no 'octile' cost");
  expectRejected("version 2\nheight 4\nwidth 5\ncost 2 octile octile\n", read, 4, "named twice");
  expectRejected("version 2\nheight 4\nwidth 5\ncost 1 octile\nQ 0 1 1 2 2 1\n", read, 5,
                 "expected 'patch FILE'");
  expectRejected("version 2\nheight 4\nwidth 5\ncost 1 octile\npatch p\nQ 0 1 1 2 2 1\n", read, 6,
                 "expected 'commands'");
  expectRejected(head + "P 0 1 2\n", read, 7, "P BUCKET ID X Y");
  expectRejected(head + "Q 0 1 1 2 2\n", read, 7, "1 cost(s)");
  expectRejected(head + "Q 0 1 1 2 2 1 1\n", read, 7, "1 cost(s)");
  expectRejected(head + "Q 0 1 1 2 2 1.5\nQ 0 1 1 2 2 abc\n", read, 8, "cost 'abc' (octile)");
  expectRejected(head + "Q 0 1 1 5 2 3\n", read, 7, "query cell (5, 2) is outside the 5 x 4 map");
  expectRejected(head + "P 0 0 0 -1\n", read, 7, "patch position (0, -1) is outside");
  expectRejected(head + "X 0\n", read, 7, "'P' (patch) or 'Q' (query)");
  auto patches = [](std::istream& s) { return readPatches(s, "test.txt"); };
  expectRejected("type patch\npatches 1\npatch 1\n", patches, 3, "expected 'patch 0'");
  expectRejected("type patch\npatches 1\npatch 0\nheight 1\nwidth 2\nmap\n.\n", patches, 7, "expected 2");
  expectRejected("type patch\npatches 1\npatch 0\nheight 1\nwidth 1\nmap\nx\n", patches, 7,
                 "unknown terrain character 'x'");
  const fs::path dir = tempDir("badref");
  auto loadFails = [&](const std::string& scen, int line, const std::string& what) {
    {
      std::ofstream s(dir / "d.scen"), p(dir / "d.patch");
      s << scen;
      p << "type patch\npatches 1\npatch 0\nheight 2\nwidth 3\nmap\n@@@\n...\n";
    }
    try {
      loadDynamicScenario(dir / "d.scen");
      FAIL("accepted " << scen);
    } catch (const MapFormatError& e) {
      CHECK(e.line() == line);
      CHECK_THAT(e.what(), Catch::Contains(what));
      CHECK_THAT(e.what(), Catch::Contains("d.scen"));
    }
  };
  const std::string dhead = "version 2\nheight 4\nwidth 5\ncost 1 octile\npatch d.patch\ncommands\n";
  loadFails(dhead + "P 0 5 0 0\n", 7, "patch id 5");
  loadFails(dhead + "Q 0 0 0 1 1 1.41\nP 0 0 3 0\n", 8, "reaches outside the 5 x 4 map");
  loadFails(dhead + "P 0 0 0 3\n", 7, "(3 x 2) at (0, 3)");
  {
    std::ofstream s(dir / "d.scen");
    s << "version 2\nheight 4\nwidth 5\ncost 1 octile\npatch missing.patch\ncommands\n";
  }
  CHECK_THROWS_WITH(loadDynamicScenario(dir / "d.scen"), Catch::Contains("missing.patch"));
  fs::remove_all(dir);
}

TEST_CASE("ROS map_server PGM + YAML round-trip with thresholds and negate", "[planner][mapio]") {
  const fs::path dir = tempDir("ros");
  OccupancyGrid g(5, 3, 0.05, {-2.5, 1.25});
  g.setCost({0, 0}, kLethalCost);
  g.setCost({1, 0}, kUnknownCost);
  g.setCost({4, 2}, kLethalCost);
  saveRosMap(dir / "site.yaml", g);
  REQUIRE(fs::exists(dir / "site.pgm"));
  const OccupancyGrid back = loadRosMap(dir / "site.yaml");
  CHECK(back == g);
  CHECK(back.origin().x == Approx(-2.5));
  CHECK(back.resolution() == Approx(0.05));

  SECTION("negate and thresholds, ASCII PGM with comments") {
    {
      std::ofstream p(dir / "n.pgm");
      p << "P2\n# made by hand\n4 1\n255\n0 100 160 255\n";
      std::ofstream y(dir / "n.yaml");
      y << "image: n.pgm\nresolution: 0.1\norigin: [0.0, 0.0, 0.0]\nnegate: 1\n"
           "occupied_thresh: 0.65\nfree_thresh: 0.25 # comment\n";
    }
    const OccupancyGrid n = loadRosMap(dir / "n.yaml");
    // negate: p = v / 255 -> 0, 0.39, 0.63, 1.0
    CHECK(n.cost({0, 0}) == kFreeCost);
    CHECK(n.cost({1, 0}) == kUnknownCost);
    CHECK(n.cost({2, 0}) == kUnknownCost);
    CHECK(n.cost({3, 0}) == kLethalCost);
  }
  SECTION("scale mode grades the cells between the thresholds") {
    {
      std::ofstream p(dir / "s.pgm", std::ios::binary);
      p << "P5 3 1 255\n" << static_cast<char>(254) << static_cast<char>(128) << static_cast<char>(0);
      std::ofstream y(dir / "s.yaml");
      y << "image: s.pgm\nmode: scale\nresolution: 0.1\norigin: [0, 0, 0]\n";
    }
    const OccupancyGrid s = loadRosMap(dir / "s.yaml");
    CHECK(s.cost({0, 0}) == kFreeCost);
    CHECK(s.cost({1, 0}) > kFreeCost);
    CHECK(s.cost({1, 0}) <= kMaxGradedCost);
    CHECK(s.cost({2, 0}) == kLethalCost);
  }
  SECTION("bad metadata and images are rejected clearly") {
    auto yamlRejected = [&](const std::string& yaml, const std::string& what) {
      {
        std::ofstream y(dir / "bad.yaml");
        y << yaml;
      }
      try {
        loadRosMap(dir / "bad.yaml");
        FAIL("accepted " << yaml);
      } catch (const MapFormatError& e) {
        CHECK_THAT(e.what(), Catch::Contains(what));
      }
    };
    yamlRejected("image: site.pgm\norigin: [0, 0, 0]\n", "missing required key 'resolution'");
    yamlRejected("image: site.pgm\nresolution: fast\norigin: [0, 0, 0]\n", "'resolution' must be a number");
    yamlRejected("image: site.pgm\nresolution: 0.1\norigin: [0, 0]\n", "three numbers");
    yamlRejected("image: missing.pgm\nresolution: 0.1\norigin: [0, 0, 0]\n", "cannot open");
    {
      std::ofstream p(dir / "short.pgm", std::ios::binary);
      p << "P5\n4 4\n255\nab";
    }
    yamlRejected("image: short.pgm\nresolution: 0.1\norigin: [0, 0, 0]\n", "raster truncated");
  }
  fs::remove_all(dir);
}

TEST_CASE("missing files are reported with their name", "[planner][mapio]") {
  CHECK_THROWS_WITH(loadMovingAiMap("/nonexistent/x.map"), Catch::Contains("/nonexistent/x.map: cannot open"));
  CHECK_THROWS_AS(loadScenario("/nonexistent/x.scen"), MapFormatError);
}
