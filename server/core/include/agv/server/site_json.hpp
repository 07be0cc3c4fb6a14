#pragma once

// Reading keys of a site or scenario file: each throws SiteError naming the key (`where`).
#include <cstddef>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "agv/planner/localization.hpp"
#include "agv/planner/occupancy_grid.hpp"

namespace agv::server::site_json {

using json = nlohmann::json;

/// Parsed text: a JSON object, else "WHERE: not valid JSON at byte N" / "expected a JSON object".
json parse(const std::string& text, const std::string& where);
const json& need(const json& j, const std::string& key, const std::string& where);
double number(const json& j, const std::string& where);
double numberOr(const json& j, const std::string& key, double fallback, const std::string& where);
std::string stringOr(const json& j, const std::string& key, const std::string& fallback, const std::string& where);
std::vector<double> numbers(const json& j, std::size_t n, const std::string& where);
const json& array(const json& j, const std::string& where);
planner::Pose2 pose(const json& j, const std::string& where);
void checkInside(const planner::OccupancyGrid& known, planner::Point2 p, const std::string& where);

}  // namespace agv::server::site_json
