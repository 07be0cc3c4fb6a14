#include "agv/sim/site.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>

namespace agv::sim {

using namespace agv::devices::emulators;

std::optional<Device> parseDevice(std::string_view name) {
  if (name == "lms151") return Device::Lms151;
  if (name == "nav200") return Device::Nav200;
  if (name == "motor") return Device::Motor;
  return std::nullopt;
}

Site::Site(World world, SiteOptions options) : world_(std::move(world)), options_(std::move(options)) {}

Site::~Site() { stop(); }

const std::vector<VehicleEndpoints>& Site::start() {
  const std::size_t n = world_.vehicles().size();
  const std::string host = options_.bind_address;
  for (std::size_t i = 0; i < n; ++i) {
    const int base = options_.base_port > 0 ? options_.base_port + 3 * static_cast<int>(i) : 0;
    const auto port = [base](int offset) { return base > 0 ? base + offset : 0; };
    Lms151EmulatorConfig lc = options_.lms151;
    lc.bind_address = host;
    lc.port = port(0);
    lc.triggered = options_.lockstep;
    // Real scanners turn out of step with one another; emulators started together would scan
    // together, and every vehicle loop (each runs on its scans) would wake in the same instant.
    // Spread them over the period (a golden-ratio sequence: even for any number of vehicles).
    lc.phase = std::fmod(static_cast<double>(i) * 0.6180339887498949, 1.0);
    lc.max_range_m = world_.vehicles()[i].params.scanner_range_m;
    lms_.push_back(std::make_unique<Lms151Emulator>(lc, [this, i](const ScanRequest& r, std::vector<float>& ranges,
                                                                  std::vector<float>&) {
      std::shared_lock lock(mutex_);
      const World& world = world_;
      const SimPose s = world.scannerPose(i);
      const double range = world.vehicles()[i].params.scanner_range_m;
      for (std::size_t k = 0; k < r.beams; ++k) {
        const double a = s.theta + r.angle_min_rad + static_cast<double>(k) * r.angle_increment_rad;
        ranges[k] = static_cast<float>(world.raycast({s.x, s.y}, a, range, i));
      }
    }));
    Nav200EmulatorConfig nc = options_.nav200;
    nc.seed = options_.nav200.seed + i;
    nav_.push_back(std::make_unique<Nav200Emulator>(nc, [this, i](double) {
      std::shared_lock lock(mutex_);
      const World& world = world_;
      const SimPose p = world.vehicles()[i].pose;
      return PoseSample{p.x, p.y, p.theta, world.visibleReflectors({p.x, p.y}, options_.reflector_range_m, i)};
    }));
    MotorEmulatorConfig mc;
    mc.external_clock = options_.lockstep;
    motor_.push_back(std::make_unique<MotorEmulator>(mc));
    // The motor board's wheels move the vehicle: each emulator step integrates its kinematics.
    motor_.back()->onStep([this, i](double left_rpm, double right_rpm, double dt) {
      std::lock_guard lock(mutex_);
      world_.driveVehicle(i, left_rpm, right_rpm, dt);
    });
    VehicleEndpoints e;
    e.lms151 = "tcp://" + host + ":" + std::to_string(lms_.back()->start());
    e.nav200 = "tcp://" + host + ":" + std::to_string(nav_.back()->startTcp(host, port(1)));
    e.motor = "tcp://" + host + ":" + std::to_string(motor_.back()->startTcp(host, port(2)));
    endpoints_.push_back(e);
    if (options_.lockstep) {  // fault durations in the world's time, so that they replay alike
      const auto clock = [this] { return lockstep_time_s_.load(); };
      lms_.back()->setFaultClock(clock);
      nav_.back()->setFaultClock(clock);
      motor_.back()->setFaultClock(clock);
    }
  }
  if (options_.lockstep) return endpoints_;
  const auto period = std::max<std::chrono::steady_clock::duration>(  // at most 1 kHz
      std::chrono::milliseconds(1), std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                                        std::chrono::duration<double>(options_.step_s)));
  stepper_ = devices::io::Worker::periodic(
      "world stepper", period, [this, last = std::chrono::steady_clock::now()]() mutable {
        const auto now = std::chrono::steady_clock::now();
        const double dt = std::chrono::duration<double>(now - last).count();
        last = now;
        std::lock_guard lock(mutex_);
        world_.stepObstacles(dt);  // vehicles are moved by their motor emulators
        countContacts();
      });
  return endpoints_;
}

void Site::advance(double dt_s) {
  const double step = options_.step_s > 0 ? options_.step_s : dt_s;
  for (double done = 0.0; done < dt_s - 1e-12; done += step) {
    const double dt = std::min(step, dt_s - done);
    for (auto& m : motor_) m->advance(dt);  // drives the vehicles through the world's lock
    std::lock_guard lock(mutex_);
    world_.stepObstacles(dt);
    countContacts();
    lockstep_time_s_ = world_.time();
  }
}

std::vector<bool> Site::triggerScans() {
  const double t = time();
  std::vector<bool> sent;
  for (auto& l : lms_) sent.push_back(l->triggerScan(t));
  return sent;
}

void Site::inject(std::size_t vehicle, Device device, Fault fault, std::chrono::milliseconds duration) {
  switch (device) {
    case Device::Lms151: lms_.at(vehicle)->injectFault(fault, duration); break;
    case Device::Nav200: nav_.at(vehicle)->injectFault(fault, duration); break;
    case Device::Motor: motor_.at(vehicle)->injectFault(fault, duration); break;
  }
}

void Site::reseed(std::uint64_t seed) {
  for (std::size_t i = 0; i < nav_.size(); ++i) nav_[i]->reseed(seed + i);
}

void Site::overcurrent(std::size_t vehicle, std::chrono::milliseconds duration) {
  motor_.at(vehicle)->holdDeviceFault(true, 1u << 2, duration);  // bit 2: over-current
}

void Site::countContacts() {
  const std::size_t n = world_.vehicles().size();
  contacts_.resize(n);
  touching_.resize(n, World::Contact::None);
  for (std::size_t i = 0; i < n; ++i) {
    const World::Contact c = world_.contact(i);
    if (c != World::Contact::None && touching_[i] == World::Contact::None) {
      ContactCounts& k = contacts_[i];
      if (c == World::Contact::Static) ++k.static_objects;
      if (c == World::Contact::Moving) ++k.people;
      if (c == World::Contact::Vehicle) ++k.vehicles;
      const SimVehicle& v = world_.vehicles()[i];
      if (std::abs(v.left_rpm) + std::abs(v.right_rpm) > 1.0) ++k.while_driving;
    }
    touching_[i] = c;
  }
}

ContactCounts Site::contacts(std::size_t vehicle) {
  std::lock_guard lock(mutex_);
  return vehicle < contacts_.size() ? contacts_[vehicle] : ContactCounts{};
}

double Site::time() {
  std::lock_guard lock(mutex_);
  return world_.time();
}

void Site::stop() {
  stepper_.stop();
  for (auto& e : lms_) e->stop();
  for (auto& e : nav_) e->stop();
  for (auto& e : motor_) e->stop();
}

}  // namespace agv::sim
