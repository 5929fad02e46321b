// Python binding of the spray planner's hot loops (module hhr_spray_ext, imported by
// hhr.spray.planner). Thin: checks shapes, converts numpy arrays, errors become ValueError.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "hhr/spray_planner.hpp"

namespace py = pybind11;
namespace sp = hhr::spray;

namespace {

using Arr = py::array_t<double, py::array::c_style | py::array::forcecast>;
using Bool = py::array_t<uint8_t, py::array::c_style | py::array::forcecast>;

void need_shape(const py::array& a, std::initializer_list<py::ssize_t> shape, const char* what) {
  if (a.ndim() != static_cast<py::ssize_t>(shape.size()))
    throw std::invalid_argument(std::string(what) + ": wrong number of dimensions");
  int d = 0;
  for (auto s : shape) {
    if (s >= 0 && a.shape(d) != s) throw std::invalid_argument(std::string(what) + ": wrong shape");
    ++d;
  }
}

sp::Snapshot snapshot(const Arr& pos0, const Arr& R, const Arr& vel) {
  need_shape(pos0, {3}, "pos0");
  need_shape(R, {3, 3}, "R");
  need_shape(vel, {3}, "vel");
  sp::Snapshot s{};
  std::copy(pos0.data(), pos0.data() + 3, s.pos0);
  std::copy(R.data(), R.data() + 9, s.R);
  std::copy(vel.data(), vel.data() + 3, s.vel);
  return s;
}

// the first k entries of v (all of them: k = -1)
template <class T>
py::array_t<T> vec(const std::vector<T>& v, size_t k = static_cast<size_t>(-1)) {
  k = std::min(k, v.size());
  py::array_t<T> out(static_cast<py::ssize_t>(k));
  std::copy(v.begin(), v.begin() + k, out.mutable_data());
  return out;
}

py::tuple select_faces(const Arr& centroids, const Arr& normals, const Arr& pos0, const Arr& R, const Arr& vel,
                       double horizon_s, double step_s, double gantry_half_m, double pad_per_m) {
  need_shape(centroids, {-1, 3}, "centroids");
  need_shape(normals, {centroids.shape(0), 3}, "normals");
  sp::Selection sel;
  sp::select_faces(centroids.shape(0), centroids.data(), normals.data(), snapshot(pos0, R, vel),
                   {horizon_s, step_s, gantry_half_m, pad_per_m}, sel);
  const size_t k = sel.size;
  py::array_t<bool> first(static_cast<py::ssize_t>(k));
  std::copy(sel.first.begin(), sel.first.begin() + k, first.mutable_data());
  return py::make_tuple(vec(sel.idx, k), vec(sel.a, k), vec(sel.b, k), vec(sel.c, k), vec(sel.c0, k), vec(sel.cosphi, k),
                        first);
}

py::array_t<bool> front_clear(const Arr& vertices, const Arr& centroids, const Arr& normals, double tol) {
  need_shape(vertices, {-1, 3}, "vertices");
  need_shape(centroids, {-1, 3}, "centroids");
  need_shape(normals, {centroids.shape(0), 3}, "normals");
  std::vector<uint8_t> out(centroids.shape(0));
  sp::front_clear(vertices.shape(0), vertices.data(), centroids.shape(0), centroids.data(), normals.data(), tol,
                  out.data());
  py::array_t<bool> r(static_cast<py::ssize_t>(out.size()));
  std::copy(out.begin(), out.end(), r.mutable_data());
  return r;
}

py::array_t<float> gauss_row(double x0, double delta, int n, double cutoff) {
  if (n < 0) throw std::invalid_argument("gauss_row: n must be >= 0");
  py::array_t<float> out(n);
  sp::gauss_row(x0, delta, n, cutoff, out.mutable_data(), 1);
  return out;
}

py::tuple density_kernels(const Arr& a, const Arr& b, const Arr& c, double sigma, double s0, double ds, int nS,
                          double vz, double dt, int nT) {
  const py::ssize_t F = a.size();
  need_shape(a, {F}, "a");
  need_shape(b, {F}, "b");
  need_shape(c, {F}, "c");
  if (nS < 1 || nT < 1) throw std::invalid_argument("density_kernels: nS and nT must be >= 1");
  py::array_t<float> Gs({static_cast<py::ssize_t>(nS), F}), Gt({F, static_cast<py::ssize_t>(nT)});
  sp::density_kernels(F, a.data(), b.data(), c.data(), sigma, s0, ds, nS, vz, dt, nT, Gs.mutable_data(),
                      Gt.mutable_data());
  return py::make_tuple(Gs, Gt);
}

py::array_t<double> edge_weights(const std::vector<Arr>& fields, double s0, double ds, double vy, double dt,
                                 int K, const Arr& gpos, const std::vector<int>& moves, int S, double step_s,
                                 bool paint_score, double punish, double flow, const Arr& f) {
  if (fields.empty()) throw std::invalid_argument("edge_weights: no fields");
  const int nS = static_cast<int>(fields[0].shape(0)), nT = static_cast<int>(fields[0].shape(1));
  std::vector<const double*> ptr;
  for (const auto& F : fields) {
    need_shape(F, {nS, nT}, "edge_weights: field");
    ptr.push_back(F.data());
  }
  const int J = static_cast<int>(gpos.size()), D = static_cast<int>(moves.size());
  if (paint_score && static_cast<int>(fields.size()) != D)
    throw std::invalid_argument("edge_weights: edge_score paint needs one field per speed level");
  if (!paint_score && f.size() != D) throw std::invalid_argument("edge_weights: f needs one value per level");
  if (nS < 2 || nT < 1 || K < 1 || S < 1) throw std::invalid_argument("edge_weights: empty grid");
  sp::MapGrid m{s0, ds, vy, dt, nS, nT};
  sp::EdgeParams p{J, D, K, S, gpos.data(), moves.data(), step_s, paint_score, punish, flow, f.data()};
  py::array_t<double> W({static_cast<py::ssize_t>(K), static_cast<py::ssize_t>(J), static_cast<py::ssize_t>(D)});
  sp::edge_weights(m, ptr.data(), p, W.mutable_data());
  return W;
}

py::tuple best_path(const Arr& W, int j0, int m0, int speed_change, const std::vector<int>& moves) {
  need_shape(W, {-1, -1, static_cast<py::ssize_t>(moves.size())}, "W");
  const int K = static_cast<int>(W.shape(0)), J = static_cast<int>(W.shape(1)), D = static_cast<int>(W.shape(2));
  if (j0 < 0 || j0 >= J || m0 < 0 || m0 >= D) throw std::invalid_argument("best_path: start state out of range");
  std::vector<int> levels(K);
  const double total = sp::best_path(W.data(), K, J, D, j0, m0, speed_change, moves.data(), levels.data());
  if (!std::isfinite(total)) throw std::invalid_argument("no feasible path from the start state");
  return py::make_tuple(levels, total);
}

py::tuple simulate_segment(const Arr& centroids, const Arr& normals, const Arr& areas, const Arr& required,
                           const Arr& a, const Arr& b, const Arr& c, const Bool& visible,
                           py::array_t<double, py::array::c_style> paint, const Arr& pos0, const Arr& R,
                           const Arr& vel, double g_start, double g_end, int layer, int fine_steps, double step_s,
                           double sigma, double flow, double punish, double footprint_sigmas) {
  const py::ssize_t F = centroids.shape(0);
  need_shape(centroids, {F, 3}, "centroids");
  need_shape(normals, {F, 3}, "normals");
  for (const Arr* x : {&areas, &required, &a, &b, &c}) need_shape(*x, {F}, "scene arrays");
  need_shape(visible, {F}, "visible");
  need_shape(paint, {F}, "paint");
  if (fine_steps < 1) throw std::invalid_argument("fine_steps must be >= 1");
  std::vector<uint8_t> on(fine_steps);
  sp::SegmentParams p{fine_steps, step_s, sigma, flow, punish, footprint_sigmas, layer, g_start, g_end};
  const double total = sp::simulate_segment(F, centroids.data(), normals.data(), areas.data(), required.data(),
                                            a.data(), b.data(), c.data(), visible.data(), paint.mutable_data(),
                                            snapshot(pos0, R, vel), p, on.data());
  py::array_t<bool> out(fine_steps);
  std::copy(on.begin(), on.end(), out.mutable_data());
  return py::make_tuple(out, total);
}

// The numpy arrays a Session borrows stay referenced here for its lifetime.
struct PySession {
  Arr C, N, A, P;
  Bool clear;
  sp::Session s;
  PySession(Arr C_, Arr N_, Arr A_, Arr P_, Bool clear_)
      : C(std::move(C_)), N(std::move(N_)), A(std::move(A_)), P(std::move(P_)), clear(std::move(clear_)),
        s(check(C, N, A, P, clear), C.data(), N.data(), A.data(), P.data(), clear.data()) {}

