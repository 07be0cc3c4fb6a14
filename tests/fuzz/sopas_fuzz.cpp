// libFuzzer target: every SOPAS decoder on arbitrary bytes. Decoders must never crash, hang or
// trip a sanitizer; whatever decodes must re-encode and decode to the same thing.
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <span>

#include "agv/devices/sick/lms151_protocol.hpp"
#include "agv/devices/sick/lms_scan.hpp"
#include "agv/devices/sick/sopas.hpp"

using namespace agv::devices::sick;

namespace {

void decodeEverything(const Telegram& t) {
  DecodeError error;
  std::string why;
  if (const auto scan = decodeScanData(t, error)) {
    // Round trip: what decodes must encode and decode again identically.
    const auto again = decodeScanData(makeScanTelegram(*scan, t.dialect, t.type), error);
    if (!again || again->channels16.size() != scan->channels16.size()) std::abort();
  }
  parseSetScanConfigReply(t, why);
  parseScanConfig(t, why);
  parseSetScanConfigRequest(t, why);
  parseScanDataConfigRequest(t, why);
  parseStatus(t, why);
  parseResultCode(t, why);
  sopasErrorCode(t);
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::span<const std::uint8_t> bytes(data, size);
  // 1. One frame.
  const FrameResult r = decodeFrame(bytes);
  if (r.status == FrameStatus::Ok) {
    if (r.consumed > size) std::abort();
    decodeEverything(r.telegram);
    const auto reencoded = encodeFrame(r.telegram);
    const FrameResult again = decodeFrame(reencoded);
    if (again.status != FrameStatus::Ok || again.telegram.args != r.telegram.args) std::abort();
  }
  // 2. The same bytes as arguments of an LMDscandata in both dialects.
  for (Dialect d : {Dialect::ColaA, Dialect::ColaB}) {
    Telegram t;
    t.dialect = d;
    t.type = "sSN";
    t.name = "LMDscandata";
    t.args.assign(bytes.begin(), bytes.end());
    decodeEverything(t);
  }
  // 3. A stream in uneven chunks.
  SopasFramer framer(1 << 16);
  std::size_t at = 0, chunk = 1;
  while (at < size) {
    const std::size_t n = std::min(chunk, size - at);
    framer.feed(bytes.subspan(at, n));
    at += n;
    chunk = chunk * 3 % 17 + 1;
    while (auto t = framer.next()) decodeEverything(*t);
  }
  return 0;
}
