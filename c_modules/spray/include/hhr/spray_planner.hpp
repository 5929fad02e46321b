// The hot loops of the receding-horizon spray planner (thesis ch. 6.2), as plain C++
// over flat arrays. py_modules/hhr/spray/planner.py holds the reference in numpy and
// calls these through the hhr_spray_ext binding; every function here does what the
// numpy function of the same name does (tests/py_modules/spray/test_planner_fast.py
// holds them together, decision by decision).
//
// Conventions: 3-vectors are double[3]; R is R_world_nozzle row-major (R[3*i + j]),
// its columns the spray axis, the gantry axis and the sweep axis; arrays of points
// are (n, 3) row-major.
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

#include <Eigen/Core>

namespace hhr::spray {

struct Snapshot {
  double pos0[3];   // world nozzle position with the carriage at 0, at t = 0
  double R[9];      // R_world_nozzle, row-major
  double vel[3];    // world velocity of the body
};

// prepare(): the faces the nozzle can reach within the horizon.
struct SelectParams {
  double horizon_s;        // horizon_steps * step_s
  double step_s;           // one layer
  double gantry_half_m;    // gantry_span_m / 2
  double pad_per_m;        // footprint_sigmas * sigma_rad (pad = this * depth)
};

// The first `size` entries of each array are the selected faces (the arrays are kept at
// the number of faces, so that a selection allocates nothing after the first).
struct Selection {
  std::size_t size = 0;
  std::vector<int64_t> idx;
  std::vector<double> a, b, c, c0, cosphi;
  std::vector<uint8_t> first;   // within the first segment's reach (line of sight matters there)
  void resize_capacity(std::size_t n) {
    if (idx.size() >= n) return;
    idx.resize(n);
    for (auto* v : {&a, &b, &c, &c0, &cosphi}) v->resize(n);
    first.resize(n);
  }
};

// mark (n,) or nullptr: only faces with mark[i] != 0 are looked at (a cull that can only
// drop faces the test would reject anyway); the output stays in ascending face order.
void select_faces(int64_t n, const double* centroids, const double* normals, const Snapshot& snap,
                  const SelectParams& p, Selection& out, const uint8_t* mark = nullptr);

// Faces bucketed on a uniform grid of their centroids, each bucket with a bounding
// sphere, so a selection can skip whole buckets out of the horizon's reach.
struct Buckets {
  std::vector<double> centre, radius;        // (B,3), (B,)
  std::vector<int64_t> start, faces;         // faces of bucket k: faces[start[k] .. start[k+1])
  void build(int64_t n, const double* centroids, double cell_m);
  // mark[i] = 1 for the faces of every bucket that may hold a selected face
  void cull(const Snapshot& snap, const SelectParams& p, uint8_t* mark) const;
};

// For each face: nothing of the mesh lies in front of its plane (every vertex v has
// (v - centroid)·normal <= tol), so no ray leaving it to the front can hit the mesh.
void front_clear(int64_t n_vertices, const double* vertices, int64_t n_faces, const double* centroids,
                 const double* normals, double tol, uint8_t* out);

// x[i] = exp(x[i]) by glibc's vector exp (libmvec): 4 lanes where the CPU has AVX2 (and
// avx2_if_present), else 2 (SSE2, every x86-64); within 4 ulp of std::exp, 2-3x faster.
void exp_inplace(double* x, std::size_t n, bool avx2_if_present = true);

// exp(-(x0 + k*delta)^2) for k = 0..n-1, 0 where the square is >= cutoff; computed
// from the peak outwards with a multiplicative recurrence (4 exps instead of n),
// relative error ~1e-14 (far below the float32 the map is kept in).
void gauss_row(double x0, double delta, int n, double cutoff, float* out, int64_t stride);

// gauss_row for many rows: add() each row (its sample nearest the peak and the four exponents
// of its recurrence), exponentiate() all of them in one pass of glibc's vector exp, then
// fill() each row (row r = the r-th add since clear()).
class GaussBatch {
 public:
  void add(double x0, double delta, int n, double cutoff);
  void exponentiate();
  void fill(std::size_t row, float* out, int64_t stride) const;
  void clear();

