#include "agv/devices/motor/motor_driver.hpp"

#include <modbus/modbus.h>

#include <cerrno>
#include <cstring>

#include "agv/devices/io/endpoint.hpp"
#include "agv/devices/io/tcp_stream.hpp"

namespace agv::devices::motor {

namespace {

using Clock = std::chrono::steady_clock;

modbus_t* asCtx(void* p) { return static_cast<modbus_t*>(p); }

std::string modbusError() { return modbus_strerror(errno); }

}  // namespace

MotorDriver::MotorDriver(MotorConfig config)
    : config_(std::move(config)), backoff_(config_.backoff_min, config_.backoff_max) {
  io::parseEndpoint(config_.endpoint);  // refuse a bad URI at construction, with its reason
}

MotorDriver::~MotorDriver() { shutdown(); }

void MotorDriver::fail(const std::string& why) {
  last_error_ = why;
  if (ctx_ != nullptr) {
    modbus_close(asCtx(ctx_));
    modbus_free(asCtx(ctx_));
    ctx_ = nullptr;
  }
  state_ = LinkState::Down;
  next_attempt_ = linkNow(config_.clock) + backoff_.next();
}

bool MotorDriver::ensureConnected() {
  if (ctx_ != nullptr) return true;
  if (linkNow(config_.clock) < next_attempt_) return false;
  state_ = LinkState::Connecting;
  const io::Endpoint e = io::parseEndpoint(config_.endpoint, io::SerialOptions{115200, io::Parity::None, 8, 1});
  modbus_t* ctx = nullptr;
  if (e.kind == io::Endpoint::Kind::Tcp) {
    ctx = modbus_new_tcp_pi(e.host.c_str(), std::to_string(e.port).c_str());
  } else {
    const char parity = e.serial.parity == io::Parity::None ? 'N' : e.serial.parity == io::Parity::Even ? 'E' : 'O';
    ctx = modbus_new_rtu(e.path.c_str(), e.serial.baud, parity, e.serial.data_bits, e.serial.stop_bits);
  }
  if (ctx == nullptr) {
    fail(config_.endpoint + ": cannot create a Modbus context: " + modbusError());
    return false;
  }
  ctx_ = ctx;
  const auto us = static_cast<std::uint32_t>(std::chrono::duration_cast<std::chrono::microseconds>(config_.response_timeout).count());
  modbus_set_response_timeout(ctx, us / 1000000, us % 1000000);
  modbus_set_slave(ctx, config_.slave_id);
  if (modbus_connect(ctx) != 0) {
    fail(config_.endpoint + ": cannot connect: " + modbusError());
    return false;
  }
  if (e.kind == io::Endpoint::Kind::Tcp && io::isConnectedToItself(modbus_get_socket(ctx))) {
    fail(config_.endpoint + ": cannot connect: " + std::strerror(ECONNREFUSED));
    return false;
  }
  ++connects_;
  // Start-up: velocity mode, acceleration and deceleration times, the watchdog, zero targets,
  // clear alarms, enable.
  const std::uint16_t ramps[4] = {config_.accel_ms, config_.accel_ms, config_.decel_ms, config_.decel_ms};
  const std::uint16_t zero[2] = {0, 0};
  if (modbus_write_register(ctx, reg::kOperatingMode, kVelocityMode) != 1 ||
      modbus_write_registers(ctx, reg::kAccelLeft, 4, ramps) != 4 ||
      modbus_write_register(ctx, reg::kWatchdogMs, config_.watchdog_ms) != 1 ||
      modbus_write_registers(ctx, reg::kTargetRpmLeft, 2, zero) != 2 ||
      modbus_write_register(ctx, reg::kControl, static_cast<std::uint16_t>(Control::ClearAlarm)) != 1 ||
      modbus_write_register(ctx, reg::kControl, static_cast<std::uint16_t>(Control::Enable)) != 1) {
    fail(config_.endpoint + ": start-up write failed: " + modbusError());
    return false;
  }
  state_ = LinkState::Up;
  backoff_.reset();
  have_origin_ = false;
  return true;
}

bool MotorDriver::setWheelSpeeds(double left_m_s, double right_m_s) {
  if (!ensureConnected()) return false;
  const std::int16_t left = rpmForSpeed(left_m_s, config_.geometry, config_.max_rpm);
  std::int16_t right = rpmForSpeed(right_m_s, config_.geometry, config_.max_rpm);
  if (config_.geometry.right_inverted) right = static_cast<std::int16_t>(-right);
  const std::uint16_t targets[2] = {static_cast<std::uint16_t>(left), static_cast<std::uint16_t>(right)};
  if (modbus_write_registers(asCtx(ctx_), reg::kTargetRpmLeft, 2, targets) != 2) {
    fail(config_.endpoint + ": writing target speeds failed: " + modbusError());
    return false;
  }
  return true;
}

std::optional<MotorState> MotorDriver::poll() {
  if (!ensureConnected()) return std::nullopt;
  std::uint16_t regs[8];
  std::uint16_t status = 0;
  if (modbus_read_registers(asCtx(ctx_), reg::kFaultLeft, 8, regs) != 8 ||
      modbus_read_registers(asCtx(ctx_), reg::kStatus, 1, &status) != 1) {
    fail(config_.endpoint + ": reading feedback failed: " + modbusError());
    return std::nullopt;
  }
  const Feedback f = decodeFeedback(regs);
  const double sign_right = config_.geometry.right_inverted ? -1.0 : 1.0;
  MotorState s;
  s.left_speed_m_s = speedForRpm(f.speed_left_decirpm / 10.0, config_.geometry);
  s.right_speed_m_s = sign_right * speedForRpm(f.speed_right_decirpm / 10.0, config_.geometry) + 0.0;  // no -0
  s.left_counts = f.counts_left;
  s.right_counts = static_cast<std::int32_t>(sign_right * f.counts_right);
  if (!have_origin_) {
    origin_left_ = s.left_counts;
    origin_right_ = s.right_counts;
    have_origin_ = true;
  }
  s.left_distance_m = distanceForCounts(static_cast<double>(s.left_counts) - origin_left_, config_.geometry);
  s.right_distance_m = distanceForCounts(static_cast<double>(s.right_counts) - origin_right_, config_.geometry);
  s.left_fault = f.fault_left;
  s.right_fault = f.fault_right;
  for (const auto& n : faultNames(f.fault_left)) s.faults.push_back("left: " + n);
  for (const auto& n : faultNames(f.fault_right)) s.faults.push_back("right: " + n);
  s.enabled = (status & kStatusEnabled) != 0;
  s.watchdog_tripped = (status & kStatusWatchdog) != 0;
  s.emergency_stop = (status & kStatusEmergencyStop) != 0;
  s.connection = connects_;
  s.received = Clock::now();
  return s;
}

bool MotorDriver::writeControl(Control c) {
  if (!ensureConnected()) return false;
  if (modbus_write_register(asCtx(ctx_), reg::kControl, static_cast<std::uint16_t>(c)) != 1) {
    fail(config_.endpoint + ": writing the control register failed: " + modbusError());
    return false;
  }
  return true;
}

bool MotorDriver::enable() { return writeControl(Control::Enable); }
bool MotorDriver::stop() { return writeControl(Control::Stop); }
bool MotorDriver::emergencyStop() { return writeControl(Control::EmergencyStop); }
bool MotorDriver::clearAlarm() { return writeControl(Control::ClearAlarm); }

void MotorDriver::shutdown() {
  if (ctx_ == nullptr) return;
  const std::uint16_t zero[2] = {0, 0};
  modbus_write_registers(asCtx(ctx_), reg::kTargetRpmLeft, 2, zero);
  modbus_write_register(asCtx(ctx_), reg::kControl, static_cast<std::uint16_t>(Control::Stop));
  modbus_close(asCtx(ctx_));
  modbus_free(asCtx(ctx_));
  ctx_ = nullptr;
  state_ = LinkState::Down;
}

}  // namespace agv::devices::motor
