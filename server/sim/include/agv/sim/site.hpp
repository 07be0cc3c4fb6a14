#pragma once

#include <atomic>
#include <memory>
#include <mutex>
#include <shared_mutex>
#include <optional>
#include <string_view>
#include <chrono>
#include <string>
#include <vector>

#include "agv/devices/emulators/lms151_emulator.hpp"
#include "agv/devices/emulators/motor_emulator.hpp"
#include "agv/devices/emulators/nav200_emulator.hpp"
#include "agv/devices/io/worker.hpp"
#include "agv/sim/world.hpp"

namespace agv::sim {

/// Where one vehicle's emulated devices listen.
struct VehicleEndpoints {
  std::string lms151;  ///< tcp://127.0.0.1:PORT
  std::string nav200;  ///< tcp://127.0.0.1:PORT (serial-over-TCP)
  std::string motor;   ///< tcp://127.0.0.1:PORT (Modbus TCP)
};

/// A vehicle's device, as the fault API names it: "lms151", "nav200", "motor".
enum class Device { Lms151, Nav200, Motor };
std::optional<Device> parseDevice(std::string_view name);

struct SiteOptions {
  std::string bind_address = "127.0.0.1";
  /// Ports of the emulators: vehicle i gets base_port + 3 i (LMS151), + 1 (NAV200), + 2 (motor
  /// board); 0 = any free ports.
  int base_port = 0;
  double step_s = 0.01;  ///< world step of the moving obstacles (and of the wheels in lockstep)
  /// false: the world runs on the wall clock (a thread steps it; scans stream at 25 Hz).
  /// true: nothing moves until advance() is called and scans go out on triggerScans(): a fixed-step
  /// clock that a loop drives as fast as it can, deterministic for a given seed.
  bool lockstep = false;
  double reflector_range_m = 30.0;
  devices::emulators::Nav200EmulatorConfig nav200;
  devices::emulators::Lms151EmulatorConfig lms151;
};

/// Contacts of a vehicle's footprint with the world, each counted once as it begins.
struct ContactCounts {
  std::uint64_t static_objects = 0;  ///< walls, machines, boxes
  std::uint64_t people = 0;          ///< moving obstacles
  std::uint64_t vehicles = 0;
  std::uint64_t while_driving = 0;   ///< of all those, begun while the wheels turned
};

/// A simulated site in real time: the world plus, for every vehicle, an LMS151 emulator whose
/// scans are ray cast in the world, a NAV200 emulator reporting the vehicle's true pose (with the
/// emulator's noise) and the reflectors it sees, and a motor board emulator whose wheel speeds
/// move the vehicle. A thread steps the moving obstacles. The world is shared under a mutex.
class Site {
 public:
  Site(World world, SiteOptions options = {});
  ~Site();
  Site(const Site&) = delete;
  Site& operator=(const Site&) = delete;

  /// Starts the world thread and every emulator; returns the endpoints per vehicle.
  const std::vector<VehicleEndpoints>& start();
  void stop();

  /// Lockstep only: advances the world by `dt_s` in steps of step_s (wheels, then obstacles).
  void advance(double dt_s);
  /// Lockstep only: every scanner takes one scan of the world as it is now. Says per vehicle
  /// whether its scan goes out (a silent or switched-off scanner sends none).
  std::vector<bool> triggerScans();
  /// Starts a device fault for `duration` of the site's time (the world's in lockstep).
  void inject(std::size_t vehicle, Device device, devices::emulators::Fault fault, std::chrono::milliseconds duration);
  /// An over-current of the left motor whose cause lasts `duration`: the board reports the
  /// fault bit and stops that wheel; a ClearAlarm clears it only once the cause is gone.
  void overcurrent(std::size_t vehicle, std::chrono::milliseconds duration);
  /// Lockstep: restarts the emulators' noise from `seed` (call when the measured run begins).
  void reseed(std::uint64_t seed);
  /// The world's time in seconds.
  double time();
  /// The contacts of vehicle `vehicle` so far (checked at every world step).
  ContactCounts contacts(std::size_t vehicle);

  /// Runs `fn(World&)` under the world's lock (to read ground truth or add obstacles live).
  template <typename Fn>
  auto withWorld(Fn fn) {
    std::lock_guard lock(mutex_);
    return fn(world_);
  }
  devices::emulators::Lms151Emulator& lms151(std::size_t vehicle) { return *lms_[vehicle]; }
  devices::emulators::Nav200Emulator& nav200(std::size_t vehicle) { return *nav_[vehicle]; }
  devices::emulators::MotorEmulator& motor(std::size_t vehicle) { return *motor_[vehicle]; }
  const std::vector<VehicleEndpoints>& endpoints() const { return endpoints_; }

 private:
  World world_;
  SiteOptions options_;
  /// The world's lock: scans and fixes read it side by side (shared), everything else holds it alone.
  std::shared_mutex mutex_;
  std::vector<std::unique_ptr<devices::emulators::Lms151Emulator>> lms_;
  std::vector<std::unique_ptr<devices::emulators::Nav200Emulator>> nav_;
  std::vector<std::unique_ptr<devices::emulators::MotorEmulator>> motor_;
  std::vector<VehicleEndpoints> endpoints_;
  std::atomic<double> lockstep_time_s_{0.0};  ///< the world's time, readable without its lock
  void countContacts();  ///< under mutex_
  std::vector<ContactCounts> contacts_;
  std::vector<World::Contact> touching_;
  devices::io::Worker stepper_;  ///< steps the moving obstacles on the wall clock; last, so it stops first
};

}  // namespace agv::sim
