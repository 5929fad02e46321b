// A dynamic octree of points with best-first k-nearest-neighbour search
// (thesis ch. 8.2.1-8.2.2, Algorithm 7) and a maximum-radius query.
//
// The drawing planner stores the two end points of every undrawn line here
// (id = 2 * line + end). Points are inserted and removed while drawing, so the
// tree grows and is culled on the fly: after every operation there is no empty
// leaf (except an empty root) and no under-used octant (every octant holds more
// points than a leaf may), so the tree stays as small as its contents.
//
// The distance is pluggable: a Metric is a weighted sum of Euclidean distances
// to a few anchor points, which covers the plain nearest neighbour (one anchor,
// weight 1), the user-control metric of eq. 8.1 (end effector E with 1 - f,
// reach centre C with f) and the robot-control metric of eq. 8.2 (E with 1 - f,
// bias points W_i with f / w each), plus a weighted distance to the nearest of a
// group of points (a ring of bias points, outside in). A box's key is the same weighted sum of the
// anchors' distances to the box, a lower bound of the key of every point inside
// it, so best-first search stays exact for every such metric. An optional
// sphere restricts results to points inside it (the "reachable" filter of
// ch. 8.2.3) and prunes boxes outside it.
//
// Pure library: no I/O, no globals. Storage is allocated at construction
// (capacity points, a node pool and the search heap); queries do not allocate.
// Ids are 0..capacity-1, so the tree can never hold more than its capacity. Bad
// input (an id out of range, an id inserted twice, removing an absent id, a point
// outside the bounds or not finite) throws std::invalid_argument and leaves the
// tree unchanged.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

namespace hhr::octree {

struct Vec3 {
  double x = 0, y = 0, z = 0;
};

// Up to this many anchors in one metric: E and C (eq. 8.1) or E and up to 15 bias points (eq. 8.2).
constexpr int kMaxAnchors = 16;

// key(p) = sum_i weight[i] |p - anchor[i]|  +  nearest_weight * min_j |p - nearest[j]|
// The second term (distance to the nearest of a group of points) is what makes a
// ring of bias points work from the outside in: the *mean* distance to the points
// of a circle is smallest at its centre, so eq. 8.2's sum over a ring would draw
// from the inside out.
struct Metric {
  std::array<Vec3, kMaxAnchors> anchor{};
  std::array<double, kMaxAnchors> weight{};
  int n = 0;
  std::array<Vec3, kMaxAnchors> nearest{};
  int n_nearest = 0;
  double nearest_weight = 0;
  bool has_sphere = false;  // keep only points with |p - sphere_c| <= sphere_r
  Vec3 sphere_c{};
  double sphere_r = 0;

  static Metric euclidean(Vec3 target);
  void add(Vec3 p, double w);  // throws std::invalid_argument on a full metric or a bad weight
  void add_nearest(Vec3 p);    // one more point of the nearest-of group
  void set_nearest_weight(double w);
  void within(Vec3 c, double r);
};

struct Stats {
  int points = 0, nodes = 0, leaves = 0, depth = 0, max_leaf = 0;
};

class Octree {
 public:
  // The cube that holds every point is the bounding cube of [lo, hi] (its largest side).
  Octree(Vec3 lo, Vec3 hi, int capacity, int leaf_size = 8, int max_depth = 20);
  Octree(const Octree&) = delete;
  Octree& operator=(const Octree&) = delete;

  void insert(int id, Vec3 p);
  void remove(int id);
  bool contains(int id) const;
  Vec3 position(int id) const;  // throws if absent
  int size() const { return count(root_); }
  int capacity() const { return static_cast<int>(pos_.size()); }

  // The k nearest points by `m`, nearest first: writes up to k ids and keys, returns how many.
  int knn(const Metric& m, int k, int* ids, double* keys);
  // Every point with |p - c| <= r (any order): appends to `out`, returns how many.
  int radius(Vec3 c, double r, std::vector<int>& out) const;

  // Throws std::logic_error naming the first broken invariant (for tests).
  void check() const;
  Stats stats() const;

 private:
  struct Node {
    Vec3 lo;                // box corner
    double size = 0;        // box edge length
    int count = 0;          // points in this subtree
    int head = -1;          // leaf: first point id of its list (linked through next_)
    std::array<int, 8> child;  // octant: child node index or -1; a leaf has all -1
    bool leaf = true;
    int depth = 0;
  };
  struct Item {
    double key;
    int idx;     // node index, or point id when point
    bool point;
  };

  int new_node(Vec3 lo, double size, int depth);
  void free_node(int n);
  int count(int n) const { return nodes_[n].count; }
  int child_index(const Node& n, const Vec3& p) const;
  Vec3 child_lo(const Node& n, int ci) const;
  void leaf_push(int n, int id);
  void split(int n);
  void collapse(int n);                     // make n a leaf holding its whole subtree
  void gather(int n, int& head, int& tail); // unlink all points of n's subtree into a list; frees children
  void check_node(int n, int depth, int& seen) const;
  void validate_id(int id, const char* what) const;

  double box_key(const Metric& m, const Node& n) const;
  static double point_key(const Metric& m, const Vec3& p);
  static bool box_meets_sphere(const Node& n, const Vec3& c, double r);

  std::vector<Vec3> pos_;
  std::vector<int> next_;      // linked lists of the leaves' points
  std::vector<char> present_;
  std::vector<Node> nodes_;
  std::vector<int> free_;      // recycled node indices
  std::vector<Item> heap_;     // best-first queue, reused by every query
  std::vector<int> path_;      // scratch for remove
  int root_ = 0;
  int leaf_size_;
  int max_depth_;
};

}  // namespace hhr::octree
