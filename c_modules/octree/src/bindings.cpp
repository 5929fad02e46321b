// Python binding of the octree (module hhr_octree_ext, imported by hhr.drawing.octree).
// Thin: converts numpy arrays to Vec3/Metric and back; errors become ValueError.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <cmath>
#include <limits>
#include <stdexcept>
#include <vector>

#include "hhr/octree.hpp"

namespace py = pybind11;
using hhr::octree::Metric;
using hhr::octree::Octree;
using hhr::octree::Vec3;

namespace {

using Arr = py::array_t<double, py::array::c_style | py::array::forcecast>;

Vec3 vec3(const Arr& a, const char* what) {
  if (a.size() != 3) throw std::invalid_argument(std::string(what) + ": expected 3 coordinates");
  const double* p = a.data();
  return {p[0], p[1], p[2]};
}

Vec3 vec3(double x, double y, double z) { return {x, y, z}; }

py::tuple results(const std::vector<int>& ids, const std::vector<double>& keys, int n) {
  py::array_t<int> out_ids(n);
  py::array_t<double> out_keys(n);
  std::copy(ids.begin(), ids.begin() + n, out_ids.mutable_data());
  std::copy(keys.begin(), keys.begin() + n, out_keys.mutable_data());
  return py::make_tuple(out_ids, out_keys);
}

// The binding keeps its own scratch so a query allocates only the returned arrays.
struct PyOctree {
  Octree tree;
  std::vector<int> ids;
  std::vector<double> keys;
  std::vector<int> found;
  PyOctree(const Arr& lo, const Arr& hi, int capacity, int leaf_size, int max_depth)
      : tree(vec3(lo, "lo"), vec3(hi, "hi"), capacity, leaf_size, max_depth) {
    found.reserve(capacity);
  }

  py::tuple run(const Metric& m, int k) {
    if (k < 0) throw std::invalid_argument("knn: k must be >= 0");
    if (static_cast<int>(ids.size()) < k) {
      ids.resize(k);
      keys.resize(k);
    }
    const int n = tree.knn(m, k, ids.data(), keys.data());
    return results(ids, keys, n);
  }
};

Metric weighted(const Arr& anchors, const Arr& weights) {
  if (anchors.ndim() != 2 || (anchors.shape(1) != 3 && anchors.shape(0) > 0))
    throw std::invalid_argument("knn_weighted: anchors must have shape (m, 3)");
  if (weights.ndim() != 1 || weights.shape(0) != anchors.shape(0))
    throw std::invalid_argument("knn_weighted: weights must have shape (m,) matching anchors");
  Metric m;
  const double* a = anchors.data();
  const double* w = weights.data();
  for (py::ssize_t i = 0; i < anchors.shape(0); ++i) m.add({a[3 * i], a[3 * i + 1], a[3 * i + 2]}, w[i]);
  return m;
}

}  // namespace