 private:
  struct Row {
    double x0, delta, xp, cutoff;
    int n, kp;
    bool on;
  };
  std::vector<Row> rows_;
  std::vector<double> e_;   // 4 per row: g_p, e^{-2δ²}, r down, r up (exponents until exponentiate())
};

// The density map's two separable kernels (planner.density_map):
// Gs[n, i] = exp(-((a_i - s_n) k_i)^2), s_n = s0 + n ds; Gt[i, l] = exp(-((b_i - vz t_l) k_i)^2),
// t_l = l dt; k_i = 1 / (sqrt(2) sigma c_i); both 0 where the square >= 30.
void density_kernels(int64_t F, const double* a, const double* b, const double* c, double sigma, double s0,
                     double ds, int nS, double vz, double dt, int nT, float* Gs, float* Gt);

struct MapGrid {
  double s0, ds, vy, dt;   // sheared gantry grid s = g + vy t, time step of the map
  int nS, nT;
  int64_t stride = 0;      // between rows of a field (0: nT); fields may be column blocks of one matrix
};

// Bilinear sample of field F (nS x nT, row-major) at gantry g and time t (DensityMap.sample).
double sample(const MapGrid& m, const double* F, double g, double t);

struct EdgeParams {
  int J, D, K, S;                 // positions, speed levels, layers, samples per edge
  const double* gpos;             // (J,) gantry positions
  const int* moves;               // (D,) quanta per layer at each level
  double step_s;
  bool paint_score;               // edge_score "paint" (else "need")
  double punish, flow;
  const double* f;                // (D,) eq. 6.3 dose at unit distance, for "need"
};

// edge_weights(): W[k, j, m] (K x J x D). fields: "need" reads fields[0] (H), "paint" fields[m] (U_m).
void edge_weights(const MapGrid& m, const double* const* fields, const EdgeParams& p, double* W);

// best_path(): exact DP over the layered graph; returns the total (-inf: no feasible path).
double best_path(const double* W, int K, int J, int D, int j0, int m0, int speed_change, const int* moves,
                 int* levels);

struct SegmentParams {
  int fine_steps;
  double step_s, sigma, flow, punish, footprint_sigmas;
  int layer;
  double g_start, g_end;
};

// simulate_segment(): the dense simulation of one layer's segment (Alg. 5, eq. 6.6-6.7)
// over the scene's F faces; paint (F,) is updated in place; on (fine_steps,) the valve.
double simulate_segment(int64_t F, const double* centroids, const double* normals, const double* areas,
                        const double* required, const double* a, const double* b, const double* c,
                        const uint8_t* visible, double* paint, const Snapshot& snap, const SegmentParams& p,
                        uint8_t* on);

// simulate_segment()'s working arrays, kept by a caller that simulates many segments.
struct SegmentScratch {
  std::vector<int64_t> ii;   // the faces near the segment
  Eigen::ArrayXd cx, cy, cz, nx, ny, nz, area, need, h, r0, r1, r2, lc, rho2, q2, cosphi, out;
  Eigen::ArrayXXd dens;      // (near faces, fine_steps): column s is step s's density
};

// The same over the faces idx[q] (q < F) of a selection whose a, b, c, visible are per q
// (idx == nullptr: q itself).
double simulate_segment_on(std::size_t F, const int64_t* idx, const double* centroids, const double* normals,
                           const double* areas, const double* required, const double* a, const double* b,
                           const double* c, const uint8_t* visible, double* paint, const Snapshot& snap,
                           const SegmentParams& p, uint8_t* on, SegmentScratch& scratch);

// One target's faces, kept across decisions, and one decision's selection: what
// planner.decide(impl="fast") runs, without building the per-face arrays in Python.
// The arrays are borrowed (the binding keeps the numpy arrays alive).
class Session {
 public:
  Session(int64_t n, const double* centroids, const double* normals, const double* areas, const double* required,
          const uint8_t* front_clear)
      : n_(n), C_(centroids), N_(normals), A_(areas), P_(required), clear_(front_clear) {
    buckets_.build(n, centroids, 0.03);
    mark_.resize(n);
  }

  // prepare(): select the faces, and list those that need a line-of-sight ray (the
  // reference's test set minus the faces nothing can hide, at cos phi >= clear_min_cosphi).
  // paint == nullptr: every selected face is tested. Returns the reference's eps.
  double select(const double* paint, const Snapshot& snap, const SelectParams& p, bool occlusion,
                double clear_min_cosphi, std::vector<int64_t>& cast_idx, std::vector<double>& cast_c0);
  void set_hidden(const uint8_t* blocked);   // for the faces of cast_idx, in order
  int64_t n_selected() const { return static_cast<int64_t>(sel_.size); }
  double min_depth() const;

  // density_map(), in two steps so the caller can allocate the outputs: live_faces()
  // finds the L faces with W = A cos(phi) need visible != 0 (needy_only: and need > 0, the
  // only faces whose U_m rows are not 0); map_kernels() fills
  // GsT (L x nS, i.e. Gs transposed) and rhs (L x fields*nT), float32, and returns
  // c_ref. Fields: "need" score H only; "paint" score U_m only, one per level of
  // surface speed speeds[m] (the edges read nothing else).
  int64_t live_faces(const double* paint, bool needy_only = false);
  double map_kernels(double sigma, double flow, double s0, double ds, int nS, double dt, int nT, double vz,
                     bool paint_score, int n_speeds, const double* speeds, float* GsT, float* rhs);

  // simulate_segment() on the selection; paint is the full (n,) array, updated in place.
  double segment(double* paint, const Snapshot& snap, const SegmentParams& p, uint8_t* on);

  const Selection& selection() const { return sel_; }

 private:
  int64_t n_;
  const double *C_, *N_, *A_, *P_;
  const uint8_t* clear_;
  Selection sel_;
  std::vector<uint8_t> visible_, cast_;
  std::vector<int64_t> live_;
  std::vector<double> Wl_, needl_;
  SegmentScratch seg_;
  GaussBatch gauss_;
  Buckets buckets_;
  std::vector<uint8_t> mark_;
};

}  // namespace hhr::spray
