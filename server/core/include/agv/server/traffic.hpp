#pragma once

// Traffic control for a fleet on one grid: which vehicle may use which cells next.
//
// Every round the fleet hands in what each vehicle reported (pose, speed, the path it drives) and
// gets back, per vehicle, the cells it holds exclusively, how far along its path it may drive,
// whom it waits for, and whether it must give way. The rules, in the order they are applied:
//
//  1. Where a vehicle is, it is: the cells under its footprint (plus a margin) are its own, online
//     or not, moving or idle.
//  2. A moving vehicle needs room to brake: the cells swept along its path over its braking
//     distance are its own next (it cannot stop short of them).
//  3. Beyond that, vehicles claim along their paths in order of priority (mission priority, then
//     age), up to a look-ahead that covers the next decision point; a claim ends before the first
//     sample whose cells another holds. Claims come from reported progress, not a clock, so a
//     late vehicle keeps what it has not passed and a released cell is free for the next claimant.
//  4. Single-vehicle zones are one token: the first vehicle to claim a cell of the zone holds all
//     of it. Same-direction zones (one-lane aisles) are driven one way at a time: the first
//     vehicle to claim into one sets the way along it, and none may claim into it the other way
//     until it is empty of that way's vehicles.
//  5. One-way aisles are driven one way only: for a vehicle outside one its far mouth is a wall,
//     for a vehicle inside its near mouth (the vehicle's planner gets them as obstacles), so a
//     vehicle enters at the near end and leaves at the far one, and two never meet head-on in it.
//  6. A vehicle whose claim was cut short by another waits for it. The waits form a graph with
//     at most one edge out of each vehicle: following it ends at a vehicle that is driving (the
//     waiter waits), at an idle one (which yields, inheriting the waiter's priority, by moving to
//     a free cell off the waiter's way), or in a cycle (a deadlock, found at once): the vehicle of
//     lowest priority in the cycle yields, best by standing aside where the one waiting on it can
//     drive round it (passBy: that one's planner gets the place as obstacles), else in the same
//     way as an idle one.
//
// Pure and deterministic: no clock, no threads; the fleet calls it under its own lock.

#include <cstddef>
#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "agv/planner/localization.hpp"
#include "agv/planner/occupancy_grid.hpp"

namespace agv::server {

/// Exclusive ownership of grid cells by vehicles (by their index). Claims never overlap.
class ClaimTable {
 public:
  static constexpr std::uint32_t kNone = 0xffffffffu;
  ClaimTable() = default;
  ClaimTable(int width, int height);

  int width() const { return width_; }
  int height() const { return height_; }
  /// The owner of `index`, or kNone.
  std::uint32_t owner(std::size_t index) const { return owners_[index]; }
  /// Claims `index` for `vehicle`: true when it is now the vehicle's (free before, or its own).
  bool claim(std::size_t index, std::uint32_t vehicle);
  /// True when every cell of `cells` is free or `vehicle`'s; then claims them all. Otherwise
  /// claims nothing and, when `blocker` is given, says whose cell came first.
  bool claimAll(const std::vector<std::size_t>& cells, std::uint32_t vehicle, std::uint32_t* blocker = nullptr);
  /// Releases one cell of `vehicle` (no-op when another holds it).
  void release(std::size_t index, std::uint32_t vehicle);
  /// Releases every cell of `vehicle`.
  void releaseAll(std::uint32_t vehicle);
  void clear();
  /// The cells `vehicle` holds, in ascending order.
  std::vector<std::size_t> cellsOf(std::uint32_t vehicle) const;
  std::size_t claimed() const;

