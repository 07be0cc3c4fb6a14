# agv_server_net: the network layer, the only Boost.Beast code (three translation units: builds
# run on two cores), and the static files of the UI.
find_package(Boost 1.74 REQUIRED)
find_package(OpenSSL REQUIRED)
agv_add_library(agv_server_net
  src/listener.cpp
  src/http_session.cpp
  src/ws_session.cpp
  src/static_files.cpp
)
target_link_libraries(agv_server_net PUBLIC agv_server_api PRIVATE Boost::headers OpenSSL::SSL OpenSSL::Crypto)
# Asio and Beast inlined into these files trip GCC 12 (-Wnull-dereference in the scheduler,
# -Wmaybe-uninitialized in the parser under -O2 and sanitizers): false positives in their headers.
set_source_files_properties(src/listener.cpp src/http_session.cpp src/ws_session.cpp
                            PROPERTIES COMPILE_OPTIONS "-Wno-null-dereference;-Wno-maybe-uninitialized")
