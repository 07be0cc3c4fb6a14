#pragma once

#include <atomic>
#include <chrono>
#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <string>
#include <utility>
#include <vector>

#include "agv/devices/emulators/fault.hpp"
#include "agv/devices/io/tcp_stream.hpp"
#include "agv/devices/io/worker.hpp"

namespace agv::devices::emulators {

struct MotorEmulatorConfig {
  int slave_id = 1;
  double counts_per_rev = 4096.0;
  /// Acceleration time registers are taken as ms from 0 to 1000 r/min [UNVERIFIED vendor meaning].
  double rpm_per_ramp_unit = 1000.0;
  /// false: the serving thread steps the wheels on the wall clock. true: only advance() does (a
  /// lockstep simulation clock); the watchdog then counts that time too.
  bool external_clock = false;
};

/// The motor board as a Modbus slave (libmodbus) on TCP or on a pty as RTU, with the register map
/// of motor_codec.hpp and two simulated wheels: targets ramp with the acceleration times, encoder
/// counts integrate the speed, the command watchdog stops the wheels when the host goes quiet,
/// and faults can be set on demand (device faults in the fault registers, link faults on the wire).
class MotorEmulator {
 public:
  explicit MotorEmulator(MotorEmulatorConfig config = {});
  ~MotorEmulator();
  MotorEmulator(const MotorEmulator&) = delete;
  MotorEmulator& operator=(const MotorEmulator&) = delete;

  int startTcp(const std::string& bind_address = "127.0.0.1", int port = 0);
  /// Modbus RTU on a new pty; returns the path the driver opens.
  std::string startRtuPty();
  void stop();

  /// Link faults (CloseConnection on TCP, Stall, Garbage, CorruptChecksum = a garbled reply).
  void injectFault(Fault fault, std::chrono::milliseconds duration = std::chrono::milliseconds(0));
  /// The clock fault durations are counted on (the world's time in lockstep).
  void setFaultClock(FaultSchedule::Clock clock) { schedule_.setClock(std::move(clock)); }
  /// Device faults: the bits of 0x20A5 (left) or 0x20A6 (right); they stop that wheel until cleared.
  void setDeviceFault(bool left, std::uint16_t bits);
  /// A device fault whose cause lasts `duration` (on the fault clock): the bits come back after a
  /// ClearAlarm until then, and stay latched after it until the next ClearAlarm.
  void holdDeviceFault(bool left, std::uint16_t bits, std::chrono::milliseconds duration);

  double actualRpmLeft() const { return rpm_left_; }
  double actualRpmRight() const { return rpm_right_; }
  std::int32_t countsLeft() const { return counts_left_; }
  std::int32_t countsRight() const { return counts_right_; }
  std::int16_t targetRpmLeft() const { return target_left_; }
  std::int16_t targetRpmRight() const { return target_right_; }
  bool enabled() const { return enabled_; }
  bool watchdogTripped() const { return watchdog_tripped_; }
  std::uint64_t requests() const { return requests_; }

  /// Called from the emulator thread after each simulation step with the wheel speeds (r/min, as
  /// the motors turn: the right one mirrored) and the step length; the simulated world hooks here.
  void onStep(std::function<void(double left_rpm, double right_rpm, double dt_s)> observer);
  /// With `external_clock`: moves the wheels by `dt_s` of simulated time (from the caller's
  /// thread; requests being served finish first, so a command answered is a command applied).
  void advance(double dt_s);

 private:
  void run(const std::stop_token& stop, bool tcp, int serial_fd);
  void step(void* mapping, double dt_s);
  void applyWrite(void* mapping, const std::uint8_t* query, int header_length);

  MotorEmulatorConfig config_;
  std::unique_ptr<io::TcpListener> listener_;
  FaultSchedule schedule_;
  void* ctx_ = nullptr;
  void* mapping_ = nullptr;  ///< modbus_mapping_t*, guarded by map_mutex_
  std::mutex map_mutex_;
  int pty_master_ = -1;
  bool rtu_ = false;
  std::mutex mutex_;
  std::vector<std::pair<Fault, std::chrono::milliseconds>> faults_;
  std::uint16_t pending_fault_bits_[2] = {0, 0};
  bool pending_fault_set_[2] = {false, false};
  std::uint16_t held_fault_bits_[2] = {0, 0};
  double held_until_s_[2] = {-1.0, -1.0};
  std::function<void(double, double, double)> observer_;

  std::atomic<double> rpm_left_{0}, rpm_right_{0};
  std::atomic<std::int32_t> counts_left_{0}, counts_right_{0};
  std::atomic<std::int16_t> target_left_{0}, target_right_{0};
  std::atomic<bool> enabled_{false}, watchdog_tripped_{false}, estop_{false};
  std::atomic<std::uint64_t> requests_{0};
  double pos_left_ = 0.0, pos_right_ = 0.0;  ///< fractional counts
  double now_s_ = 0.0;           ///< the emulator's time: the sum of its steps
  double last_command_s_ = 0.0;  ///< when the wheels were last commanded, on that time
  io::Worker worker_;            ///< serves the master; last, so it stops before the state it uses goes
};

}  // namespace agv::devices::emulators
