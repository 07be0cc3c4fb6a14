// Maps: the versions in the database (metadata, grids) and the import of a Moving AI or ROS
// map_server map. The upload is parsed before the store is called, with no lock held; the new
// version is one MapStore::add.
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "agv/planner/map_io.hpp"
#include "agv/server/auth.hpp"
#include "problem.hpp"
#include "routes.hpp"

namespace agv::server {
namespace {

json meta(const db::MapRecord& m, std::int64_t active) {
  return json{{"id", m.id},
              {"active", m.id == active},
              {"name", m.name},
              {"version", m.version},
              {"width", m.width},
              {"height", m.height},
              {"resolution", m.resolution},
              {"origin", {m.origin_x, m.origin_y}},
              {"createdAt", iso(m.created_ms)}};
}

db::MapRecord mapOf(Call& c, bool with_grid) {
  const std::string& raw = c.param("id");
  const auto id = parseId(raw);
  if (!id) throw notFound("no map '" + raw + "'");
  auto m = c.ctx.maps->get(*id, with_grid);
  if (!m) throw notFound("no map " + raw);
  return std::move(*m);
}

/// A ROS map_server map from its YAML text and PGM bytes. The planner reads the pair from files:
/// they are written to a private temporary folder (removed again) with the image beside the YAML.
planner::OccupancyGrid rosMap(const std::string& yaml_text, const std::string& image) {
  std::istringstream yin(yaml_text);
  const auto ros = planner::readRosYaml(yin, "yaml");
  const auto dir = std::filesystem::temp_directory_path() / ("agvd-map-" + newApiKey());
  std::filesystem::create_directories(dir);
  struct Cleanup {
    std::filesystem::path dir;
    ~Cleanup() {
      std::error_code ec;
      std::filesystem::remove_all(dir, ec);
    }
  } cleanup{dir};
  const std::string image_name = std::filesystem::path(ros.image).filename().string();
  std::ofstream(dir / image_name, std::ios::binary) << image;
  // The YAML may name the image with a path: it is read from beside the YAML here.
  std::istringstream lines(yaml_text);
  std::ofstream yaml_out(dir / "map.yaml");
  for (std::string line; std::getline(lines, line);) {
    const auto first = line.find_first_not_of(" \t");
    yaml_out << (first != std::string::npos && line.compare(first, 6, "image:") == 0 ? "image: " + image_name : line) << '\n';
  }
  yaml_out.close();
  return planner::loadRosMap(dir / "map.yaml");
}

HttpResponse list(Call& c) {
  json items = json::array();
  for (const auto& m : c.ctx.maps->list()) items.push_back(meta(m, c.ctx.activeMapId()));
  return ok({{"items", items}});
}

HttpResponse get(Call& c) { return ok(meta(mapOf(c, false), c.ctx.activeMapId())); }

HttpResponse grid(Call& c) {
  const db::MapRecord m = mapOf(c, true);
  HttpResponse r;
  r.content_type = "application/octet-stream";
  r.body.assign(m.grid.begin(), m.grid.end());
  r.headers.emplace_back("X-Grid-Width", std::to_string(m.width));
  r.headers.emplace_back("X-Grid-Height", std::to_string(m.height));
  r.headers.emplace_back("X-Grid-Resolution", std::to_string(m.resolution));
  return r;
}

HttpResponse import(Call& c) {
  const HttpRequest& req = c.request;
  planner::OccupancyGrid grid;
  std::string name = c.query.count("name") ? c.query.at("name") : "";
  std::string source;
  const auto ctype = req.headers.count("content-type") ? req.headers.at("content-type") : "";
  try {
    if (ctype.rfind("application/json", 0) == 0) {
      const json b = parseBody(req);
      if (!b.contains("yaml") || !b["yaml"].is_string()) throw invalid("missing field 'yaml' (the map_server YAML text)", "yaml");
      if (!b.contains("pgm") || !b["pgm"].is_string()) throw invalid("missing field 'pgm' (the PGM image, base64)", "pgm");
      if (b.contains("name") && b["name"].is_string()) name = b["name"].get<std::string>();
      {
        std::istringstream yin(b["yaml"].get<std::string>());
        planner::readRosYaml(yin, "yaml");  // a YAML that is not one is said before the image is decoded
      }
      const auto image = base64Decode(b["pgm"].get<std::string>());
      if (!image) throw invalid("'pgm' is not base64", "pgm");
      grid = rosMap(b["yaml"].get<std::string>(), *image);
      source = "ROS map_server";
    } else {
      std::istringstream in(req.body);
      double resolution = 0.30;
      if (c.query.count("resolution")) {
        try {
          resolution = std::stod(c.query.at("resolution"));
        } catch (const std::exception&) {
          resolution = 0;
        }
        if (!(resolution > 0.005 && resolution <= 5.0)) throw badRequest("'resolution' must be 0.005..5 m", "resolution");
      }
      grid = planner::readMovingAiMap(in, "body", resolution);
      source = "Moving AI";
    }
  } catch (const Problem&) {
    throw;
  } catch (const std::exception& e) {
    throw invalid(std::string("not a map: ") + e.what(), "body");
  }
  if (name.empty() || name.size() > 100) throw invalid("give the map a 'name' (query ?name= or the JSON field), 1..100 characters", "name");
  const db::MapRecord m = c.ctx.maps->add(name, grid.width(), grid.height(), grid.resolution(), grid.origin().x, grid.origin().y,
                                          grid.costs(), source, nowMs());
  HttpResponse r = ok(meta(m, c.ctx.activeMapId()), 201);
  r.headers.emplace_back("Location", "/api/v1/maps/" + std::to_string(m.id));
  return r;
}

// The vehicles drive map {id} from now on: refused while a mission is queued or driven (409), and
// while a station or a vehicle would stand in an obstacle of it (422, each listed) unless
// {"force": true}.
HttpResponse activate(Call& c) {
  bool force = false;
  if (!c.request.body.empty()) {
    const json b = parseBody(c.request);
    if (b.contains("force")) {
      if (!b["force"].is_boolean()) throw invalid("'force' must be true or false", "force");
      force = b["force"].get<bool>();
    }
  }
  const db::MapRecord m = mapOf(c, true);
  if (!c.ctx.activate_map) throw conflict("this agvd cannot switch its map", "id");
  const MapActivation r = c.ctx.activate_map(m, force);
  if (r.refused) throw conflict("map " + std::to_string(m.id) + " not activated: " + *r.refused, "id");
  json blocked = json::array();
  for (const auto& [what, why] : r.blocked) blocked.push_back({{"what", what}, {"why", why}});
  if (!r.blocked.empty() && !force) {
    HttpResponse p = problem(invalid("map " + std::to_string(m.id) + " not activated: " + std::to_string(r.blocked.size()) +
                                         " stations or vehicles would stand in its obstacles (listed in 'blocked'; {\"force\": true} "
                                         "activates it all the same)",
                                     "force"));
    json body = json::parse(p.body);
    body["blocked"] = blocked;
    p.body = body.dump();
    return p;
  }
  return ok({{"activeMapId", m.id}, {"map", meta(m, m.id)}, {"blocked", blocked}});
}

}  // namespace

void addMapRoutes(RouteTable& t) {
  t.add("GET", "/api/v1/maps", Access::Viewer, "maps (metadata)", list);
  t.add("POST", "/api/v1/maps", Access::Admin,
        "import a map: Moving AI .map text, or JSON {name, yaml, pgm (base64)} of a ROS map", import);
  t.add("GET", "/api/v1/maps/{id}", Access::Viewer, "one map's metadata", get);
  t.add("GET", "/api/v1/maps/{id}/grid", Access::Viewer, "the grid: one cost byte per cell, rows from the top", grid);
  t.add("POST", "/api/v1/maps/{id}/activate", Access::Admin,
        "the vehicles drive this map from now on (409 while missions are queued or run; 422 listing stations and vehicles in its obstacles, unless force)",
        activate);
}

}  // namespace agv::server
