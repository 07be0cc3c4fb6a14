#include "agv/planner/bucket_queue.hpp"

namespace agv::planner {

BucketQueue::BucketQueue(Cost window) {
  std::size_t buckets = 4;
  while (buckets < (window >> kBucketShift) + 3) buckets *= 2;
  buckets_.resize(buckets);
  mask_ = buckets - 1;
}

void BucketQueue::clear() {
  for (auto& runs : buckets_) runs.clear();
  items_.clear();
  free_ = kNone;
  size_ = 0;
  cursor_ = std::numeric_limits<std::uint64_t>::max();
}

void BucketQueue::release() {
  clear();
  std::vector<Item>().swap(items_);
}

std::size_t BucketQueue::memoryBytes() const {
  std::size_t runs = 0;
  for (const auto& b : buckets_) runs += b.capacity();
  return items_.capacity() * sizeof(Item) + runs * sizeof(Run) +
         buckets_.capacity() * sizeof(buckets_[0]);
}

}  // namespace agv::planner