 private:
  int width_ = 0, height_ = 0;
  std::vector<std::uint32_t> owners_;
  std::vector<std::vector<std::size_t>> held_;  ///< per vehicle, unordered (may hold stale entries)
};

/// An axis-aligned rectangle of the site (metres), e.g. a single-vehicle zone.
struct TrafficZone {
  std::string name;
  double x0 = 0, y0 = 0, x1 = 0, y1 = 0;
};

/// A one-way aisle: the rectangle spans the aisle from wall to wall and (dx, dy) is the unit axis
/// it is driven along (+x, -x, +y or -y).
struct OneWayAisle {
  std::string name;
  double x0 = 0, y0 = 0, x1 = 0, y1 = 0;
  double dx = 1, dy = 0;
};

struct TrafficOptions {
  double margin_m = 0.35;        ///< around the footprint: two vehicles' claims keep 2 x this apart
  double max_decel_m_s2 = 0.8;   ///< the vehicles' braking
  double lookahead_m = 2.0;      ///< claimed beyond the braking distance (the next decision point)
  double sample_m = 0.1;         ///< footprints along the path, this far apart
  std::vector<TrafficZone> single_vehicle_zones;
  /// One-lane aisles driven one way at a time (openTCS's "same direction only" block): the first
  /// vehicle to claim into one (in order of priority) sets the way it is driven along its long
  /// axis; others may follow it in that way, none may claim into it the other way meanwhile, so
  /// two never meet head-on in it.
  std::vector<TrafficZone> same_direction_zones;
  std::vector<OneWayAisle> one_way_aisles;
  /// Deadlocks of two broken by passing (passBy) where the aisle allows; no vehicle of a cycle
  /// asked to make way for one making way for it, and no idle vehicle either. Off by default: it helps two meeting
  /// in a wide aisle, but on warehouse10 it completes fewer missions (docs/simulation.md).
  bool pass_by = false;
};

/// What one vehicle reported, as traffic control sees it.
struct TrafficInput {
  std::string id;
  planner::Pose2 pose;
  double speed_m_s = 0.0;
  double half_length_m = 0.4, half_width_m = 0.3;
  /// The path it drives (from its pose on), empty when it has none. Only driving vehicles claim
  /// along a path.
  std::vector<planner::Point2> path;
  bool driving = false;
  bool online = true;
  /// Settles conflicts: higher priority first, then lower `age` (older first). An idle vehicle
  /// has the lowest priority of all.
  std::int64_t priority = 0;
  std::int64_t age = 0;
  /// Vehicles (indices into the inputs) it tried to make way for lately and could not (the way
  /// aside ran out of time or led through them). In a deadlock with one of them, another of
  /// the cycle makes way instead, the one it failed for first of all.
  std::vector<std::size_t> failed_to_yield_to;
  /// It makes way for another already (a yield under way), and for whom (index into the inputs)
  /// when that one is on the site.
  bool yielding = false;
  std::optional<std::size_t> yielding_to;
};

enum class TrafficState { Free, Waiting, Yielding, Parking };
std::string_view toString(TrafficState s);

/// The verdict for one vehicle of a round.
struct TrafficDecision {
  std::vector<std::size_t> cells;  ///< the cells it holds (ascending grid indices)
  /// How far along its path (from its pose) its claim reaches; the path's length when the whole
  /// of it is claimed. 0 without a path.
  double claimed_ahead_m = 0.0;
  /// The point of its path it may drive to (its reference point), nullopt without a path.
  std::optional<planner::Point2> stop_at;
  bool whole_path = false;  ///< the claim reaches the end of its path
  /// Whose cell its claim stopped at (index into the inputs), if another's.
  std::optional<std::size_t> waiting_for;
  /// It must stop before the end of its path for another: its claim ends before the end of its
  /// path and within its braking distance plus the look-ahead.
  bool waiting = false;
  /// It must get out of the way of `yield_to` (an idle vehicle in a waiter's way, or the
  /// lowest-priority vehicle of a deadlock): `aside` is a free cell off the other's way (or, with
  /// `pass_cells`, one the other drives round), nullopt when none was found (it then waits).
  std::optional<std::size_t> yield_to;
  std::optional<planner::Point2> aside;
  /// The way to `aside` leads through others' cells (AsideWalk::Through): they make way in turn.
  bool aside_through = false;
  /// It makes way by standing aside where the other can drive past it (in an aisle wide enough
  /// for two): the heading to stand at there, and the cells the other's centre must keep off to
  /// pass with their claims apart (its planner gets them as obstacles). Unset and empty otherwise.
  std::optional<double> aside_theta;
  std::vector<std::size_t> pass_cells;
  /// It backs off for an idle vehicle boxed in behind it (`yield_to`, in a single-vehicle zone
  /// whose mouth it stands in), clear of that one's way out: that one has no path until it has
  /// backed off.
  bool way_out = false;
  bool in_deadlock = false;  ///< it is in a cycle of the wait-for graph
};

struct TrafficRound {
  std::vector<TrafficDecision> vehicles;  ///< in the order of the inputs
  /// Cycles of the wait-for graph found this round (each as the vehicles in it).
  std::vector<std::vector<std::size_t>> deadlocks;
};

/// The traffic control of one site: a claim table over its grid, settled anew every round.
class TrafficControl {
 public:
  /// `grid`: the site's inflated map (passable cells for sidings: cost below kInscribedCost).
  TrafficControl(planner::OccupancyGrid grid, TrafficOptions options = {});

