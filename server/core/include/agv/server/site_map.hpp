#pragma once

#include <cstdint>
#include <functional>
#include <list>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "agv/planner/bucket_queue.hpp"
#include "agv/planner/grid_graph.hpp"
#include "agv/planner/localization.hpp"
#include "agv/planner/occupancy_grid.hpp"

namespace agv::server {

/// The site's one inflated map: the known map inflated for the vehicles' footprint, plus what
/// their scanners found since (the cells they report). It answers the site-wide questions that
/// were once asked of one vehicle: "may a vehicle stand at this pose" (the API's checks of goals
/// and stations) and "what does the way from A to B cost" (fleet assignment). Path costs come
/// from a cost field (Dijkstra over the planner's 8-connected graph) from the start cell, or
/// searched back from the goal cell for many starts at once (routesTo: fleet assignment), cached
/// per cell and dropped when the grid changes. Thread-safe.
class SiteMap {
 public:
  /// `inflated`: the known map inflated as the vehicles inflate it; `cost`: how cell costs
  /// weigh moves (the vehicles' planner options).
  /// `clearance_m`: around a path's start and end only the known map counts (the vehicle there
  /// is what the others' scanners report).
  explicit SiteMap(planner::OccupancyGrid inflated, planner::CostOptions cost = {}, double clearance_m = 0.6,
                   std::size_t cached_fields = 32);

  /// Why a vehicle may not stand at `p` ("outside the map", "inside an obstacle", "too close to
  /// an obstacle for the vehicle"), or nullopt when it may. Judged on the known map: what a
  /// scanner saw for a moment does not make a station unusable.
  std::optional<std::string> blocked(const planner::Pose2& p) const;
  /// The length (metres) of the cheapest path from `from` to `to` on the current grid, nullopt
  /// when there is none (or either end is off the map or not passable).
  std::optional<double> pathLength(const planner::Pose2& from, const planner::Pose2& to);
  /// That path: its length and its cells from `from` to the cell nearest `to` it reaches.
  struct Route {
    double length_m = 0.0;
    std::vector<planner::Cell> cells;
  };
  std::optional<Route> route(const planner::Pose2& from, const planner::Pose2& to);
  /// The cheapest paths from each pose of `from` to `to`, nullopt where there is none: one field
  /// searched backwards from `to` (cached per goal cell like the others) instead of one from
  /// every start, which is what fleet assignment asks of its idle vehicles for one mission.
  /// Around each start, where only the known map counts, the path starts at the nearest cell
  /// the field reached (plus the straight way there).
  std::vector<std::optional<Route>> routesTo(const planner::Pose2& to, const std::vector<planner::Pose2>& from);
  /// The one of `from` whose way to `to` costs least: the path's cost, in metres of free floor
  /// (a cell's graded cost near obstacles weighs as the vehicles' planners weigh it), plus
  /// `extra(k, route)` >= 0 (the fleet's expected waiting on the way). Searched back from `to`,
  /// and stopped as soon as no start not yet reached could cost less than the best found, so a
  /// mission near an idle vehicle costs a few hundred cells, not the whole site. Nullopt when
  /// none of them has a path. Not cached (the search ends early). `extra` is called under the
  /// site map's lock: it must not call the site map.
  struct Choice {
    std::size_t index = 0;      ///< into `from`
    Route route;                ///< its path (length_m: metres)
    double cost_m = 0.0;        ///< the path's cost
    double extra_m = 0.0;       ///< what `extra` added
    std::size_t expanded = 0;   ///< cells the search settled
  };
  std::optional<Choice> cheapestTo(const planner::Pose2& to, const std::vector<planner::Pose2>& from,
                                   const std::function<double(std::size_t, const Route&)>& extra);
  /// cheapestTo's search: A* towards the nearest start (true, the default), or Dijkstra round
  /// the goal alike in every direction (false: a start of the same cost from more cells; for
  /// comparison. Among paths of equal cost the two may keep different ones).
  void guideChoices(bool on);
  /// Cells that changed (a vehicle's scanner): the grid takes them and the cached fields go.
  /// Returns the changes that were news (cost different from the grid's).
  std::vector<planner::CellChange> apply(const std::vector<planner::CellChange>& changes);
  /// A new known map (an activated map): the grid starts again from it.
  void reset(planner::OccupancyGrid inflated);

