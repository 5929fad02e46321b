#include "hhr/octree.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace hhr::octree {

namespace {

inline double dist(const Vec3& a, const Vec3& b) {
  const double dx = a.x - b.x, dy = a.y - b.y, dz = a.z - b.z;
  return std::sqrt(dx * dx + dy * dy + dz * dz);
}

// Squared distance from p to the closed box [lo, lo + size]^3 (0 inside).
inline double box_dist2(const Vec3& p, const Vec3& lo, double size) {
  auto axis = [](double v, double l, double h) {
    return v < l ? l - v : (v > h ? v - h : 0.0);
  };
  const double dx = axis(p.x, lo.x, lo.x + size);
  const double dy = axis(p.y, lo.y, lo.y + size);
  const double dz = axis(p.z, lo.z, lo.z + size);
  return dx * dx + dy * dy + dz * dz;
}

inline bool finite(const Vec3& p) {
  return std::isfinite(p.x) && std::isfinite(p.y) && std::isfinite(p.z);
}

// Min-heap on key (std heap functions build a max-heap on `less`).
struct ItemGreater {
  template <class T>
  bool operator()(const T& a, const T& b) const { return a.key > b.key; }
};

}  // namespace

Metric Metric::euclidean(Vec3 target) {
  Metric m;
  m.add(target, 1.0);
  return m;
}

void Metric::add(Vec3 p, double w) {
  if (n >= kMaxAnchors) throw std::invalid_argument("metric: more than 16 anchor points");
  if (!(w >= 0) || !std::isfinite(w)) throw std::invalid_argument("metric: anchor weights must be finite and >= 0");
  if (!finite(p)) throw std::invalid_argument("metric: anchor point is not finite");
  anchor[n] = p;
  weight[n] = w;
  ++n;
}

void Metric::add_nearest(Vec3 p) {
  if (n_nearest >= kMaxAnchors) throw std::invalid_argument("metric: more than 16 nearest-of points");
  if (!finite(p)) throw std::invalid_argument("metric: nearest-of point is not finite");
  nearest[n_nearest++] = p;
}

void Metric::set_nearest_weight(double w) {
  if (!(w >= 0) || !std::isfinite(w)) throw std::invalid_argument("metric: nearest weight must be finite and >= 0");
  nearest_weight = w;
}

void Metric::within(Vec3 c, double r) {
  if (!finite(c) || !(r >= 0)) throw std::invalid_argument("metric: sphere needs a finite centre and radius >= 0");
  has_sphere = true;
  sphere_c = c;
  sphere_r = r;
}

Octree::Octree(Vec3 lo, Vec3 hi, int capacity, int leaf_size, int max_depth)
    : leaf_size_(leaf_size), max_depth_(max_depth) {
  if (capacity < 1) throw std::invalid_argument("octree: capacity must be >= 1");
  if (leaf_size < 1) throw std::invalid_argument("octree: leaf_size must be >= 1");
  if (max_depth < 0 || max_depth > 40) throw std::invalid_argument("octree: max_depth must be in 0..40");
  if (!finite(lo) || !finite(hi) || hi.x < lo.x || hi.y < lo.y || hi.z < lo.z)
    throw std::invalid_argument("octree: bounds must be finite with hi >= lo");
  double size = std::max({hi.x - lo.x, hi.y - lo.y, hi.z - lo.z});
  if (size <= 0) size = 1e-9;
  pos_.resize(capacity);
  next_.assign(capacity, -1);
  present_.assign(capacity, 0);
  // Nodes: with leaves of leaf_size points, about 2 * capacity / leaf_size octants
  // and leaves are in use; 4 * capacity covers deep chains of clustered points.
  nodes_.reserve(4 * static_cast<size_t>(capacity) + 64);
  free_.reserve(nodes_.capacity());
  heap_.reserve(nodes_.capacity() + capacity);
  path_.reserve(max_depth + 2);
  root_ = new_node(lo, size, 0);
}

int Octree::new_node(Vec3 lo, double size, int depth) {
  int idx;
  if (!free_.empty()) {
    idx = free_.back();
    free_.pop_back();
  } else {
    idx = static_cast<int>(nodes_.size());
    nodes_.emplace_back();
  }
  Node& n = nodes_[idx];
  n.lo = lo;
  n.size = size;
  n.count = 0;
  n.head = -1;
  n.child.fill(-1);
  n.leaf = true;
  n.depth = depth;
  return idx;
}

