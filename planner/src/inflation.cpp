#include "agv/planner/inflation.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace agv::planner {

namespace {

constexpr std::int64_t kFar = std::numeric_limits<std::int64_t>::max() / 4;

/// 1D squared distance transform of f (Felzenszwalb & Huttenlocher 2012): d[q] = min_p (q-p)^2 + f[p].
void distanceTransform1d(const std::vector<std::int64_t>& f, std::vector<std::int64_t>& d,
                         std::vector<int>& v, std::vector<double>& z) {
  const int n = static_cast<int>(f.size());
  d.assign(f.size(), kFar);
  v.assign(f.size(), 0);
  z.assign(f.size() + 1, 0.0);
  int k = -1;
  for (int q = 0; q < n; ++q) {
    if (f[static_cast<std::size_t>(q)] >= kFar) continue;
    while (k >= 0) {
      const int p = v[static_cast<std::size_t>(k)];
      const double s =
          (static_cast<double>(f[static_cast<std::size_t>(q)] + std::int64_t{q} * q) -
           static_cast<double>(f[static_cast<std::size_t>(p)] + std::int64_t{p} * p)) /
          (2.0 * (q - p));
      if (s <= z[static_cast<std::size_t>(k)]) {
        --k;
      } else {
        break;
      }
    }
    ++k;
    v[static_cast<std::size_t>(k)] = q;
    z[static_cast<std::size_t>(k)] = k == 0 ? -std::numeric_limits<double>::infinity() : 0.0;
    if (k > 0) {
      const int p = v[static_cast<std::size_t>(k - 1)];
      z[static_cast<std::size_t>(k)] =
          (static_cast<double>(f[static_cast<std::size_t>(q)] + std::int64_t{q} * q) -
           static_cast<double>(f[static_cast<std::size_t>(p)] + std::int64_t{p} * p)) /
          (2.0 * (q - p));
    }
    z[static_cast<std::size_t>(k + 1)] = std::numeric_limits<double>::infinity();
  }
  if (k < 0) return;
  int j = 0;
  for (int q = 0; q < n; ++q) {
    while (z[static_cast<std::size_t>(j + 1)] < q) ++j;
    const int p = v[static_cast<std::size_t>(j)];
    d[static_cast<std::size_t>(q)] = std::int64_t{q - p} * (q - p) + f[static_cast<std::size_t>(p)];
  }
}

}  // namespace

Inflator::Inflator(const InflationOptions& options, double resolution_m)
    : options_(options), resolution_m_(resolution_m) {
  radius_cells_ = std::max(0, static_cast<int>(std::ceil(options.inflation_radius_m / resolution_m - 1e-9)));
  const std::size_t max_sq = static_cast<std::size_t>(radius_cells_) * static_cast<std::size_t>(radius_cells_);
  cost_by_sq_distance_.resize(max_sq + 1);
  for (std::size_t sq = 0; sq <= max_sq; ++sq) {
    cost_by_sq_distance_[sq] = costAtDistance(std::sqrt(static_cast<double>(sq)) * resolution_m_);
  }
}

std::uint8_t Inflator::costAtDistance(double distance_m) const {
  if (distance_m <= 0.0) return kLethalCost;
  if (distance_m <= options_.inscribed_radius_m) return kInscribedCost;
  if (distance_m > options_.inflation_radius_m) return kFreeCost;
  const double factor =
      std::exp(-options_.cost_scaling_factor * (distance_m - options_.inscribed_radius_m));
  return static_cast<std::uint8_t>(std::clamp(std::lround(kMaxGradedCost * factor), 0L, 252L));
}

std::uint8_t Inflator::combine(std::uint8_t base_cost, std::uint8_t inflation) const {
  if (base_cost == kLethalCost) return kLethalCost;
  if (base_cost == kUnknownCost) return inflation >= kInscribedCost ? inflation : kUnknownCost;
  return std::max(base_cost, inflation);
}

void Inflator::compute(const OccupancyGrid& base, CellBox window, CellBox write,
                       std::vector<std::uint8_t>& out) const {
  const int w = window.x1 - window.x0;
  const int h = window.y1 - window.y0;
  // Squared distance (in cells) to the nearest lethal cell of the window: columns, then rows.
  std::vector<std::int64_t> grid(static_cast<std::size_t>(w) * static_cast<std::size_t>(h));
  std::vector<std::int64_t> f, d;
  std::vector<int> v;
  std::vector<double> z;
  f.resize(static_cast<std::size_t>(h));
  for (int x = 0; x < w; ++x) {
    for (int y = 0; y < h; ++y) {
      f[static_cast<std::size_t>(y)] =
          base.cost({window.x0 + x, window.y0 + y}) == kLethalCost ? 0 : kFar;
    }
    distanceTransform1d(f, d, v, z);
    for (int y = 0; y < h; ++y) {
      grid[static_cast<std::size_t>(y) * static_cast<std::size_t>(w) + static_cast<std::size_t>(x)] =
          d[static_cast<std::size_t>(y)];
    }
  }
  f.resize(static_cast<std::size_t>(w));
  const auto max_sq = static_cast<std::int64_t>(cost_by_sq_distance_.size() - 1);
  for (int y = write.y0 - window.y0; y < write.y1 - window.y0; ++y) {
    const std::size_t row = static_cast<std::size_t>(y) * static_cast<std::size_t>(w);
    std::copy(grid.begin() + static_cast<std::ptrdiff_t>(row),
              grid.begin() + static_cast<std::ptrdiff_t>(row + static_cast<std::size_t>(w)), f.begin());
    distanceTransform1d(f, d, v, z);
    for (int x = write.x0 - window.x0; x < write.x1 - window.x0; ++x) {
      const std::int64_t sq = d[static_cast<std::size_t>(x)];
      const std::uint8_t inflation =
          sq > max_sq ? kFreeCost : cost_by_sq_distance_[static_cast<std::size_t>(sq)];
      const Cell c{window.x0 + x, window.y0 + y};
      out[base.index(c)] = combine(base.cost(c), inflation);
    }
  }
}

OccupancyGrid Inflator::inflate(const OccupancyGrid& base) const {
  OccupancyGrid inflated = base;
  const CellBox all{0, 0, base.width(), base.height()};
  if (!all.empty()) compute(base, all, all, inflated.costs());
  last_written_ = last_read_ = all.area();
  return inflated;
}

std::vector<CellChange> Inflator::update(const OccupancyGrid& base, CellBox changed,
                                         OccupancyGrid& inflated) const {
  std::vector<CellChange> changes;
  const CellBox write = changed.grown(radius_cells_).clipped(base.width(), base.height());
  const CellBox window = write.grown(radius_cells_).clipped(base.width(), base.height());
  last_written_ = write.area();
  last_read_ = window.area();
  if (write.empty()) return changes;
  std::vector<std::uint8_t> before(write.area());
  std::size_t i = 0;
  for (int y = write.y0; y < write.y1; ++y) {
    for (int x = write.x0; x < write.x1; ++x) before[i++] = inflated.cost({x, y});
  }
  compute(base, window, write, inflated.costs());
  i = 0;
  for (int y = write.y0; y < write.y1; ++y) {
    for (int x = write.x0; x < write.x1; ++x) {
      const std::uint8_t now = inflated.cost({x, y});
      if (now != before[i++]) changes.push_back({{x, y}, now});
    }
  }
  return changes;
}

}  // namespace agv::planner
