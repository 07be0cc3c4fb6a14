#include "render.hpp"

#include <zlib.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <fstream>
#include <stdexcept>
#include <string>

namespace agv::tools {

using planner::Cell;
using planner::OccupancyGrid;

namespace {

struct Rgb {
  std::uint8_t r, g, b;
  friend bool operator==(const Rgb&, const Rgb&) = default;
};

constexpr Rgb kHatchInk{20, 20, 20};
constexpr Rgb kHatchPaper{150, 150, 150};
constexpr Rgb kPathDot{220, 30, 30};
constexpr Rgb kStart{20, 160, 60};
constexpr Rgb kGoal{30, 80, 220};

Rgb cellColour(std::uint8_t cost) {
  if (cost == planner::kUnknownCost) return {205, 220, 235};
  if (cost == planner::kInscribedCost) return {90, 90, 90};
  const auto shade = static_cast<std::uint8_t>(255 - (cost * 150) / planner::kMaxGradedCost);
  return {shade, shade, shade};
}

class Canvas {
 public:
  Canvas(int w, int h) : w_(w), h_(h), px_(static_cast<std::size_t>(w) * static_cast<std::size_t>(h) * 3, 255) {}
  void set(int x, int y, Rgb c) {
    if (x < 0 || y < 0 || x >= w_ || y >= h_) return;
    const std::size_t i = (static_cast<std::size_t>(y) * static_cast<std::size_t>(w_) + static_cast<std::size_t>(x)) * 3;
    px_[i] = c.r;
    px_[i + 1] = c.g;
    px_[i + 2] = c.b;
  }
  void disc(double cx, double cy, double radius, Rgb c) {
    for (int y = static_cast<int>(cy - radius); y <= static_cast<int>(cy + radius); ++y) {
      for (int x = static_cast<int>(cx - radius); x <= static_cast<int>(cx + radius); ++x) {
        const double dx = x + 0.5 - cx, dy = y + 0.5 - cy;
        if (dx * dx + dy * dy <= radius * radius) set(x, y, c);
      }
    }
  }
  int width() const { return w_; }
  int height() const { return h_; }
  const std::vector<std::uint8_t>& pixels() const { return px_; }

