#pragma once

#include <memory>
#include <utility>

#include "agv/devices/io/byte_stream.hpp"

namespace agv::devices::io {

/// Two connected in-memory streams (what one writes the other reads), thread-safe, for tests.
std::pair<std::unique_ptr<ByteStream>, std::unique_ptr<ByteStream>> makeMemoryPair();

}  // namespace agv::devices::io
