#pragma once

#include <filesystem>
#include <optional>
#include <string>
#include <string_view>

namespace agv::server {

/// The file a request target names inside the web root, or nothing. The path (before '?' or
/// '#') is percent-decoded once and must be a plain relative path below the root: no empty,
/// ".", ".." or hidden (".name") segments, no backslash, NUL or other control bytes, no '%'
/// left after decoding (double encoding), no malformed escape. "/" and a directory name
/// ending in "/" mean its index.html. The result is resolved through symlinks and served only
/// when it is a regular file that is still inside `canonical_root` (as returned by
/// std::filesystem::canonical). A directory is never listed.
std::optional<std::filesystem::path> resolveStaticFile(const std::filesystem::path& canonical_root, std::string_view target);

/// True when `inner` is `outer` or lies below it (both canonical, compared by component).
bool pathInside(const std::filesystem::path& inner, const std::filesystem::path& outer);

/// The Content-Type of a static file, by extension.
std::string staticMimeType(const std::filesystem::path& file);

/// The Content-Security-Policy the browser UI works under: everything from this origin only.
inline constexpr const char* kContentSecurityPolicy =
    "default-src 'self'; script-src 'self'; style-src 'self'; img-src 'self' data: blob:; connect-src 'self'; "
    "object-src 'none'; base-uri 'none'; frame-ancestors 'none'; form-action 'self'";

}  // namespace agv::server