  /// The cell of the grid at world point `p`, nullopt off the map; the grid's cell size.
  std::optional<planner::Cell> cellAt(planner::Point2 p) const;
  double resolution() const;

  /// The current grid (a copy) and its version (bumped by every change).
  planner::OccupancyGrid grid() const;
  std::uint64_t version() const;
  /// Cost fields computed so far (the fleet's figure of how often assignment planned).
  std::uint64_t fieldsComputed() const;

 private:
  struct Field {
    planner::GridGraph::Node start = 0;
    bool towards = false;  ///< searched backwards: the paths lead from every cell to `start`
    std::uint64_t version = 0;
    std::vector<float> metres;  ///< per graph node: length of the cheapest path from start (to it, towards); <0 unreachable
    /// per graph node: the direction its cheapest path came in by (towards: the direction from
    /// the next cell of its path to it)
    std::vector<std::uint8_t> from;
  };
  std::optional<Route> routeLocked(const planner::Pose2& from, const planner::Pose2& to, bool cells);
  const Field& fieldFrom(planner::GridGraph::Node start, bool towards = false);
  /// Dijkstra from `start` into `f` (its metres and directions), calling `settled(node, cost,
  /// bound)` for every node as its cost becomes final; it stops when that returns false. Returns
  /// the nodes settled. `whole`: every node of `f` written (-1: not reached), for a field that is
  /// kept; else only the nodes reached are (a search that stops early: its cost is the cells it
  /// reached, not the map's).
  /// With a `heuristic` (a consistent lower bound of the cost from a node on to the search's
  /// targets), A*: nodes come in order of cost plus heuristic, `bound`, and no way to a target
  /// through a node settled later costs less than the last bound. Without, bound is the cost.
  std::size_t search(Field& f, planner::GridGraph::Node start, bool towards,
                     const std::function<bool(planner::GridGraph::Node, planner::Cost, planner::Cost)>& settled,
                     bool whole = true, const std::function<planner::Cost(planner::GridGraph::Node)>& heuristic = {});
  /// Of the cells within the clearance of `around` that `f` reached, the one whose length plus
  /// the straight way to `around` is least: that length, and the cell in `at`; nullopt if none.
  std::optional<double> nearestReached(const Field& f, planner::Cell around, planner::Cell& at) const;
  /// The cells from `from` back to the search's start (`start`, when `f` was not given one),
  /// along the directions each was reached by.
  std::vector<planner::Cell> backTo(const Field& f, planner::GridGraph::Node from,
                                    std::optional<planner::GridGraph::Node> start = std::nullopt) const;
  bool knownPassable(planner::Cell c) const;
  int clearanceCells() const;

  mutable std::mutex mutex_;
  planner::OccupancyGrid known_;  ///< the inflated known map (placement)
  planner::OccupancyGrid grid_;   ///< known + sensed (path costs, the stream's grid)
  planner::CostOptions cost_;
  double clearance_m_;
  planner::GridGraph graph_;      ///< over grid_, kept in step with it
  std::uint64_t version_ = 0;
  std::size_t cached_fields_;
  std::list<Field> fields_;        ///< most recently used first
  std::vector<std::uint8_t> near_start_;  ///< cheapestTo's scratch: cells round a start (kept zero)
  /// search()'s scratch, kept between searches: the cost of each node reached, valid where its
  /// stamp is the search's generation (no array of the map's size to fill per search); the open
  /// list; cheapestTo's field, written only where reached.
  std::vector<planner::Cost> g_;
  std::vector<planner::Cost> h_;  ///< the heuristic of each node reached, where stamped (an A* search)
  std::vector<std::uint32_t> stamp_;
  std::uint32_t generation_ = 0;
  std::optional<planner::BucketQueue> open_;
  bool guided_ = true;  ///< see guideChoices()
  Field scratch_;
  std::uint64_t fields_computed_ = 0;
};

}  // namespace agv::server
