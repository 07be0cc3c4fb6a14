# agv_emulators: the emulator host, link faults and the three device emulators (LMS151, NAV200,
# motor board). The simulator and the device tests link it; a real agvd does not.
agv_add_library(agv_emulators
  src/fault.cpp
  src/lms151_emulator.cpp
  src/motor_emulator.cpp
  src/nav200_emulator.cpp
)
target_link_libraries(agv_emulators PUBLIC agv_devices agv_device_codecs)
find_package(PkgConfig REQUIRED)
pkg_check_modules(MODBUS REQUIRED IMPORTED_TARGET libmodbus)
target_link_libraries(agv_emulators PRIVATE PkgConfig::MODBUS)
