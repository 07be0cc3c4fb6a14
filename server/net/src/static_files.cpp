#include "agv/server/static_files.hpp"

#include <system_error>
#include <vector>

namespace agv::server {

namespace {

int hexValue(char c) {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  return -1;
}

/// Percent-decodes once; nothing for a malformed escape.
std::optional<std::string> percentDecode(std::string_view s) {
  std::string out;
  out.reserve(s.size());
  for (std::size_t i = 0; i < s.size(); ++i) {
    if (s[i] != '%') {
      out += s[i];
      continue;
    }
    if (i + 2 >= s.size()) return std::nullopt;
    const int hi = hexValue(s[i + 1]);
    const int lo = hexValue(s[i + 2]);
    if (hi < 0 || lo < 0) return std::nullopt;
    out += static_cast<char>(hi * 16 + lo);
    i += 2;
  }
  return out;
}

}  // namespace

bool pathInside(const std::filesystem::path& inner, const std::filesystem::path& outer) {
  auto i = inner.begin();
  for (auto o = outer.begin(); o != outer.end(); ++o, ++i) {
    if (o->empty()) continue;  // a trailing separator of the root
    if (i == inner.end() || *i != *o) return false;
  }
  return true;
}

std::optional<std::filesystem::path> resolveStaticFile(const std::filesystem::path& canonical_root, std::string_view target) {
  if (canonical_root.empty()) return std::nullopt;
  const std::string_view raw = target.substr(0, target.find_first_of("?#"));
  if (raw.empty() || raw.front() != '/') return std::nullopt;
  const auto decoded = percentDecode(raw);
  if (!decoded) return std::nullopt;
  std::string path = *decoded;
  for (const char c : path) {
    const auto u = static_cast<unsigned char>(c);
    if (u < 0x20 || u == 0x7F || c == '\\' || c == '%') return std::nullopt;
  }
  if (path.back() == '/') path += "index.html";
  // Segments between single slashes: "//x" (an absolute path once joined), "." and ".." are out.
  std::filesystem::path relative;
  std::size_t start = 1;
  while (start <= path.size()) {
    const std::size_t slash = path.find('/', start);
    const std::string_view segment = std::string_view(path).substr(start, slash == std::string::npos ? std::string::npos : slash - start);
    if (segment.empty() || segment.front() == '.') return std::nullopt;
    relative /= std::string(segment);
    if (slash == std::string::npos) break;
    start = slash + 1;
  }
  std::error_code ec;
  std::filesystem::path file = std::filesystem::canonical(canonical_root / relative, ec);  // symlinks resolved
  if (ec || !pathInside(file, canonical_root)) return std::nullopt;
  if (std::filesystem::is_directory(file, ec)) {
    file = std::filesystem::canonical(file / "index.html", ec);
    if (ec || !pathInside(file, canonical_root)) return std::nullopt;
  }
  if (!std::filesystem::is_regular_file(file, ec) || ec) return std::nullopt;
  return file;
}

std::string staticMimeType(const std::filesystem::path& file) {
  const std::string ext = file.extension().string();
  if (ext == ".html") return "text/html; charset=utf-8";
  if (ext == ".js" || ext == ".mjs") return "text/javascript; charset=utf-8";
  if (ext == ".css") return "text/css; charset=utf-8";
  if (ext == ".json") return "application/json";
  if (ext == ".svg") return "image/svg+xml";
  if (ext == ".png") return "image/png";
  if (ext == ".ico") return "image/x-icon";
  if (ext == ".txt") return "text/plain; charset=utf-8";
  return "application/octet-stream";
}

}  // namespace agv::server