  /// Settles one round from what the vehicles reported.
  TrafficRound settle(const std::vector<TrafficInput>& vehicles);
  /// The claim table as the last round left it.
  const ClaimTable& claims() const { return table_; }
  const planner::OccupancyGrid& grid() const { return grid_; }
  void setGrid(planner::OccupancyGrid grid);
  const TrafficOptions& options() const { return options_; }

  /// The cells a footprint (half length and width plus the margin) covers at `pose`.
  std::vector<std::size_t> footprintCells(const planner::Pose2& pose, double half_length_m, double half_width_m) const;
  /// The cells swept along `path` from its start over `length_m` (every sample_m).
  std::vector<std::size_t> sweptCells(const std::vector<planner::Point2>& path, double length_m, double half_length_m,
                                      double half_width_m) const;
  /// The cells a vehicle at `pose` may not drive into for the one-way aisles: of each aisle, the
  /// mouth it would enter against the direction (the far one from outside, the near one from
  /// inside). Ascending, without the cells under the vehicle's own footprint.
  std::vector<std::size_t> oneWayBarriers(const planner::Pose2& pose, double half_length_m, double half_width_m) const;
  /// The one-way aisle (index into the options) that `p` lies in, if any.
  std::optional<std::size_t> oneWayAisleAt(const planner::Point2& p) const;
  /// How the walk to a place aside may pass the others.
  enum class AsideWalk {
    Clear,    ///< keeping the vehicle's claim (half width plus the margin) off every cell another holds
    Squeeze,  ///< over cells no other holds (its centre gets through; its claim may wait on the way)
    Through,  ///< over others' cells too: those in its way aside are asked to make way in turn
  };
  /// A free cell centre for `vehicle` to stand at off `keep_clear` (cells), nearest to it by a
  /// breadth-first walk over passable cells as `walk` allows, nullopt when there is none within
  /// `max_cells` cells of walk. The place itself is held by no other.
  /// `accept`, when given, must also take the place (it is asked in the order of the walk).
  /// `making_way_for`, when given, is the vehicle it makes way for: no walk leads through what
  /// that one holds, not even Through (the yielder's planner keeps off it, and it does not move
  /// for the one making way for it). `route`, when given, gets the cells of the walk from where
  /// it stands to the place (both included).
  std::optional<planner::Point2> aside(const TrafficInput& vehicle, const std::vector<std::size_t>& keep_clear,
                                       std::uint32_t self, AsideWalk walk = AsideWalk::Clear, std::size_t max_cells = 4000,
                                       const std::function<bool(const planner::Point2&)>& accept = {},
                                       std::uint32_t making_way_for = ClaimTable::kNone,
                                       std::vector<std::size_t>* route = nullptr) const;
  /// A place for `vehicle` to stand at (heading as it does), near where it is and reached with
  /// its claim clear of others, such that `other` can drive round it to its way beyond: from
  /// where `other` stands, over passable cells no third vehicle holds, its centre keeping far
  /// enough off the place's footprint for their claims to stay apart. Tried before backing out
  /// of the way altogether, so that two meeting head-on in a wide aisle pass each other.
  struct Pass {
    planner::Point2 at;
    double theta = 0.0;
    std::vector<std::size_t> cells;  ///< where `other`'s centre may not go meanwhile (ascending)
  };
  std::optional<Pass> passBy(const TrafficInput& vehicle, std::uint32_t self, const TrafficInput& other,
                             std::uint32_t other_id, std::size_t max_cells = 600) const;
  /// `cells` grown by `radius_m`: every cell whose centre lies within that distance of one of
  /// them (ascending). Where a vehicle's centre may not go when its claim must keep off them.
  std::vector<std::size_t> grown(const std::vector<std::size_t>& cells, double radius_m) const;

 private:
  std::vector<std::size_t> zoneCellsOf(std::size_t index) const;

  planner::OccupancyGrid grid_;
  TrafficOptions options_;
  ClaimTable table_;
  std::vector<std::int32_t> zone_of_;  ///< per cell: the single-vehicle zone it belongs to, or -1
  std::vector<std::vector<std::size_t>> zone_cells_;
  std::vector<std::int32_t> lane_of_;  ///< per cell: the same-direction zone it belongs to, or -1
  std::vector<planner::Point2> lane_axis_;  ///< per same-direction zone: the unit vector of its long side
  struct Mouths {
    std::vector<std::size_t> entry, exit;  ///< the aisle's first and last row of cells along its direction
  };
  std::vector<Mouths> mouths_;  ///< per one-way aisle
};

}  // namespace agv::server