void Octree::free_node(int n) { free_.push_back(n); }

int Octree::child_index(const Node& n, const Vec3& p) const {
  const double h = 0.5 * n.size;
  return (p.x >= n.lo.x + h ? 1 : 0) | (p.y >= n.lo.y + h ? 2 : 0) | (p.z >= n.lo.z + h ? 4 : 0);
}

Vec3 Octree::child_lo(const Node& n, int ci) const {
  const double h = 0.5 * n.size;
  return {n.lo.x + ((ci & 1) ? h : 0), n.lo.y + ((ci & 2) ? h : 0), n.lo.z + ((ci & 4) ? h : 0)};
}

void Octree::validate_id(int id, const char* what) const {
  if (id < 0 || id >= capacity())
    throw std::invalid_argument(std::string("octree ") + what + ": id " + std::to_string(id) +
                                " outside 0.." + std::to_string(capacity() - 1) +
                                " (the tree holds at most " + std::to_string(capacity()) + " points)");
}

bool Octree::contains(int id) const { return id >= 0 && id < capacity() && present_[id]; }

Vec3 Octree::position(int id) const {
  validate_id(id, "position");
  if (!present_[id]) throw std::invalid_argument("octree position: id " + std::to_string(id) + " is not in the tree");
  return pos_[id];
}

void Octree::leaf_push(int n, int id) {
  next_[id] = nodes_[n].head;
  nodes_[n].head = id;
}

void Octree::insert(int id, Vec3 p) {
  validate_id(id, "insert");
  if (present_[id]) throw std::invalid_argument("octree insert: id " + std::to_string(id) + " is already in the tree");
  if (!finite(p)) throw std::invalid_argument("octree insert: point is not finite");
  const Node& r = nodes_[root_];
  if (p.x < r.lo.x || p.y < r.lo.y || p.z < r.lo.z || p.x > r.lo.x + r.size || p.y > r.lo.y + r.size ||
      p.z > r.lo.z + r.size)
    throw std::invalid_argument("octree insert: point outside the tree's bounds");
  pos_[id] = p;
  present_[id] = 1;
  int n = root_;
  for (;;) {
    nodes_[n].count++;
    if (nodes_[n].leaf) break;
    const int ci = child_index(nodes_[n], p);
    int c = nodes_[n].child[ci];
    if (c < 0) {
      const Vec3 lo = child_lo(nodes_[n], ci);
      const double s = 0.5 * nodes_[n].size;
      const int d = nodes_[n].depth + 1;
      c = new_node(lo, s, d);  // may reallocate nodes_: index again below
      nodes_[n].child[ci] = c;
    }
    n = c;
  }
  leaf_push(n, id);
  if (nodes_[n].count > leaf_size_ && nodes_[n].depth < max_depth_) split(n);
}

void Octree::split(int n) {
  // Turn leaf n into an octant and push its points one level down; a child that
  // still holds too many points splits in turn (bounded by max_depth).
  int id = nodes_[n].head;
  nodes_[n].head = -1;
  nodes_[n].leaf = false;
  while (id >= 0) {
    const int nxt = next_[id];
    const int ci = child_index(nodes_[n], pos_[id]);
    int c = nodes_[n].child[ci];
    if (c < 0) {
      const Vec3 lo = child_lo(nodes_[n], ci);
      const double s = 0.5 * nodes_[n].size;
      const int d = nodes_[n].depth + 1;
      c = new_node(lo, s, d);
      nodes_[n].child[ci] = c;
    }
    nodes_[c].count++;
    leaf_push(c, id);
    id = nxt;
  }
  for (int ci = 0; ci < 8; ++ci) {
    const int c = nodes_[n].child[ci];
    if (c >= 0 && nodes_[c].count > leaf_size_ && nodes_[c].depth < max_depth_) split(c);
  }
}

void Octree::gather(int n, int& head, int& tail) {
  Node& node = nodes_[n];
  if (node.leaf) {
    for (int id = node.head; id >= 0;) {
      const int nxt = next_[id];
      next_[id] = -1;
      if (tail >= 0) next_[tail] = id; else head = id;
      tail = id;
      id = nxt;
    }
    node.head = -1;
    return;
  }
  for (int ci = 0; ci < 8; ++ci) {
    const int c = nodes_[n].child[ci];
    if (c >= 0) {
      gather(c, head, tail);
      free_node(c);
      nodes_[n].child[ci] = -1;
    }
  }
}

