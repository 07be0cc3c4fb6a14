# devices/: wire codecs (pure functions, no I/O), transports, drivers, emulators.
# agv_device_codecs depends on std only; drivers and emulators come in later steps.
agv_add_library(agv_device_codecs
  src/sick/lms151_protocol.cpp
  src/sick/lms_scan.cpp
  src/sick/sopas.cpp
  src/motor/motor_codec.cpp
  src/nav200/nav200_codec.cpp
)


# Transports and drivers (POSIX sockets and termios; no Asio).
agv_add_library(agv_devices
  src/motor/motor_driver.cpp
  src/nav200/nav200_driver.cpp
  src/io/endpoint.cpp
  src/io/memory_stream.cpp
  src/io/serial_stream.cpp
  src/io/tcp_stream.cpp
  src/io/worker.cpp
  src/link.cpp
  src/sick/lms151_driver.cpp
)
find_package(Threads REQUIRED)
target_link_libraries(agv_devices PUBLIC agv_device_codecs Threads::Threads)
target_link_libraries(agv_devices PRIVATE util)  # openpty
find_package(PkgConfig REQUIRED)
pkg_check_modules(MODBUS REQUIRED IMPORTED_TARGET libmodbus)
target_link_libraries(agv_devices PRIVATE PkgConfig::MODBUS)

if(AGV_BUILD_TOOLS)
  find_package(nlohmann_json 3 REQUIRED)
  # Reading the JSON packet captures of shared/data/sick (tools and tests only: the libraries
  # carry no JSON).
  add_library(agv_capture STATIC tools/capture_file.cpp)
  target_include_directories(agv_capture PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/tools)
  target_link_libraries(agv_capture PRIVATE nlohmann_json::nlohmann_json agv_warnings agv_options)

  find_package(CLI11 CONFIG REQUIRED)  # Debian libcli11-dev; header-only, used by agv_devtool.cpp alone
  add_executable(agv-devtool tools/agv_devtool.cpp)
  target_link_libraries(agv-devtool PRIVATE agv_devices agv_emulators agv_device_codecs agv_capture nlohmann_json::nlohmann_json
                                            agv_cli CLI11::CLI11
                                            agv_warnings agv_options)
endif()
add_subdirectory(emulators)
