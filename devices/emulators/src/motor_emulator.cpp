#include "agv/devices/emulators/motor_emulator.hpp"

#include <arpa/inet.h>
#include <modbus/modbus.h>
#include <netinet/in.h>
#include <sys/select.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cmath>

#include "agv/devices/io/byte_stream.hpp"
#include "agv/devices/io/serial_stream.hpp"
#include "agv/devices/io/tcp_stream.hpp"
#include "agv/devices/motor/motor_codec.hpp"

namespace agv::devices::emulators {

using namespace agv::devices::motor;
using Clock = std::chrono::steady_clock;

namespace {

modbus_t* asCtx(void* p) { return static_cast<modbus_t*>(p); }
modbus_mapping_t* asMap(void* p) { return static_cast<modbus_mapping_t*>(p); }

std::uint16_t& regAt(modbus_mapping_t* m, std::uint16_t address) {
  return m->tab_registers[address - reg::kFirst];
}

std::uint16_t get16(const std::uint8_t* p) { return static_cast<std::uint16_t>((p[0] << 8) | p[1]); }

}  // namespace

MotorEmulator::MotorEmulator(MotorEmulatorConfig config) : config_(config) {}

MotorEmulator::~MotorEmulator() {
  stop();
  if (mapping_ != nullptr) modbus_mapping_free(asMap(mapping_));
}

namespace {

/// Garbage to the client, never a SIGPIPE for the process when it has gone: send() with
/// MSG_NOSIGNAL on a socket, write() on a serial line (a pty, where there is no such signal).
void writeJunk(int fd, const std::vector<std::uint8_t>& junk) {
  if (::send(fd, junk.data(), junk.size(), MSG_NOSIGNAL) < 0 && errno == ENOTSOCK) {
    [[maybe_unused]] const auto n = ::write(fd, junk.data(), junk.size());
  }
}

void* newMapping() {
  modbus_mapping_t* m = modbus_mapping_new_start_address(0, 0, 0, 0, reg::kFirst, reg::kLast - reg::kFirst + 1, 0, 0);
  if (m == nullptr) throw io::DeviceError("modbus emulator: " + std::string(modbus_strerror(errno)));
  regAt(m, reg::kMaxRpm) = 3000;
  regAt(m, reg::kAccelLeft) = regAt(m, reg::kAccelRight) = 500;
  regAt(m, reg::kDecelLeft) = regAt(m, reg::kDecelRight) = 500;
  return m;
}

}  // namespace

void MotorEmulator::onStep(std::function<void(double, double, double)> observer) {
  std::lock_guard lock(mutex_);
  observer_ = std::move(observer);
}

int MotorEmulator::startTcp(const std::string& bind_address, int port) {
  // The listening socket is ours (not modbus_tcp_listen's), so that a "disconnect" fault can close
  // it and open it again on the same port; libmodbus accepts on it.
  listener_ = std::make_unique<io::TcpListener>(bind_address, port);
  modbus_t* ctx = modbus_new_tcp(bind_address == "localhost" ? "127.0.0.1" : bind_address.c_str(), listener_->port());
  if (ctx == nullptr) throw io::DeviceError("modbus emulator: " + std::string(modbus_strerror(errno)));
  ctx_ = ctx;
  modbus_set_slave(ctx, config_.slave_id);
  if (mapping_ == nullptr) mapping_ = newMapping();
  worker_ = io::Worker("motor emulator", [this](std::stop_token stop) { run(stop, true, -1); });
  return listener_->port();
}

std::string MotorEmulator::startRtuPty() {
  std::string path;
  pty_master_ = io::openPtyMaster(path);
  // The RTU context never opens a device: libmodbus reads and writes the pty master directly.
  modbus_t* ctx = modbus_new_rtu("/dev/null", 115200, 'N', 8, 1);
  if (ctx == nullptr) throw io::DeviceError("modbus emulator: " + std::string(modbus_strerror(errno)));
  modbus_set_slave(ctx, config_.slave_id);
  modbus_set_socket(ctx, pty_master_);
  ctx_ = ctx;
  rtu_ = true;
  if (mapping_ == nullptr) mapping_ = newMapping();
  const int fd = pty_master_;
  worker_ = io::Worker("motor emulator", [this, fd](std::stop_token stop) { run(stop, false, fd); });
  return path;
}

void MotorEmulator::stop() {
  worker_.stop();
  if (ctx_ != nullptr) {
    if (!rtu_) modbus_close(asCtx(ctx_));  // an RTU context never opened a device of its own
    modbus_free(asCtx(ctx_));
    ctx_ = nullptr;
  }
  if (pty_master_ >= 0) {
    ::close(pty_master_);
    pty_master_ = -1;
  }
}

void MotorEmulator::injectFault(Fault fault, std::chrono::milliseconds duration) {
  schedule_.start(fault, duration);
  std::lock_guard lock(mutex_);
  faults_.emplace_back(fault, duration);
}

void MotorEmulator::setDeviceFault(bool left, std::uint16_t bits) {
  std::lock_guard lock(mutex_);
  pending_fault_bits_[left ? 0 : 1] = bits;
  pending_fault_set_[left ? 0 : 1] = true;
}

void MotorEmulator::holdDeviceFault(bool left, std::uint16_t bits, std::chrono::milliseconds duration) {
  const double until = schedule_.now() + std::chrono::duration<double>(duration).count();
  std::lock_guard lock(mutex_);
  const int side = left ? 0 : 1;
  held_fault_bits_[side] = bits;
  held_until_s_[side] = until;
  pending_fault_bits_[side] = bits;
  pending_fault_set_[side] = true;
}

void MotorEmulator::applyWrite(void* mapping, const std::uint8_t* q, int hl) {
  modbus_mapping_t* m = asMap(mapping);
  const std::uint8_t function = q[hl];
  if (function != 0x06 && function != 0x10) return;
  const std::uint16_t address = get16(q + hl + 1);
  const std::uint16_t count = function == 0x06 ? 1 : get16(q + hl + 3);
  const auto touches = [&](std::uint16_t r) { return r >= address && r < address + count; };
  if (touches(reg::kTargetRpmLeft) || touches(reg::kTargetRpmRight)) {
    last_command_s_ = now_s_;
    watchdog_tripped_ = false;
  }
  if (touches(reg::kControl)) {
    switch (static_cast<Control>(regAt(m, reg::kControl))) {
      case Control::Enable:
        if (!estop_) enabled_ = true;
        last_command_s_ = now_s_;
        break;
      case Control::Stop:
        enabled_ = false;
        break;
      case Control::EmergencyStop:
        estop_ = true;
        enabled_ = false;
        rpm_left_ = 0.0;
        rpm_right_ = 0.0;
        break;
      case Control::ClearAlarm:
        estop_ = false;
        watchdog_tripped_ = false;
        regAt(m, reg::kFaultLeft) = 0;
        regAt(m, reg::kFaultRight) = 0;
        break;
    }
  }
}

void MotorEmulator::step(void* mapping, double dt) {
  modbus_mapping_t* m = asMap(mapping);
  now_s_ += dt;
  {
    std::lock_guard lock(mutex_);
    const double t = schedule_.now();
    for (int side = 0; side < 2; ++side) {
      std::uint16_t& r = regAt(m, side == 0 ? reg::kFaultLeft : reg::kFaultRight);
      if (t < held_until_s_[side]) r |= held_fault_bits_[side];  // the cause still stands
      if (!pending_fault_set_[side]) continue;
      r = pending_fault_bits_[side];
      pending_fault_set_[side] = false;
    }
  }
  const std::uint16_t watchdog_ms = regAt(m, reg::kWatchdogMs);
  if (enabled_ && watchdog_ms > 0 && !watchdog_tripped_ &&
      now_s_ - last_command_s_ > watchdog_ms / 1000.0) {
    watchdog_tripped_ = true;  // the host went quiet: stop the wheels
    regAt(m, reg::kTargetRpmLeft) = 0;
    regAt(m, reg::kTargetRpmRight) = 0;
  }
  target_left_ = static_cast<std::int16_t>(regAt(m, reg::kTargetRpmLeft));
  target_right_ = static_cast<std::int16_t>(regAt(m, reg::kTargetRpmRight));
  const bool velocity_mode = regAt(m, reg::kOperatingMode) == kVelocityMode;
  const auto drive = [&](std::atomic<double>& rpm, std::int16_t target, std::uint16_t fault, std::uint16_t accel_reg,
                         std::uint16_t decel_reg) {
    const bool can_move = enabled_ && !estop_ && !watchdog_tripped_ && fault == 0 && velocity_mode;
    const double goal = can_move ? target : 0.0;
    const double current = rpm;
    const bool speeding_up = std::abs(goal) > std::abs(current);
    const std::uint16_t ramp_ms = std::max<std::uint16_t>(1, regAt(m, speeding_up ? accel_reg : decel_reg));
    const double max_change = config_.rpm_per_ramp_unit / ramp_ms * 1000.0 * dt;
    rpm = current + std::clamp(goal - current, -max_change, max_change);
  };
  drive(rpm_left_, target_left_, regAt(m, reg::kFaultLeft), reg::kAccelLeft, reg::kDecelLeft);
  drive(rpm_right_, target_right_, regAt(m, reg::kFaultRight), reg::kAccelRight, reg::kDecelRight);
  pos_left_ += rpm_left_ / 60.0 * config_.counts_per_rev * dt;
  pos_right_ += rpm_right_ / 60.0 * config_.counts_per_rev * dt;
  counts_left_ = static_cast<std::int32_t>(std::llround(pos_left_));
  counts_right_ = static_cast<std::int32_t>(std::llround(pos_right_));
  Feedback f;
  f.fault_left = regAt(m, reg::kFaultLeft);
  f.fault_right = regAt(m, reg::kFaultRight);
  f.counts_left = counts_left_;
  f.counts_right = counts_right_;
  f.speed_left_decirpm = static_cast<std::int16_t>(std::lround(rpm_left_ * 10.0));
  f.speed_right_decirpm = static_cast<std::int16_t>(std::lround(rpm_right_ * 10.0));
  encodeFeedback(f, &regAt(m, reg::kFaultLeft));
  regAt(m, reg::kStatus) = static_cast<std::uint16_t>((enabled_ ? kStatusEnabled : 0) |
                                                      (watchdog_tripped_ ? kStatusWatchdog : 0) |
                                                      (estop_ ? kStatusEmergencyStop : 0));
  regAt(m, reg::kMotorTemperature) = 35;
  std::function<void(double, double, double)> observer;
  {
    std::lock_guard lock(mutex_);
    observer = observer_;
  }
  if (observer) observer(rpm_left_, rpm_right_, dt);
}

void MotorEmulator::advance(double dt_s) {
  std::lock_guard lock(map_mutex_);
  if (mapping_ != nullptr) step(mapping_, dt_s);
}

void MotorEmulator::run(const std::stop_token& stop, bool tcp, int serial_fd) {
  modbus_t* ctx = asCtx(ctx_);
  modbus_mapping_t* mapping = asMap(mapping_);
  const int hl = modbus_get_header_length(ctx);
  std::uint8_t query[MODBUS_RTU_MAX_ADU_LENGTH > MODBUS_TCP_MAX_ADU_LENGTH ? MODBUS_RTU_MAX_ADU_LENGTH
                                                                           : MODBUS_TCP_MAX_ADU_LENGTH];
  int client = serial_fd;
  auto last_step = Clock::now();
  bool garble_next = false;
  std::uint64_t seed = 7;
  Clock::time_point next_junk{};
  const auto drop_client = [&] {
    if (tcp && client >= 0) {
      ::close(client);
      client = -1;
      modbus_set_socket(ctx, -1);  // so that modbus_close() later does not close a reused number
    }
  };
  while (!stop.stop_requested()) {
    const auto now = Clock::now();
    if (!config_.external_clock) {
      std::lock_guard lock(map_mutex_);
      step(mapping, std::chrono::duration<double>(now - last_step).count());
    }
    last_step = now;
    std::vector<std::pair<Fault, std::chrono::milliseconds>> faults;
    {
      std::lock_guard lock(mutex_);
      faults.swap(faults_);
    }
    for (const auto& [fault, duration] : faults) {
      if (fault == Fault::CloseConnection && !schedule_.down()) drop_client();  // once; a lasting one below
      if (fault == Fault::CorruptChecksum) garble_next = true;
      if (fault == Fault::Garbage && client >= 0) {
        const auto junk = EmulatorHost::garbage(11, seed);
        writeJunk(client, junk);
      }
    }
    // Switched off: the connection dropped and connecting refused until the fault ends.
    if (tcp) {
      if (schedule_.down()) {
        listener_->suspend();  // refuse before the master sees the close and retries
        drop_client();
      } else if (listener_->fd() < 0) {
        try {
          listener_->resume();
        } catch (const io::DeviceError&) {  // the port is taken meanwhile: try again shortly
        }
      }
    }
    if (schedule_.garbling() && client >= 0 && now >= next_junk) {
      const auto junk = EmulatorHost::garbage(11, seed);
      writeJunk(client, junk);
      next_junk = now + std::chrono::milliseconds(20);
    }
    const int listen_fd = tcp ? listener_->fd() : -1;
    fd_set readable;
    FD_ZERO(&readable);
    int max_fd = -1;
    if (listen_fd >= 0) {
      FD_SET(listen_fd, &readable);
      max_fd = listen_fd;
    }
    if (client >= 0) {
      FD_SET(client, &readable);
      max_fd = std::max(max_fd, client);
    }
    timeval tv{0, 5000};
    if (max_fd < 0) {
      io::sleepFor(stop, std::chrono::milliseconds(5));
      continue;
    }
    if (::select(max_fd + 1, &readable, nullptr, nullptr, &tv) <= 0) continue;
    if (listen_fd >= 0 && FD_ISSET(listen_fd, &readable)) {
      int server = listen_fd;
      const int accepted = modbus_tcp_accept(ctx, &server);
      if (accepted >= 0) {
        if (client >= 0 && client != accepted) ::close(client);  // one master at a time
        client = accepted;
      }
      continue;
    }
    if (client < 0 || !FD_ISSET(client, &readable)) continue;
    modbus_set_socket(ctx, client);
    const int rc = modbus_receive(ctx, query);
    if (rc < 0) {
      if (tcp) {  // the master closed the connection
        drop_client();
      } else {
        // RTU: a garbled frame, or no process has the line open yet (EIO); the line stays.
        modbus_flush(ctx);
        io::sleepFor(stop, std::chrono::milliseconds(5));
      }
      continue;
    }
    if (rc == 0) continue;  // RTU: addressed to another slave
    ++requests_;
    if (schedule_.stalled()) continue;  // silent: the request is neither answered nor applied
    if (garble_next || schedule_.corrupting()) {
      garble_next = false;
      const auto junk = EmulatorHost::garbage(static_cast<std::size_t>(hl + 4), seed);
      writeJunk(client, junk);
      continue;
    }
    const std::uint8_t function = query[hl];
    // Registers outside the map are refused by libmodbus with ILLEGAL_DATA_ADDRESS. The write
    // takes effect before a lockstep clock can step the wheels again.
    std::lock_guard lock(map_mutex_);
    modbus_reply(ctx, query, rc, mapping);
    if (function == 0x06 || function == 0x10) applyWrite(mapping, query, hl);
  }
  drop_client();
  if (listener_) listener_->close();
}

}  // namespace agv::devices::emulators