void Octree::collapse(int n) {
  int head = -1, tail = -1;
  gather(n, head, tail);
  Node& node = nodes_[n];
  node.leaf = true;
  node.head = head;
  node.child.fill(-1);
}

void Octree::remove(int id) {
  validate_id(id, "remove");
  if (!present_[id]) throw std::invalid_argument("octree remove: id " + std::to_string(id) + " is not in the tree");
  const Vec3 p = pos_[id];
  path_.clear();
  int n = root_;
  for (;;) {
    path_.push_back(n);
    if (nodes_[n].leaf) break;
    n = nodes_[n].child[child_index(nodes_[n], p)];
    if (n < 0) throw std::logic_error("octree remove: point's leaf is missing (internal error)");
  }
  // unlink from the leaf's list
  int* link = &nodes_[n].head;
  while (*link >= 0 && *link != id) link = &next_[*link];
  if (*link != id) throw std::logic_error("octree remove: point is not in its leaf (internal error)");
  *link = next_[id];
  next_[id] = -1;
  present_[id] = 0;
  for (int k : path_) nodes_[k].count--;
  // Cull: the top-most octant on the path left with <= leaf_size points becomes a
  // leaf (so no under-used octant remains); otherwise an emptied leaf is dropped.
  for (size_t i = 0; i + 1 < path_.size(); ++i) {
    if (nodes_[path_[i]].count <= leaf_size_) {
      collapse(path_[i]);
      return;
    }
  }
  if (nodes_[n].count == 0 && n != root_) {
    const int parent = path_[path_.size() - 2];
    for (int ci = 0; ci < 8; ++ci)
      if (nodes_[parent].child[ci] == n) nodes_[parent].child[ci] = -1;
    free_node(n);
  }
}

double Octree::point_key(const Metric& m, const Vec3& p) {
  double k = 0;
  for (int i = 0; i < m.n; ++i) k += m.weight[i] * dist(m.anchor[i], p);
  if (m.n_nearest > 0) {
    double best = dist(m.nearest[0], p);
    for (int j = 1; j < m.n_nearest; ++j) best = std::min(best, dist(m.nearest[j], p));
    k += m.nearest_weight * best;
  }
  return k;
}

double Octree::box_key(const Metric& m, const Node& n) const {
  double k = 0;
  for (int i = 0; i < m.n; ++i) k += m.weight[i] * std::sqrt(box_dist2(m.anchor[i], n.lo, n.size));
  if (m.n_nearest > 0) {
    // min over j of each point's lower bound is a lower bound of the min
    double best2 = box_dist2(m.nearest[0], n.lo, n.size);
    for (int j = 1; j < m.n_nearest; ++j) best2 = std::min(best2, box_dist2(m.nearest[j], n.lo, n.size));
    k += m.nearest_weight * std::sqrt(best2);
  }
  return k;
}

bool Octree::box_meets_sphere(const Node& n, const Vec3& c, double r) {
  return box_dist2(c, n.lo, n.size) <= r * r;
}

int Octree::knn(const Metric& m, int k, int* ids, double* keys) {
  if (k <= 0 || size() == 0) return 0;
  if (m.n < 1 && m.n_nearest < 1) throw std::invalid_argument("octree knn: metric has no anchor point");
  // Best-first search (Samet 2008; thesis Algorithm 7). The queue holds nodes keyed
  // by the metric's lower bound over their box and points keyed exactly; a point
  // at the front is nearer than everything still queued, so it is the next result.
  heap_.clear();
  heap_.reserve(nodes_.size() + pos_.size());  // no-op once large enough
  const double r2 = m.sphere_r * m.sphere_r;
  heap_.push_back({0.0, root_, false});
  int found = 0;
  while (!heap_.empty() && found < k) {
    std::pop_heap(heap_.begin(), heap_.end(), ItemGreater{});
    const Item it = heap_.back();
    heap_.pop_back();
    if (it.point) {
      ids[found] = it.idx;
      keys[found] = it.key;
      ++found;
      continue;
    }
    const Node& node = nodes_[it.idx];
    if (node.leaf) {
      for (int id = node.head; id >= 0; id = next_[id]) {
        const Vec3& p = pos_[id];
        if (m.has_sphere) {
          const double dx = p.x - m.sphere_c.x, dy = p.y - m.sphere_c.y, dz = p.z - m.sphere_c.z;
          if (dx * dx + dy * dy + dz * dz > r2) continue;
        }
        heap_.push_back({point_key(m, p), id, true});
        std::push_heap(heap_.begin(), heap_.end(), ItemGreater{});
      }
    } else {
      for (int ci = 0; ci < 8; ++ci) {
        const int c = node.child[ci];
        if (c < 0) continue;
        const Node& cn = nodes_[c];
        if (m.has_sphere && !box_meets_sphere(cn, m.sphere_c, m.sphere_r)) continue;
        heap_.push_back({box_key(m, cn), c, false});
        std::push_heap(heap_.begin(), heap_.end(), ItemGreater{});
      }
    }
  }
  return found;
}