 private:
  int w_, h_;
  std::vector<std::uint8_t> px_;
};

void appendBE32(std::string& s, std::uint32_t v) {
  for (int shift = 24; shift >= 0; shift -= 8) s += static_cast<char>((v >> shift) & 0xFF);
}

void writeChunk(std::ofstream& out, const char* type, const std::string& data) {
  std::string chunk;
  appendBE32(chunk, static_cast<std::uint32_t>(data.size()));
  std::string body = std::string(type, 4) + data;
  chunk += body;
  const uLong crc = crc32(0L, reinterpret_cast<const Bytef*>(body.data()), static_cast<uInt>(body.size()));
  appendBE32(chunk, static_cast<std::uint32_t>(crc));
  out.write(chunk.data(), static_cast<std::streamsize>(chunk.size()));
}

void writePng(const Canvas& canvas, const std::filesystem::path& file) {
  std::string raw;
  const std::size_t row = static_cast<std::size_t>(canvas.width()) * 3;
  raw.reserve((row + 1) * static_cast<std::size_t>(canvas.height()));
  for (int y = 0; y < canvas.height(); ++y) {
    raw += '\0';  // filter type: none
    raw.append(reinterpret_cast<const char*>(canvas.pixels().data()) + static_cast<std::size_t>(y) * row, row);
  }
  uLongf packed_size = compressBound(static_cast<uLong>(raw.size()));
  std::string packed(packed_size, '\0');
  if (compress2(reinterpret_cast<Bytef*>(packed.data()), &packed_size,
                reinterpret_cast<const Bytef*>(raw.data()), static_cast<uLong>(raw.size()), 6) != Z_OK) {
    throw std::runtime_error("PNG compression failed");
  }
  packed.resize(packed_size);
  std::ofstream out(file, std::ios::binary | std::ios::trunc);
  if (!out) throw std::runtime_error(file.string() + ": cannot open for writing");
  out.write("\x89PNG\r\n\x1a\n", 8);
  std::string ihdr;
  appendBE32(ihdr, static_cast<std::uint32_t>(canvas.width()));
  appendBE32(ihdr, static_cast<std::uint32_t>(canvas.height()));
  ihdr += std::string("\x08\x02\x00\x00\x00", 5);  // 8-bit RGB, deflate, no filter, no interlace
  writeChunk(out, "IHDR", ihdr);
  writeChunk(out, "IDAT", packed);
  writeChunk(out, "IEND", "");
  if (!out) throw std::runtime_error(file.string() + ": write failed");
}

void renderPng(const OccupancyGrid& grid, const RenderOptions& o, const std::filesystem::path& file) {
  const int s = std::max(1, o.pixels_per_cell);
  Canvas canvas(grid.width() * s, grid.height() * s);
  for (int cy = 0; cy < grid.height(); ++cy) {
    for (int cx = 0; cx < grid.width(); ++cx) {
      const std::uint8_t cost = grid.cost({cx, cy});
      for (int py = cy * s; py < (cy + 1) * s; ++py) {
        for (int px = cx * s; px < (cx + 1) * s; ++px) {
          if (cost == planner::kLethalCost) {
            canvas.set(px, py, ((px + py) % 4) < 2 ? kHatchInk : kHatchPaper);
          } else {
            canvas.set(px, py, cellColour(cost));
          }
        }
      }
    }
  }
  for (std::size_t i = 0; i < o.path.size(); ++i) {
    const Cell c = o.path[i];
    const Rgb colour = i == 0 ? kStart : i + 1 == o.path.size() ? kGoal : kPathDot;
    const bool end = i == 0 || i + 1 == o.path.size();
    if (!end && s < 4 && i % 2 == 1) continue;  // dotted, as in the paper
    const double radius = end ? std::max(3.0, s * 1.5) : std::max(1.0, s * 0.35);
    canvas.disc((c.x + 0.5) * s, (c.y + 0.5) * s, radius, colour);
  }
  writePng(canvas, file);
}

std::string hex(Rgb c) {
  char buf[8];
  std::snprintf(buf, sizeof buf, "#%02x%02x%02x", c.r, c.g, c.b);
  return buf;
}

void renderSvg(const OccupancyGrid& grid, const RenderOptions& o, const std::filesystem::path& file) {
  const int s = std::max(1, o.pixels_per_cell);
  std::ofstream out(file, std::ios::trunc);
  if (!out) throw std::runtime_error(file.string() + ": cannot open for writing");
  out << "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"" << grid.width() * s << "\" height=\""
      << grid.height() * s << "\" viewBox=\"0 0 " << grid.width() << ' ' << grid.height()
      << "\" shape-rendering=\"crispEdges\">\n"
      << "<defs><pattern id=\"hatch\" width=\"0.5\" height=\"0.5\" patternUnits=\"userSpaceOnUse\" "
         "patternTransform=\"rotate(45)\"><rect width=\"0.5\" height=\"0.5\" fill=\""
      << hex(kHatchPaper) << "\"/><rect width=\"0.22\" height=\"0.5\" fill=\"" << hex(kHatchInk)
      << "\"/></pattern></defs>\n<rect width=\"100%\" height=\"100%\" fill=\"#ffffff\"/>\n";
  // Runs of equal cost along each row become one rectangle.
  for (int y = 0; y < grid.height(); ++y) {
    int x = 0;
    while (x < grid.width()) {
      const std::uint8_t cost = grid.cost({x, y});
      int end = x + 1;
      while (end < grid.width() && grid.cost({end, y}) == cost) ++end;
      if (cost != planner::kFreeCost) {
        const std::string fill = cost == planner::kLethalCost ? "url(#hatch)" : hex(cellColour(cost));
        out << "<rect x=\"" << x << "\" y=\"" << y << "\" width=\"" << end - x
            << "\" height=\"1\" fill=\"" << fill << "\"/>\n";
      }
      x = end;
    }
  }
  if (!o.path.empty()) {
    out << "<polyline fill=\"none\" stroke=\"" << hex(kPathDot)
        << "\" stroke-width=\"0.35\" stroke-linecap=\"round\" stroke-dasharray=\"0.01 0.7\" points=\"";
    for (const Cell c : o.path) out << c.x + 0.5 << ',' << c.y + 0.5 << ' ';
    out << "\"/>\n";
    const Cell a = o.path.front(), b = o.path.back();
    out << "<circle cx=\"" << a.x + 0.5 << "\" cy=\"" << a.y + 0.5 << "\" r=\"0.8\" fill=\"" << hex(kStart) << "\"/>\n";
    out << "<circle cx=\"" << b.x + 0.5 << "\" cy=\"" << b.y + 0.5 << "\" r=\"0.8\" fill=\"" << hex(kGoal) << "\"/>\n";
  }
  out << "</svg>\n";
  if (!out) throw std::runtime_error(file.string() + ": write failed");
}

}  // namespace

void renderMap(const OccupancyGrid& grid, const RenderOptions& options,
               const std::filesystem::path& file) {
  const std::string ext = file.extension().string();
  if (ext == ".png") {
    renderPng(grid, options, file);
  } else if (ext == ".svg") {
    renderSvg(grid, options, file);
  } else {
    throw std::runtime_error(file.string() + ": output must end in .png or .svg");
  }
}

}  // namespace agv::tools