PYBIND11_MODULE(hhr_octree_ext, mod) {
  mod.doc() = "Dynamic octree with best-first k-NN (thesis Algorithm 7) and radius queries";
  py::register_exception_translator([](std::exception_ptr p) {
    try {
      if (p) std::rethrow_exception(p);
    } catch (const std::logic_error& e) {  // invalid_argument, length_error and invariant failures
      PyErr_SetString(PyExc_ValueError, e.what());
    }
  });
  py::class_<PyOctree>(mod, "Octree")
      .def(py::init<const Arr&, const Arr&, int, int, int>(), py::arg("lo"), py::arg("hi"), py::arg("capacity"),
           py::arg("leaf_size") = 8, py::arg("max_depth") = 20,
           "An empty tree over the bounding cube of [lo, hi] for ids 0..capacity-1.")
      .def("insert", [](PyOctree& s, int id, const Arr& p) { s.tree.insert(id, vec3(p, "insert")); },
           py::arg("id"), py::arg("p"))
      .def("insert_many",
           [](PyOctree& s, py::array_t<int, py::array::c_style | py::array::forcecast> ids, const Arr& pts) {
             if (pts.ndim() != 2 || pts.shape(1) != 3 || ids.ndim() != 1 || ids.shape(0) != pts.shape(0))
               throw std::invalid_argument("insert_many: ids (n,) and points (n, 3)");
             const int* i = ids.data();
             const double* p = pts.data();
             for (py::ssize_t k = 0; k < ids.shape(0); ++k)
               s.tree.insert(i[k], {p[3 * k], p[3 * k + 1], p[3 * k + 2]});
           },
           py::arg("ids"), py::arg("points"))
      .def("remove", [](PyOctree& s, int id) { s.tree.remove(id); }, py::arg("id"))
      .def("__contains__", [](const PyOctree& s, int id) { return s.tree.contains(id); })
      .def("__len__", [](const PyOctree& s) { return s.tree.size(); })
      .def_property_readonly("capacity", [](const PyOctree& s) { return s.tree.capacity(); })
      .def("position",
           [](const PyOctree& s, int id) {
             const Vec3 v = s.tree.position(id);
             py::array_t<double> out(3);
             out.mutable_data()[0] = v.x;
             out.mutable_data()[1] = v.y;
             out.mutable_data()[2] = v.z;
             return out;
           },
           py::arg("id"))
      .def("knn",
           [](PyOctree& s, double x, double y, double z, int k) {
             return s.run(Metric::euclidean(vec3(x, y, z)), k);
           },
           py::arg("x"), py::arg("y"), py::arg("z"), py::arg("k"),
           "The k nearest points to (x, y, z) by Euclidean distance: (ids, distances), nearest first.")
      .def("knn_weighted",
           [](PyOctree& s, const Arr& anchors, const Arr& weights, int k, py::object within_c, double within_r,
              py::object nearest, double nearest_w) {
             Metric m = weighted(anchors, weights);
             if (!nearest.is_none()) {
               const Arr pts = nearest.cast<Arr>();
               if (pts.ndim() != 2 || pts.shape(1) != 3 || pts.shape(0) < 1)
                 throw std::invalid_argument("knn_weighted: nearest must have shape (m, 3), m >= 1");
               for (py::ssize_t i = 0; i < pts.shape(0); ++i)
                 m.add_nearest({pts.data()[3 * i], pts.data()[3 * i + 1], pts.data()[3 * i + 2]});
               m.set_nearest_weight(nearest_w);
             }
             if (!within_c.is_none()) m.within(vec3(within_c.cast<Arr>(), "within_center"), within_r);
             return s.run(m, k);
           },
           py::arg("anchors"), py::arg("weights"), py::arg("k"), py::arg("within_center") = py::none(),
           py::arg("within_radius") = std::numeric_limits<double>::infinity(), py::arg("nearest") = py::none(),
           py::arg("nearest_weight") = 0.0,
           "The k points with the smallest sum_i weights[i] * |p - anchors[i]| (eq. 8.1 / 8.2) plus "
           "nearest_weight * min_j |p - nearest[j]|, optionally only those within within_radius of "
           "within_center: (ids, keys), smallest first.")
      .def("radius",
           [](PyOctree& s, double x, double y, double z, double r) {
             s.found.clear();
             const int n = s.tree.radius(vec3(x, y, z), r, s.found);
             py::array_t<int> out(n);
             std::copy(s.found.begin(), s.found.end(), out.mutable_data());
             return out;
           },
           py::arg("x"), py::arg("y"), py::arg("z"), py::arg("r"),
           "Ids of every point with |p - (x, y, z)| <= r, in no particular order.")
      .def("check", [](const PyOctree& s) { s.tree.check(); },
           "Raise ValueError naming the first broken invariant (no empty leaf, no under-used octant, counts).")
      .def("stats", [](const PyOctree& s) {
        const auto st = s.tree.stats();
        py::dict d;
        d["points"] = st.points;
        d["nodes"] = st.nodes;
        d["leaves"] = st.leaves;
        d["depth"] = st.depth;
        d["max_leaf"] = st.max_leaf;
        return d;
      });
}