int Octree::radius(Vec3 c, double r, std::vector<int>& out) const {
  if (!finite(c) || !(r >= 0)) throw std::invalid_argument("octree radius: needs a finite centre and radius >= 0");
  if (size() == 0) return 0;
  const double r2 = r * r;
  int found = 0;
  // Depth-first with an explicit stack: at most 7 siblings per level wait on it.
  int stack[8 * 48];
  int top = 0;
  stack[top++] = root_;
  while (top > 0) {
    const Node& node = nodes_[stack[--top]];
    if (box_dist2(c, node.lo, node.size) > r2) continue;
    if (node.leaf) {
      for (int id = node.head; id >= 0; id = next_[id]) {
        const Vec3& p = pos_[id];
        const double dx = p.x - c.x, dy = p.y - c.y, dz = p.z - c.z;
        if (dx * dx + dy * dy + dz * dz <= r2) {
          out.push_back(id);
          ++found;
        }
      }
    } else {
      for (int ci = 0; ci < 8; ++ci)
        if (node.child[ci] >= 0) stack[top++] = node.child[ci];
    }
  }
  return found;
}

void Octree::check_node(int n, int depth, int& seen) const {
  const Node& node = nodes_[n];
  auto fail = [&](const std::string& what) {
    throw std::logic_error("octree invariant: node " + std::to_string(n) + " at depth " + std::to_string(depth) +
                           ": " + what);
  };
  if (node.depth != depth) fail("wrong depth");
  if (node.leaf) {
    int c = 0;
    for (int id = node.head; id >= 0; id = next_[id]) {
      if (!present_[id]) fail("holds an absent point");
      const Vec3& p = pos_[id];
      if (p.x < node.lo.x || p.y < node.lo.y || p.z < node.lo.z || p.x > node.lo.x + node.size ||
          p.y > node.lo.y + node.size || p.z > node.lo.z + node.size)
        fail("point outside its leaf's box");
      if (++c > capacity()) fail("leaf list has a cycle");
    }
    if (c != node.count) fail("leaf count is wrong");
    if (c == 0 && n != root_) fail("empty leaf");
    if (c > leaf_size_ && depth < max_depth_) fail("overfull leaf above max depth");
    seen += c;
    return;
  }
  if (node.count <= leaf_size_) fail("under-used octant (should have been culled to a leaf)");
  int sum = 0;
  for (int ci = 0; ci < 8; ++ci) {
    const int c = node.child[ci];
    if (c < 0) continue;
    const Node& cn = nodes_[c];
    const Vec3 lo = child_lo(node, ci);
    if (cn.lo.x != lo.x || cn.lo.y != lo.y || cn.lo.z != lo.z || cn.size != 0.5 * node.size) fail("child box wrong");
    if (cn.count == 0) fail("empty child");
    sum += cn.count;
    check_node(c, depth + 1, seen);
  }
  if (sum != node.count) fail("octant count is not the sum of its children");
}

void Octree::check() const {
  int seen = 0;
  check_node(root_, 0, seen);
  int present = 0;
  for (char c : present_) present += c;
  if (seen != present) throw std::logic_error("octree invariant: tree holds " + std::to_string(seen) +
                                              " points but " + std::to_string(present) + " are present");
}

Stats Octree::stats() const {
  Stats s;
  s.points = size();
  int stack[8 * 48];
  int top = 0;
  stack[top++] = root_;
  while (top > 0) {
    const Node& node = nodes_[stack[--top]];
    ++s.nodes;
    s.depth = std::max(s.depth, node.depth);
    if (node.leaf) {
      ++s.leaves;
      s.max_leaf = std::max(s.max_leaf, node.count);
    } else {
      for (int ci = 0; ci < 8; ++ci)
        if (node.child[ci] >= 0) stack[top++] = node.child[ci];
    }
  }
  return s;
}

}  // namespace hhr::octree
