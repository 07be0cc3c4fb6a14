// Static files: only regular files inside the web root, whatever a request target says.
#include <catch2/catch.hpp>

#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "agv/server/static_files.hpp"

namespace fs = std::filesystem;
using agv::server::pathInside;
using agv::server::resolveStaticFile;

namespace {

void write(const fs::path& p, const std::string& text) {
  fs::create_directories(p.parent_path());
  std::ofstream(p) << text;
}

/// A temporary site: root/web (the web root) with files and symlinks, root/secret.txt outside.
struct WebRoot {
  fs::path base;
  fs::path web;
  WebRoot() {
    base = fs::temp_directory_path() / ("agv-static-" + std::to_string(::getpid()));
    fs::remove_all(base);
    web = base / "web";
    write(web / "index.html", "<html>");
    write(web / "js" / "app.js", "export {}");
    write(web / "js" / "index.html", "js index");
    write(web / "docs" / "readme.txt", "no index here");
    write(web / ".hidden", "dotfile");
    write(web / "a b.css", "body{}");
    write(base / "secret.txt", "the database");
    write(base / "web-evil" / "x.txt", "a sibling whose name starts like the root");
    fs::create_symlink(base / "secret.txt", web / "leak.txt");
    fs::create_symlink(base, web / "up");
    fs::create_symlink(web / "js" / "app.js", web / "alias.js");
    web = fs::canonical(web);
  }
  ~WebRoot() { fs::remove_all(base); }
};

}  // namespace

TEST_CASE("the UI's own files are served, index.html for a directory") {
  WebRoot w;
  CHECK(resolveStaticFile(w.web, "/") == w.web / "index.html");
  CHECK(resolveStaticFile(w.web, "/index.html?v=2#top") == w.web / "index.html");
  CHECK(resolveStaticFile(w.web, "/js/app.js") == w.web / "js" / "app.js");
  CHECK(resolveStaticFile(w.web, "/js/") == w.web / "js" / "index.html");
  CHECK(resolveStaticFile(w.web, "/js") == w.web / "js" / "index.html");
  CHECK(resolveStaticFile(w.web, "/a%20b.css") == w.web / "a b.css");
  CHECK(resolveStaticFile(w.web, "/%6As/app.js") == w.web / "js" / "app.js");
  // A symlink that stays inside the root is followed.
  CHECK(resolveStaticFile(w.web, "/alias.js") == w.web / "js" / "app.js");
}

TEST_CASE("no target leads out of the web root, in any encoding") {
  WebRoot w;
  const std::string secret = (w.base / "secret.txt").string();
  const std::vector<std::string> targets = {
           "//etc/passwd", "//" + secret.substr(1), "/" + secret, secret, "etc/passwd", "",
           "/../secret.txt", "/js/../../secret.txt", "/js/../index.html", "/./index.html",
           "/%2e%2e/secret.txt", "/%2E%2E/secret.txt", "/%2e%2E/secret.txt", "/.%2e/secret.txt",
           "/%2e./secret.txt", "/js%2f..%2f..%2fsecret.txt", "/js%2F..%2F..%2Fsecret.txt",
           "/%252e%252e/secret.txt", "/%25%32%65%25%32%65/secret.txt",  // double encoding
           "/..%5csecret.txt", "/..\\secret.txt", "/js\\..\\..\\secret.txt", "/%5c%5cetc%5cpasswd",
           std::string("/index.html\0.txt", 16), "/index.html%00", "/index.html%00.js", "/%0aindex.html",
           "/%", "/%2", "/%zz", "/index.html%",  // malformed escapes
           "/leak.txt", "/up/secret.txt", "/up/web-evil/x.txt",  // symlinks out
           "/../web-evil/x.txt", "/.hidden", "/%2ehidden", "/docs/", "/docs", "/missing.html"};
  for (const auto& target : targets) {
    INFO("target: " << target);
    CHECK_FALSE(resolveStaticFile(w.web, target).has_value());
  }
}

TEST_CASE("inside means by whole components, not by a common prefix") {
  CHECK(pathInside("/srv/web/index.html", "/srv/web"));
  CHECK(pathInside("/srv/web", "/srv/web"));
  CHECK(pathInside("/srv/web/js/a.js", "/srv/web/"));
  CHECK_FALSE(pathInside("/srv/web-evil/x", "/srv/web"));
  CHECK_FALSE(pathInside("/srv", "/srv/web"));
  CHECK_FALSE(pathInside("/etc/passwd", "/srv/web"));
}
