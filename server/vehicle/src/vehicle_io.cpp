#include "agv/vehicle/vehicle_io.hpp"

#include <utility>

namespace agv::server {

using Clock = std::chrono::steady_clock;
using std::chrono::milliseconds;

namespace {

/// The motor thread's cycle: feedback read this often, a new command written at once.
constexpr milliseconds kMotorCycle{20};
/// No new command from the loop for this long: the loop went quiet, the wheels get zero.
constexpr milliseconds kCommandTimeout{100};

template <typename Driver>
LinkReport report(const Driver& d) {
  return {d.state(), d.lastError()};
}

}  // namespace

VehicleIo::VehicleIo(devices::sick::Lms151Config lms151, devices::nav200::Nav200Config nav200,
                     devices::motor::MotorConfig motor, bool threaded)
    : lms_(std::move(lms151)), nav_(std::move(nav200)), motor_(std::move(motor)), threaded_(threaded) {
  if (!threaded_) return;
  laser_worker_ = devices::io::Worker("lms151 io", [this](std::stop_token stop) { runLaser(stop); });
  positioning_worker_ = devices::io::Worker("nav200 io", [this](std::stop_token stop) { runPositioning(stop); });
  motor_worker_ = devices::io::Worker("motor io", [this](std::stop_token stop) {
    try {
      runMotor(stop);
    } catch (...) {  // the worker logs and counts it; the wheels must not keep the last command
      try {
        motor_.setWheelSpeeds(0.0, 0.0);
      } catch (...) {  // the first exception is the one reported
      }
      throw;
    }
  });
}

VehicleIo::~VehicleIo() { shutdown(); }

void VehicleIo::runLaser(const std::stop_token& stop) {
  std::unique_lock lock(mutex_);
  while (!stop.stop_requested()) {
    lock.unlock();
    auto scan = lms_.poll(milliseconds(100));
    const LinkReport link = report(lms_);
    lock.lock();
    lms_link_ = link;
    if (scan) {
      scan_ = std::move(scan);
      scan_ready_.notify_all();
    }
  }
}

void VehicleIo::runPositioning(const std::stop_token& stop) {
  std::unique_lock lock(mutex_);
  while (!stop.stop_requested()) {
    nav_.setVehicleSpeed(vx_, 0.0, omega_);
    lock.unlock();
    auto fix = nav_.poll(milliseconds(50));
    const LinkReport link = report(nav_);
    lock.lock();
    nav_link_ = link;
    if (fix) fix_ = std::move(fix);
  }
}

void VehicleIo::runMotor(const std::stop_token& stop) {
  std::unique_lock lock(mutex_);
  auto next_read = Clock::now();
  bool quiet_stop_sent = false;
  while (!stop.stop_requested()) {
    motor_wake_.wait_until(lock, stop, next_read,
                           [this] { return wheel_command_ || clear_alarm_requests_ != clear_alarm_done_; });
    if (stop.stop_requested()) break;
    const auto now = Clock::now();
    std::optional<std::pair<double, double>> cmd = std::exchange(wheel_command_, std::nullopt);
    if (cmd) quiet_stop_sent = false;
    if (!cmd && !quiet_stop_sent && last_command_ != Clock::time_point{} && now - last_command_ > kCommandTimeout) {
      cmd = std::pair{0.0, 0.0};  // the loop went quiet: never keep driving on an old command
      quiet_stop_sent = true;
    }
    const bool clear = clear_alarm_requests_ != clear_alarm_done_;
    const int clear_id = clear_alarm_requests_;
    lock.unlock();
    std::optional<devices::motor::MotorState> cleared;
    if (clear && motor_.clearAlarm() && motor_.enable()) cleared = motor_.poll();
    if (cmd) motor_.setWheelSpeeds(cmd->first, cmd->second);
    std::optional<devices::motor::MotorState> fb;
    if (Clock::now() >= next_read || cmd) fb = motor_.poll();
    const LinkReport link = report(motor_);
    lock.lock();
    motor_link_ = link;
    if (fb) {
      feedback_ = std::move(fb);
      next_read = Clock::now() + kMotorCycle;
    } else if (Clock::now() >= next_read) {
      next_read = Clock::now() + kMotorCycle;
    }
    if (clear) {
      // A reading taken before the reset still shows the fault: the loop must not take it after
      // the reset and latch the fault again. The reading of the reset itself replaces it.
      if (!fb && cleared) feedback_ = cleared;
      clear_alarm_done_ = clear_id;
      clear_alarm_result_ = cleared;
      alarm_cleared_.notify_all();
    }
  }
}

std::optional<devices::sick::LaserScan> VehicleIo::nextScan(milliseconds wait) {
  if (!threaded_) {
    auto scan = lms_.poll(wait);
    std::lock_guard lock(mutex_);
    lms_link_ = report(lms_);
    return scan;
  }
  std::unique_lock lock(mutex_);
  scan_ready_.wait_for(lock, wait, [this] { return stopping_ || scan_.has_value(); });
  return std::exchange(scan_, std::nullopt);
}

std::optional<devices::nav200::Nav200Pose> VehicleIo::takeFix(milliseconds wait) {
  if (!threaded_) {
    nav_.setVehicleSpeed(vx_, 0.0, omega_);
    auto fix = nav_.poll(wait);
    std::lock_guard lock(mutex_);
    nav_link_ = report(nav_);
    return fix;
  }
  std::lock_guard lock(mutex_);
  return std::exchange(fix_, std::nullopt);
}

void VehicleIo::setVehicleSpeed(double vx_m_s, double omega_rad_s) {
  std::lock_guard lock(mutex_);
  vx_ = vx_m_s;
  omega_ = omega_rad_s;
}

void VehicleIo::command(double left_m_s, double right_m_s) {
  if (!threaded_) {
    motor_.setWheelSpeeds(left_m_s, right_m_s);
    std::lock_guard lock(mutex_);
    motor_link_ = report(motor_);
    return;
  }
  std::lock_guard lock(mutex_);
  wheel_command_ = std::pair{left_m_s, right_m_s};
  last_command_ = Clock::now();
  motor_wake_.notify_all();
}

std::optional<devices::motor::MotorState> VehicleIo::takeFeedback() {
  if (!threaded_) {
    auto fb = motor_.poll();
    std::lock_guard lock(mutex_);
    motor_link_ = report(motor_);
    return fb;
  }
  std::lock_guard lock(mutex_);
  return std::exchange(feedback_, std::nullopt);
}

std::optional<devices::motor::MotorState> VehicleIo::clearMotorAlarm() {
  if (!threaded_) {
    if (!motor_.clearAlarm() || !motor_.enable()) return std::nullopt;
    return motor_.poll();
  }
  std::unique_lock lock(mutex_);
  const int id = ++clear_alarm_requests_;
  motor_wake_.notify_all();
  // Bounded: a silent board times out within the Modbus response timeout, a few times over.
  if (!alarm_cleared_.wait_for(lock, milliseconds(1000), [&] { return stopping_ || clear_alarm_done_ >= id; })) {
    return std::nullopt;
  }
  return clear_alarm_result_;
}

LinkReport VehicleIo::lms151() const {
  std::lock_guard lock(mutex_);
  return lms_link_;
}

LinkReport VehicleIo::nav200() const {
  std::lock_guard lock(mutex_);
  return nav_link_;
}

LinkReport VehicleIo::motor() const {
  std::lock_guard lock(mutex_);
  return motor_link_;
}

void VehicleIo::shutdown() {
  {
    std::lock_guard lock(mutex_);
    if (stopping_ && !laser_worker_.running()) return;
    stopping_ = true;
    scan_ready_.notify_all();
    alarm_cleared_.notify_all();
  }
  for (auto* w : {&laser_worker_, &positioning_worker_, &motor_worker_}) w->requestStop();  // all at once
  for (auto* w : {&laser_worker_, &positioning_worker_, &motor_worker_}) w->stop();
  motor_.shutdown();
  lms_.shutdown();
  nav_.shutdown();
}

}  // namespace agv::server
