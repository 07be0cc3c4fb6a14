// libFuzzer target: the NAV200 frame decoder, the stream framer and every reply decoder.
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <span>

#include "agv/devices/nav200/nav200_codec.hpp"

using namespace agv::devices::nav200;

namespace {

void decodeEverything(const Frame& f) {
  std::string error;
  if (const auto p = decodePose(f, error)) {
    if (decodePose(poseReply(*p), error) != p) std::abort();
  }
  decodeReflector(f, error);
  decodeVersion(f, error);
  decodeRadius(f, error);
  if (const auto e = decodeError(f)) (void)e->describe();
  const DecodeResult again = decodeFrame(encode(f));
  if (again.status != FrameStatus::Ok || !(again.frame == f)) std::abort();
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::span<const std::uint8_t> bytes(data, size);
  const DecodeResult r = decodeFrame(bytes);
  if (r.status == FrameStatus::Ok) decodeEverything(r.frame);
  Framer framer;
  for (std::size_t at = 0; at < size; at += 5) {
    framer.feed(bytes.subspan(at, std::min<std::size_t>(5, size - at)));
    while (auto f = framer.next()) decodeEverything(*f);
  }
  return 0;
}