  static int64_t check(const Arr& C, const Arr& N, const Arr& A, const Arr& P, const Bool& clear) {
    const py::ssize_t F = C.shape(0);
    need_shape(C, {F, 3}, "centroids");
    need_shape(N, {F, 3}, "normals");
    need_shape(A, {F}, "areas");
    need_shape(P, {F}, "required");
    need_shape(clear, {F}, "front_clear");
    return F;
  }

  py::tuple select(const std::optional<Arr>& paint, const Arr& pos0, const Arr& R, const Arr& vel, double horizon_s,
                   double step_s, double gantry_half_m, double pad_per_m, bool occlusion, double clear_min_cosphi) {
    std::vector<int64_t> idx;
    std::vector<double> c0;
    if (paint) need_shape(*paint, {C.shape(0)}, "paint");
    const double eps = s.select(paint ? paint->data() : nullptr, snapshot(pos0, R, vel), {horizon_s, step_s, gantry_half_m, pad_per_m},
                                occlusion, clear_min_cosphi, idx, c0);
    return py::make_tuple(vec(idx), vec(c0), eps, s.n_selected(), s.n_selected() ? s.min_depth() : 0.0);
  }

  void set_hidden(const Bool& blocked) { s.set_hidden(blocked.data()); }

  py::tuple map_kernels(py::array_t<double, py::array::c_style> paint, double sigma, double flow, double s0,
                        double ds, int nS, double dt, int nT, double vz, bool paint_score, const Arr& speeds) {
    need_shape(paint, {C.shape(0)}, "paint");
    if (nS < 1 || nT < 1) throw std::invalid_argument("map_kernels: nS and nT must be >= 1");
    // "paint" renders only U_m, whose rows are 0 for a face that needs no paint: skip those
    const py::ssize_t L = s.live_faces(paint.data(), paint_score);
    const py::ssize_t nf = paint_score ? speeds.size() : 1;
    py::array_t<float> gsT({L, static_cast<py::ssize_t>(nS)});
    py::array_t<float> r({L, nf * nT});
    const double c_ref = s.map_kernels(sigma, flow, s0, ds, nS, dt, nT, vz, paint_score,
                                       static_cast<int>(speeds.size()), speeds.data(), gsT.mutable_data(),
                                       r.mutable_data());
    return py::make_tuple(gsT, r, c_ref);
  }

