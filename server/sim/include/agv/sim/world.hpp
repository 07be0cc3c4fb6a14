#pragma once

#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "agv/planner/occupancy_grid.hpp"

namespace agv::sim {

using planner::OccupancyGrid;
using planner::Point2;

/// A pose in the world frame: metres, radians counter-clockwise from +x.
struct SimPose {
  double x = 0.0;
  double y = 0.0;
  double theta = 0.0;
};

/// An obstacle that is not on the vehicles' maps: a box (static) or a disc moving along a loop of
/// waypoints at a constant speed (people, forklifts).
struct HiddenBox {
  Point2 min;
  Point2 max;
};

struct MovingObstacle {
  double radius_m = 0.3;
  double speed_m_s = 0.8;
  std::vector<Point2> waypoints;  ///< a closed loop, driven in order
  // State:
  Point2 position{};
  std::size_t next = 1;
};

/// A differential-drive vehicle: footprint (a rectangle around the axle centre), wheels, limits.
struct VehicleParams {
  double length_m = 0.8;
  double width_m = 0.6;
  double wheel_base_m = 0.5;
  double wheel_radius_m = 0.1;
  double gear_ratio = 10.0;
  double scanner_x_m = 0.3;  ///< the LMS151 on the vehicle's centre line, this far ahead
  double scanner_range_m = 20.0;
};

struct SimVehicle {
  std::string name;
  VehicleParams params;
  SimPose pose;
  double left_rpm = 0.0;   ///< motor speeds as the board turns them
  double right_rpm = 0.0;  ///< (the right motor mirrored: negative = forward)
  double distance_m = 0.0;
  /// The forward speed the wheels give (m/s).
  double forwardSpeed() const;
};

/// The ground truth of the simulated site: a fine occupancy grid (for example 5 cm cells) with the
/// hidden static boxes burnt in, moving discs, NAV200 reflectors and the vehicles. Sensors are
/// computed from it (ray casting for the LMS151, visible reflectors for the NAV200); vehicles move
/// by their wheel speeds. Deterministic; not thread-safe (the site wraps it in a mutex).
class World {
 public:
  explicit World(OccupancyGrid truth);

  void addBox(const HiddenBox& box);
  /// A new truth grid (an activated map): the hidden boxes and moving obstacles go; vehicles and
  /// reflectors stay where they are.
  void replaceTruth(OccupancyGrid truth);
  void addMovingObstacle(MovingObstacle obstacle);
  void addReflector(Point2 p) { reflectors_.push_back(p); }
  std::size_t addVehicle(SimVehicle v);

  /// Advances time: moving obstacles along their loops, vehicles by their wheel speeds.
  void step(double dt_s);
  /// Moves only the moving obstacles (and the clock).
  void stepObstacles(double dt_s);
  /// Moves vehicle `i` for `dt_s` with its motors at these speeds (r/min, the right one mirrored).
  void driveVehicle(std::size_t i, double left_rpm, double right_rpm, double dt_s);
  double time() const { return time_s_; }

  /// Distance from `from` along `angle_rad` to the first obstacle (truth grid, moving discs, other
  /// vehicles), or +infinity within `max_range_m`. `ignore_vehicle` is the scanning vehicle itself.
  double raycast(Point2 from, double angle_rad, double max_range_m,
                 std::optional<std::size_t> ignore_vehicle = std::nullopt) const;
  /// Reflectors within `range_m` in line of sight of `from` (vehicle `ignore_vehicle`, the one
  /// carrying the NAV200, does not hide them).
  int visibleReflectors(Point2 from, double range_m,
                        std::optional<std::size_t> ignore_vehicle = std::nullopt) const;
  /// Whether vehicle `i`'s footprint overlaps an obstacle, a moving disc or another vehicle.
  bool collides(std::size_t i) const;
  /// What vehicle `i`'s footprint overlaps, if anything (the first found).
  enum class Contact { None, Static, Moving, Vehicle };
  Contact contact(std::size_t i) const;
  /// The scanner position of vehicle `i` in the world.
  SimPose scannerPose(std::size_t i) const;

  const OccupancyGrid& truth() const { return truth_; }
  std::vector<SimVehicle>& vehicles() { return vehicles_; }
  const std::vector<SimVehicle>& vehicles() const { return vehicles_; }
  const std::vector<MovingObstacle>& movingObstacles() const { return moving_; }
  const std::vector<HiddenBox>& boxes() const { return boxes_; }
  const std::vector<Point2>& reflectors() const { return reflectors_; }

 private:
  /// Blocks of kBlock x kBlock truth cells: whether any cell in it stops a ray. A ray crosses an
  /// empty block in one step instead of cell by cell (most of a site is open floor).
  static constexpr int kBlock = 8;
  void markBlocks(int x0, int y0, int x1, int y1);
  bool blockEmpty(int cx, int cy) const { return !blocked_[static_cast<std::size_t>((cy / kBlock) * blocks_x_ + cx / kBlock)]; }

  OccupancyGrid truth_;
  int blocks_x_ = 0;
  std::vector<char> blocked_;
  std::vector<HiddenBox> boxes_;
  std::vector<MovingObstacle> moving_;
  std::vector<Point2> reflectors_;
  std::vector<SimVehicle> vehicles_;
  double time_s_ = 0.0;
};

/// Corners of a vehicle's footprint in the world, counter-clockwise.
std::array<Point2, 4> footprint(const SimVehicle& v);

}  // namespace agv::sim