  py::tuple segment(py::array_t<double, py::array::c_style> paint, const Arr& pos0, const Arr& R, const Arr& vel,
                    double g_start, double g_end, int layer, int fine_steps, double step_s, double sigma, double flow,
                    double punish, double footprint_sigmas) {
    need_shape(paint, {C.shape(0)}, "paint");
    if (fine_steps < 1) throw std::invalid_argument("fine_steps must be >= 1");
    std::vector<uint8_t> on(fine_steps);
    sp::SegmentParams p{fine_steps, step_s, sigma, flow, punish, footprint_sigmas, layer, g_start, g_end};
    const double total = s.segment(paint.mutable_data(), snapshot(pos0, R, vel), p, on.data());
    py::array_t<bool> out(fine_steps);
    std::copy(on.begin(), on.end(), out.mutable_data());
    return py::make_tuple(out, total);
  }
};

// edge_weights over column blocks of one matrix HU (nS x fields*nT): field f is columns
// f*nT.. ("paint": U_0 .. U_{D-1}; "need": H)
py::array_t<double> edge_weights_hu(const Arr& HU, int nT, double s0, double ds, double vy, double dt, int K,
                                    const Arr& gpos, const std::vector<int>& moves, int S, double step_s,
                                    bool paint_score, double punish, double flow, const Arr& f) {
  need_shape(HU, {-1, -1}, "HU");
  const int nS = static_cast<int>(HU.shape(0));
  const int J = static_cast<int>(gpos.size()), D = static_cast<int>(moves.size());
  const py::ssize_t need_cols = static_cast<py::ssize_t>(nT) * (paint_score ? D : 1);
  if (nT < 1 || HU.shape(1) < need_cols) throw std::invalid_argument("edge_weights_hu: HU has too few columns");
  if (!paint_score && f.size() != D) throw std::invalid_argument("edge_weights_hu: f needs one value per level");
  if (nS < 2 || K < 1 || S < 1) throw std::invalid_argument("edge_weights_hu: empty grid");
  std::vector<const double*> ptr;
  for (int d = 0; d < (paint_score ? D : 1); ++d) ptr.push_back(HU.data() + static_cast<py::ssize_t>(d) * nT);
  sp::MapGrid m{s0, ds, vy, dt, nS, nT, HU.shape(1)};
  sp::EdgeParams p{J, D, K, S, gpos.data(), moves.data(), step_s, paint_score, punish, flow, f.data()};
  py::array_t<double> W({static_cast<py::ssize_t>(K), static_cast<py::ssize_t>(J), static_cast<py::ssize_t>(D)});
  sp::edge_weights(m, ptr.data(), p, W.mutable_data());
  return W;
}

}  // namespace

PYBIND11_MODULE(hhr_spray_ext, m) {
  m.doc() = "Hot loops of the receding-horizon spray planner (hhr.spray.planner's fast path)";
  py::register_exception_translator([](std::exception_ptr p) {
    try {
      if (p) std::rethrow_exception(p);
    } catch (const std::invalid_argument& e) {
      PyErr_SetString(PyExc_ValueError, e.what());
    }
  });
  py::class_<PySession>(m, "Session", "One target's faces across decisions (planner.decide's fast path)")
      .def(py::init<Arr, Arr, Arr, Arr, Bool>(), py::arg("centroids"), py::arg("normals"), py::arg("areas"),
           py::arg("required"), py::arg("front_clear"))
      .def("select", &PySession::select, py::arg("paint"), py::arg("pos0"), py::arg("R"), py::arg("vel"),
           py::arg("horizon_s"), py::arg("step_s"), py::arg("gantry_half_m"), py::arg("pad_per_m"),
           py::arg("occlusion"), py::arg("clear_min_cosphi"),
           "(cast_idx, cast_c0, eps, n_selected, min_depth): the faces that need a line-of-sight ray")
      .def("set_hidden", &PySession::set_hidden, py::arg("blocked"))
      .def("map_kernels", &PySession::map_kernels, py::arg("paint"), py::arg("sigma"), py::arg("flow"),
           py::arg("s0"), py::arg("ds"), py::arg("nS"), py::arg("dt"), py::arg("nT"), py::arg("vz"),
           py::arg("paint_score"), py::arg("speeds"), "(GsT (L,nS), rhs (L,fields*nT), c_ref): the fields (U_m for paint, H for need) are GsT.T @ rhs")
      .def("segment", &PySession::segment, py::arg("paint"), py::arg("pos0"), py::arg("R"), py::arg("vel"),
           py::arg("g_start"), py::arg("g_end"), py::arg("layer"), py::arg("fine_steps"), py::arg("step_s"),
           py::arg("sigma"), py::arg("flow"), py::arg("punish"), py::arg("footprint_sigmas"),
           "(valve on, score); paint (F,) updated in place");
  m.def("edge_weights_hu", &edge_weights_hu, py::arg("HU"), py::arg("nT"), py::arg("s0"), py::arg("ds"),
        py::arg("vy"), py::arg("dt"), py::arg("K"), py::arg("gpos"), py::arg("moves"), py::arg("S"),
        py::arg("step_s"), py::arg("paint_score"), py::arg("punish"), py::arg("flow"), py::arg("f"),
        "W (K,J,D) from the fields as column blocks of HU");
  m.def("select_faces", &select_faces, py::arg("centroids"), py::arg("normals"), py::arg("pos0"), py::arg("R"),
        py::arg("vel"), py::arg("horizon_s"), py::arg("step_s"), py::arg("gantry_half_m"), py::arg("pad_per_m"),
        "(idx, a, b, c, c0, cosphi, first) of the faces the horizon can reach");
  m.def("front_clear", &front_clear, py::arg("vertices"), py::arg("centroids"), py::arg("normals"),
        py::arg("tol"), "(F,) bool: no vertex lies more than tol in front of the face's plane");
  m.def("gauss_row", &gauss_row, py::arg("x0"), py::arg("delta"), py::arg("n"), py::arg("cutoff"),
        "exp(-(x0 + k delta)^2) for k < n, 0 where the square >= cutoff (float32)");
  m.def("density_kernels", &density_kernels, py::arg("a"), py::arg("b"), py::arg("c"), py::arg("sigma"),
        py::arg("s0"), py::arg("ds"), py::arg("nS"), py::arg("vz"), py::arg("dt"), py::arg("nT"),
        "(Gs (nS,F), Gt (F,nT)) float32: the density map's separable kernels");
  m.def("edge_weights", &edge_weights, py::arg("fields"), py::arg("s0"), py::arg("ds"), py::arg("vy"),
        py::arg("dt"), py::arg("K"), py::arg("gpos"), py::arg("moves"), py::arg("S"), py::arg("step_s"),
        py::arg("paint_score"), py::arg("punish"), py::arg("flow"), py::arg("f"), "W (K,J,D)");
  m.def("best_path", &best_path, py::arg("W"), py::arg("j0"), py::arg("m0"), py::arg("speed_change"),
        py::arg("moves"), "(levels, total): the exact DP over the layered graph");
  m.def("simulate_segment", &simulate_segment, py::arg("centroids"), py::arg("normals"), py::arg("areas"),
        py::arg("required"), py::arg("a"), py::arg("b"), py::arg("c"), py::arg("visible"), py::arg("paint"),
        py::arg("pos0"), py::arg("R"), py::arg("vel"), py::arg("g_start"), py::arg("g_end"), py::arg("layer"),
        py::arg("fine_steps"), py::arg("step_s"), py::arg("sigma"), py::arg("flow"), py::arg("punish"),
        py::arg("footprint_sigmas"), "(valve on (n,) bool, score); paint (F,) float64 updated in place");
}
