// See include/hhr/spray_planner.hpp. Each function mirrors the numpy function of the
// same name in py_modules/hhr/spray/planner.py, operation for operation where the
// result could depend on it (comparisons against thresholds, tie-breaking).
#include "hhr/spray_planner.hpp"

#include <algorithm>
#include <utility>
#include <cmath>
#include <limits>

#include <immintrin.h>

namespace hhr::spray {

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kPi = 3.14159265358979323846;

inline double Rc(const Snapshot& s, int i, int j) { return s.R[3 * i + j]; }

// v = R^T vel: the body velocity in the nozzle frame.
inline void nozzle_velocity(const Snapshot& s, double v[3]) {
  for (int j = 0; j < 3; ++j) v[j] = Rc(s, 0, j) * s.vel[0] + Rc(s, 1, j) * s.vel[1] + Rc(s, 2, j) * s.vel[2];
}

// glibc's vector exp (libmvec), 2 lanes (SSE2) and 4 (AVX2)
extern "C" __m128d _ZGVbN2v_exp(__m128d);
extern "C" __m256d _ZGVdN4v_exp(__m256d);

__attribute__((target("avx2,fma"))) void exp_avx2(double* x, size_t n) {
  size_t i = 0;
  for (; i + 4 <= n; i += 4) _mm256_storeu_pd(x + i, _ZGVdN4v_exp(_mm256_loadu_pd(x + i)));
  if (i < n) {
    double tail[4] = {0, 0, 0, 0};
    std::copy(x + i, x + n, tail);
    _mm256_storeu_pd(tail, _ZGVdN4v_exp(_mm256_loadu_pd(tail)));
    std::copy(tail, tail + (n - i), x + i);
  }
}

void exp_sse2(double* x, size_t n) {
  size_t i = 0;
  for (; i + 2 <= n; i += 2) _mm_storeu_pd(x + i, _ZGVbN2v_exp(_mm_loadu_pd(x + i)));
  if (i < n) {
    double tail[2] = {x[i], 0};
    _mm_storeu_pd(tail, _ZGVbN2v_exp(_mm_loadu_pd(tail)));
    x[i] = tail[0];
  }
}

// One face's two rows of the density map's kernels (density_kernels), added to a batch:
// Gs over the gantry samples s_n = s0 + n ds, then Gt over the times t_l = l dt.
void add_face_rows(GaussBatch& batch, double a, double b, double c, double sigma, double s0, double ds, int nS,
                   double vz, double dt, int nT) {
  const double k = 1.0 / (std::sqrt(2.0) * sigma * c);
  // x_n = (a - s_n) k with s_n = s0 + n ds: x0 = (a - s0) k, step -ds k
  batch.add((a - s0) * k, -ds * k, nS, 30.0);
  // x_l = (b - vz t_l) k with t_l = l dt
  batch.add(b * k, -vz * dt * k, nT, 30.0);
}

}  // namespace

void select_faces(int64_t n, const double* centroids, const double* normals, const Snapshot& snap,
                  const SelectParams& p, Selection& out, const uint8_t* mark) {
  out.resize_capacity(static_cast<size_t>(n));
  double v[3];
  nozzle_velocity(snap, v);
  const double T = p.horizon_s;
  const double ylo = -p.gantry_half_m + std::min(0.0, v[1] * T), yhi = p.gantry_half_m + std::max(0.0, v[1] * T);
  const double zlo = std::min(0.0, v[2] * T), zhi = std::max(0.0, v[2] * T);
  const double zs = std::max(0.0, v[2] * p.step_s), zf = std::min(0.0, v[2] * p.step_s);
  const bool sweeping = std::abs(v[2]) > 1e-9;
  const double R00 = Rc(snap, 0, 0), R10 = Rc(snap, 1, 0), R20 = Rc(snap, 2, 0);
  const double R01 = Rc(snap, 0, 1), R11 = Rc(snap, 1, 1), R21 = Rc(snap, 2, 1);
  const double R02 = Rc(snap, 0, 2), R12 = Rc(snap, 1, 2), R22 = Rc(snap, 2, 2);
  int64_t* o_idx = out.idx.data();
  double *o_a = out.a.data(), *o_b = out.b.data(), *o_c = out.c.data(), *o_c0 = out.c0.data();
  double* o_cos = out.cosphi.data();
  uint8_t* o_first = out.first.data();
  size_t k = 0;
  // every face is written at slot k and kept by k += keep: no branch on the test, whose
  // outcome a plate's faces make unpredictable
  for (int64_t i = 0; i < n; ++i) {
    if (mark && !mark[i]) continue;
    const double* x = centroids + 3 * i;
    const double* nm = normals + 3 * i;
    const double cosphi = -(nm[0] * R00 + nm[1] * R10 + nm[2] * R20);
    const double d0 = x[0] - snap.pos0[0], d1 = x[1] - snap.pos0[1], d2 = x[2] - snap.pos0[2];
    const double c0 = d0 * R00 + d1 * R10 + d2 * R20;
    const double a = d0 * R01 + d1 * R11 + d2 * R21;
    const double b = d0 * R02 + d1 * R12 + d2 * R22;
    const double tstar = sweeping ? std::clamp(b / v[2], 0.0, T) : 0.0;
    const double c = c0 - v[0] * tstar;
    const double pad = p.pad_per_m * std::max(c, 0.0);
    const bool keep = (cosphi > 0) & (c > 1e-3) & (a > ylo - pad) & (a < yhi + pad) & (b > zlo - pad) &
                      (b < zhi + pad);
    o_idx[k] = i;
    o_a[k] = a;
    o_b[k] = b;
    o_c[k] = c;
    o_c0[k] = c0;
    o_cos[k] = cosphi;
    o_first[k] = (b > zf - pad) & (b < zs + pad);
    k += keep;
  }
  out.size = k;
}

void Buckets::build(int64_t n, const double* centroids, double cell_m) {
  std::vector<std::pair<int64_t, int64_t>> keyed(n);   // (cell key, face)
  for (int64_t i = 0; i < n; ++i) {
    int64_t k[3];
    for (int d = 0; d < 3; ++d) k[d] = static_cast<int64_t>(std::floor(centroids[3 * i + d] / cell_m)) & 0xfffff;
    keyed[i] = {(k[0] << 40) | (k[1] << 20) | k[2], i};
  }
  std::sort(keyed.begin(), keyed.end());
  centre.clear();
  radius.clear();
  start.clear();
  faces.resize(n);
  for (int64_t a = 0; a < n;) {
    int64_t b = a;
    double m[3] = {0, 0, 0};
    while (b < n && keyed[b].first == keyed[a].first) {
      faces[b] = keyed[b].second;
      for (int d = 0; d < 3; ++d) m[d] += centroids[3 * keyed[b].second + d];
      ++b;
    }
    for (double& x : m) x /= static_cast<double>(b - a);
    double r = 0;
    for (int64_t q = a; q < b; ++q) {
      const double* x = centroids + 3 * faces[q];
      r = std::max(r, std::sqrt((x[0] - m[0]) * (x[0] - m[0]) + (x[1] - m[1]) * (x[1] - m[1]) +
                                (x[2] - m[2]) * (x[2] - m[2])));
    }
    start.push_back(a);
    centre.insert(centre.end(), m, m + 3);
    radius.push_back(r * (1 + 1e-9) + 1e-12);
    a = b;
  }
  start.push_back(n);
}

void Buckets::cull(const Snapshot& snap, const SelectParams& p, uint8_t* mark) const {
  double v[3];
  nozzle_velocity(snap, v);
  const double T = p.horizon_s;
  const double ylo = -p.gantry_half_m + std::min(0.0, v[1] * T), yhi = p.gantry_half_m + std::max(0.0, v[1] * T);
  const double zlo = std::min(0.0, v[2] * T), zhi = std::max(0.0, v[2] * T);
  const double slack = 1e-9;   // beyond any rounding of the per-face values
  const size_t B = radius.size();
  for (size_t k = 0; k < B; ++k) {
    const double* x = centre.data() + 3 * k;
    const double d0 = x[0] - snap.pos0[0], d1 = x[1] - snap.pos0[1], d2 = x[2] - snap.pos0[2];
    const double c0 = d0 * Rc(snap, 0, 0) + d1 * Rc(snap, 1, 0) + d2 * Rc(snap, 2, 0);
    const double a = d0 * Rc(snap, 0, 1) + d1 * Rc(snap, 1, 1) + d2 * Rc(snap, 2, 1);
    const double b = d0 * Rc(snap, 0, 2) + d1 * Rc(snap, 1, 2) + d2 * Rc(snap, 2, 2);
    const double r = radius[k] + slack;
    // a face of the bucket has c0, a, b within r of these (a rotation keeps distances),
    // and c = c0 - v0 tstar with tstar in [0, T]
    const double c_hi = c0 + r + std::max(0.0, -v[0] * T), c_hi2 = c0 + r + std::max(0.0, -v[0]) * T;
    const double pad = p.pad_per_m * std::max(std::max(c_hi, c_hi2), 0.0) + slack;
    const bool maybe = (c0 + r + std::abs(v[0]) * T > 1e-3) && (a - r < yhi + pad) && (a + r > ylo - pad) &&
                       (b - r < zhi + pad) && (b + r > zlo - pad);
    const uint8_t val = maybe ? 1 : 0;
    for (int64_t q = start[k]; q < start[k + 1]; ++q) mark[faces[q]] = val;
  }
}

void front_clear(int64_t n_vertices, const double* vertices, int64_t n_faces, const double* centroids,
                 const double* normals, double tol, uint8_t* out) {
  for (int64_t f = 0; f < n_faces; ++f) {
    const double* c = centroids + 3 * f;
    const double* nm = normals + 3 * f;
    const double off = nm[0] * c[0] + nm[1] * c[1] + nm[2] * c[2] + tol;
    bool clear = true;
    for (int64_t k = 0; k < n_vertices && clear; ++k) {
      const double* v = vertices + 3 * k;
      clear = nm[0] * v[0] + nm[1] * v[1] + nm[2] * v[2] <= off;
    }
    out[f] = clear;
  }
}

void exp_inplace(double* x, std::size_t n, bool avx2_if_present) {
  static const bool avx2 = __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
  if (avx2 && avx2_if_present)
    exp_avx2(x, n);
  else
    exp_sse2(x, n);
}

void GaussBatch::add(double x0, double delta, int n, double cutoff) {
  Row r{x0, delta, 0.0, cutoff, n, 0, false};
  double e[4] = {0, 0, 0, 0};   // gp, e^{-2δ²}, r going down, r going up
  if (n > 0) {
    r.kp = std::clamp(delta != 0 ? static_cast<int>(std::lround(-x0 / delta)) : 0, 0, n - 1);
    r.xp = x0 + r.kp * delta;
    // even the sample nearest the peak beyond the cutoff: the rest is farther, all 0
    r.on = r.xp * r.xp < cutoff;
    if (r.on) {
      e[0] = -r.xp * r.xp;
      e[1] = -2 * delta * delta;
      for (int i = 0; i < 2; ++i) {
        const double d = (i ? 1 : -1) * delta;   // step in x when k moves down / up
        e[2 + i] = -(2 * r.xp * d + d * d);
      }
    }
  }
  rows_.push_back(r);
  e_.insert(e_.end(), e, e + 4);
}

void GaussBatch::exponentiate() { exp_inplace(e_.data(), e_.size()); }

void GaussBatch::clear() {
  rows_.clear();
  e_.clear();
}

void GaussBatch::fill(size_t row, float* out, int64_t stride) const {
  const Row& r = rows_[row];
  for (int k = 0; k < r.n; ++k) out[k * stride] = 0.0f;
  if (!r.on) return;
  const double* e = e_.data() + 4 * row;
  out[r.kp * stride] = static_cast<float>(e[0]);
  // how far each way the samples stay within the cutoff (x² grows monotonically away from
  // the peak, so the rest is 0 too); counted first, so the two recurrences below can run side
  // by side: each is a chain of dependent products, two keep the multiplier busy
  const auto inside = [&](int k) { const double x = r.x0 + k * r.delta; return x * x < r.cutoff; };
  int down = 0, up = 0;
  while (r.kp - down - 1 >= 0 && inside(r.kp - down - 1)) ++down;
  while (r.kp + up + 1 < r.n && inside(r.kp + up + 1)) ++up;
  double gd = e[0], rd = e[2], gu = e[0], ru = e[3];
  const double cst = e[1];
  float* o = out + r.kp * stride;
  const int both = std::min(down, up);
  int j = 1;
  for (; j <= both; ++j) {
    gd *= rd;
    rd *= cst;
    gu *= ru;
    ru *= cst;
    o[-j * stride] = static_cast<float>(gd);
    o[j * stride] = static_cast<float>(gu);
  }
  for (int jd = j; jd <= down; ++jd) {
    gd *= rd;
    rd *= cst;
    o[-jd * stride] = static_cast<float>(gd);
  }
  for (int ju = j; ju <= up; ++ju) {
    gu *= ru;
    ru *= cst;
    o[ju * stride] = static_cast<float>(gu);
  }
}

void gauss_row(double x0, double delta, int n, double cutoff, float* out, int64_t stride) {
  GaussBatch batch;
  batch.add(x0, delta, n, cutoff);
  batch.exponentiate();
  batch.fill(0, out, stride);
}

void density_kernels(int64_t F, const double* a, const double* b, const double* c, double sigma, double s0,
                     double ds, int nS, double vz, double dt, int nT, float* Gs, float* Gt) {
  GaussBatch batch;
  for (int64_t i = 0; i < F; ++i) add_face_rows(batch, a[i], b[i], c[i], sigma, s0, ds, nS, vz, dt, nT);
  batch.exponentiate();
  for (int64_t i = 0; i < F; ++i) {
    batch.fill(2 * i, Gs + i, F);
    batch.fill(2 * i + 1, Gt + i * nT, 1);
  }
}

double sample(const MapGrid& m, const double* F, double g, double t) {
  const double fs = std::clamp((g + m.vy * t - m.s0) / m.ds, 0.0, m.nS - 1.000001);
  const double ft = std::clamp(t / m.dt, 0.0, m.nT - 1.000001);
  const int64_t i = static_cast<int64_t>(fs), j = static_cast<int64_t>(ft);
  const double x = fs - i, y = ft - j;
  const int64_t st = m.stride ? m.stride : m.nT;
  const int64_t flat = i * st + j;
  const double w00 = (1 - x) * (1 - y), w10 = x * (1 - y), w01 = (1 - x) * y, w11 = x * y;
  return w00 * F[flat] + w10 * F[flat + st] + w01 * F[flat + 1] + w11 * F[flat + st + 1];
}

void edge_weights(const MapGrid& m, const double* const* fields, const EdgeParams& p, double* W) {
  const int J = p.J, D = p.D, K = p.K, S = p.S;
  for (int k = 0; k < K; ++k) {
    for (int j = 0; j < J; ++j) {
      for (int d = 0; d < D; ++d) {
        double& out = W[(static_cast<int64_t>(k) * J + j) * D + d];
        const int jend = j + p.moves[d];
        if (jend < 0 || jend >= J) {
          out = -kInf;
          continue;
        }
        const double* F = p.paint_score ? fields[d] : fields[0];
        double sum = 0;
        for (int s = 0; s < S; ++s) {
          const double fr = (s + 0.5) / S;
          const double g = p.gpos[j] + (p.gpos[jend] - p.gpos[j]) * fr;
          const double t = (k + fr) * p.step_s;
          const double val = sample(m, F, g, t);
          double w;
          if (p.paint_score) {
            const double u = std::clamp(val, 0.0, 1.0);
            w = std::max(u - p.punish * (1 - u), 0.0) * p.flow * p.step_s / S;
          } else {
            w = p.f[d] < val ? val : 0.0;
          }
          sum += w;
        }
        out = sum / S - 1e-15 * std::abs(p.moves[d]);
      }
    }
  }
}

double best_path(const double* W, int K, int J, int D, int j0, int m0, int speed_change, const int* moves,
                 int* levels) {
  std::vector<double> V(static_cast<size_t>(J) * D, -kInf), Vn(V.size());
  std::vector<int> back_j(static_cast<size_t>(K) * J * D, 0), back_m(back_j.size(), 0);
  V[static_cast<size_t>(j0) * D + m0] = 0.0;
  for (int k = 0; k < K; ++k) {
    std::fill(Vn.begin(), Vn.end(), -kInf);
    for (int m = 0; m < D; ++m) {
      const int lo = std::max(0, m - speed_change), hi = std::min(D - 1, m + speed_change);
      for (int j = std::max(0, -moves[m]); j < std::min(J, J - moves[m]); ++j) {
        // best incoming level (first of the maxima, as np.argmax)
        int bm = lo;
        double bv = V[static_cast<size_t>(j) * D + lo];
        for (int mi = lo + 1; mi <= hi; ++mi) {
          const double x = V[static_cast<size_t>(j) * D + mi];
          if (x > bv) {
            bv = x;
            bm = mi;
          }
        }
        const int je = j + moves[m];
        Vn[static_cast<size_t>(je) * D + m] = bv + W[(static_cast<int64_t>(k) * J + j) * D + m];
        back_j[(static_cast<size_t>(k) * J + je) * D + m] = j;
        back_m[(static_cast<size_t>(k) * J + je) * D + m] = bm;
      }
    }
    std::swap(V, Vn);
  }
  size_t best = 0;
  for (size_t q = 1; q < V.size(); ++q)
    if (V[q] > V[best]) best = q;
  const double total = V[best];
  if (!std::isfinite(total)) return total;
  int je = static_cast<int>(best / D), m = static_cast<int>(best % D);
  for (int k = K - 1; k >= 0; --k) {
    levels[k] = m;
    const size_t q = (static_cast<size_t>(k) * J + je) * D + m;
    je = back_j[q];
    m = back_m[q];
  }
  return total;
}

double simulate_segment(int64_t F, const double* centroids, const double* normals, const double* areas,
                        const double* required, const double* a, const double* b, const double* c,
                        const uint8_t* visible, double* paint, const Snapshot& snap, const SegmentParams& p,
                        uint8_t* on) {
  SegmentScratch w;
  return simulate_segment_on(static_cast<size_t>(F), nullptr, centroids, normals, areas, required, a, b, c, visible,
                             paint, snap, p, on, w);
}

double simulate_segment_on(std::size_t F, const int64_t* idx, const double* centroids, const double* normals,
                           const double* areas, const double* required, const double* a, const double* b,
                           const double* c, const uint8_t* visible, double* paint, const Snapshot& snap,
                           const SegmentParams& p, uint8_t* on, SegmentScratch& w) {
  const int n = p.fine_steps;
  const double dt = p.step_s / n;
  const double t0 = p.layer * p.step_s;
  double v[3];
  nozzle_velocity(snap, v);
  std::vector<double> tm(n), gm(n);
  double lat_lo = kInf, lat_hi = -kInf, lon_lo = kInf, lon_hi = -kInf;
  for (int s = 0; s < n; ++s) {
    const double fr = (s + 0.5) / n;
    tm[s] = t0 + fr * p.step_s;
    gm[s] = p.g_start + (p.g_end - p.g_start) * fr;
    const double lat = gm[s] + v[1] * tm[s], lon = v[2] * tm[s];
    lat_lo = std::min(lat_lo, lat);
    lat_hi = std::max(lat_hi, lat);
    lon_lo = std::min(lon_lo, lon);
    lon_hi = std::max(lon_hi, lon);
  }
  const double sig = p.sigma * p.footprint_sigmas;
  // w.ii: the faces near the segment, as indices into centroids, normals, areas, required and
  // paint (idx[q], or q itself without idx; a, b, c, visible are per q)
  w.ii.clear();
  for (size_t q = 0; q < F; ++q) {
    const double pad = sig * c[q];
    if (a[q] > lat_lo - pad && a[q] < lat_hi + pad && b[q] > lon_lo - pad && b[q] < lon_hi + pad && visible[q])
      w.ii.push_back(idx ? idx[q] : static_cast<int64_t>(q));
  }
  const Eigen::Index m = static_cast<Eigen::Index>(w.ii.size());
  // the near faces' values side by side (structure of arrays), so that the density below
  // runs over whole arrays: Eigen's packets for sqrt and division, glibc's vector exp
  for (auto* x : {&w.cx, &w.cy, &w.cz, &w.nx, &w.ny, &w.nz, &w.area, &w.need, &w.h, &w.r0, &w.r1, &w.r2, &w.lc,
                  &w.rho2, &w.q2, &w.cosphi, &w.out})
    x->resize(m);
  w.dens.resize(m, n);
  for (Eigen::Index q = 0; q < m; ++q) {
    const int64_t i = w.ii[q];
    w.cx[q] = centroids[3 * i];
    w.cy[q] = centroids[3 * i + 1];
    w.cz[q] = centroids[3 * i + 2];
    w.nx[q] = normals[3 * i];
    w.ny[q] = normals[3 * i + 1];
    w.nz[q] = normals[3 * i + 2];
    w.area[q] = areas[i];
    w.need[q] = required[i];
    w.h[q] = paint[i];
  }
  const double amount = p.flow * dt;
  const double norm = 2 * kPi * p.sigma * p.sigma;
  const double sig2 = p.sigma * p.sigma;
  const double R00 = Rc(snap, 0, 0), R10 = Rc(snap, 1, 0), R20 = Rc(snap, 2, 0);
  const double R01 = Rc(snap, 0, 1), R11 = Rc(snap, 1, 1), R21 = Rc(snap, 2, 1);
  const double R02 = Rc(snap, 0, 2), R12 = Rc(snap, 1, 2), R22 = Rc(snap, 2, 2);
  for (int s = 0; s < n; ++s) {
    double pos[3];
    for (int d = 0; d < 3; ++d) pos[d] = snap.pos0[d] + tm[s] * snap.vel[d] + gm[s] * Rc(snap, d, 1);
    // expected_density(): the same operations, in the same order, as the scalar model
    w.r0 = w.cx - pos[0];
    w.r1 = w.cy - pos[1];
    w.r2 = w.cz - pos[2];
    w.lc = w.r0 * R00 + w.r1 * R10 + w.r2 * R20;
    w.q2 = ((w.r0 * R01 + w.r1 * R11 + w.r2 * R21) / w.lc).square() +
           ((w.r0 * R02 + w.r1 * R12 + w.r2 * R22) / w.lc).square();
    w.rho2 = (w.r0 * w.r0 + w.r1 * w.r1 + w.r2 * w.r2).max(1e-300);
    w.cosphi = -(w.r0 * w.nx + w.r1 * w.ny + w.r2 * w.nz) / w.rho2.sqrt();
    const auto f = 1 + w.q2;
    w.out = -(0.5 * w.q2 / sig2).min(500.0);
    exp_inplace(w.out.data(), static_cast<size_t>(m));
    w.out = w.out / norm * (f * f.sqrt()) * w.cosphi / w.rho2;
    // (a loop, not Eigen's select(), which evaluates one coefficient at a time in Eigen 3.4)
    double* col = w.dens.col(s).data();
    for (Eigen::Index q = 0; q < m; ++q) col[q] = (w.lc[q] > 1e-6 && w.cosphi[q] > 0) ? amount * w.out[q] : 0.0;
  }
  double total = 0;
  for (int s = 0; s < n; ++s) {
    const double* ds_ = w.dens.col(s).data();
    double good = 0, bad = 0;
    for (Eigen::Index q = 0; q < m; ++q) {
      const double A = w.area[q];
      const double qv = ds_[q] * A;
      const double useful = std::min(qv, std::max((w.need[q] - w.h[q]) * A, 0.0));
      good += useful;
      bad += qv - useful;
    }
    const double score = good - p.punish * bad;
    on[s] = score > 0;
    if (score > 0) {
      total += score;
      w.h += w.dens.col(s);
    }
  }
  for (Eigen::Index q = 0; q < m; ++q) paint[w.ii[q]] = w.h[q];
  return total;
}

double Session::select(const double* paint, const Snapshot& snap, const SelectParams& p, bool occlusion,
                       double clear_min_cosphi, std::vector<int64_t>& cast_idx, std::vector<double>& cast_c0) {
  buckets_.cull(snap, p, mark_.data());
  select_faces(n_, C_, N_, snap, p, sel_, mark_.data());
  const size_t m = sel_.size;
  visible_.assign(m, 1);
  cast_.assign(m, 0);
  cast_idx.clear();
  cast_c0.clear();
  double cmax = 0;
  bool any_test = false;
  if (occlusion) {
    for (size_t q = 0; q < m; ++q) {
      const int64_t i = sel_.idx[q];
      const bool test = paint == nullptr || sel_.first[q] || P_[i] != paint[i];
      if (!test) continue;
      any_test = true;
      for (int d = 0; d < 3; ++d) cmax = std::max(cmax, std::abs(C_[3 * i + d]));
      if (clear_ && clear_[i] && sel_.cosphi[q] >= clear_min_cosphi) continue;
      cast_[q] = 1;
      cast_idx.push_back(i);
      cast_c0.push_back(sel_.c0[q]);
    }
  }
  return any_test ? 1e-6 + 1e-6 * cmax : 0.0;
}

void Session::set_hidden(const uint8_t* blocked) {
  size_t k = 0;
  for (size_t q = 0; q < cast_.size(); ++q)
    if (cast_[q]) visible_[q] = !blocked[k++];
}

double Session::min_depth() const {
  double m = kInf;
  for (size_t q = 0; q < sel_.size; ++q) m = std::min(m, sel_.c[q]);
  return m;
}

int64_t Session::live_faces(const double* paint, bool needy_only) {
  // as density_map: W = A cos(phi) need visible; live = W != 0
  const size_t m = sel_.size;
  live_.clear();
  Wl_.clear();
  needl_.clear();
  for (size_t q = 0; q < m; ++q) {
    const int64_t i = sel_.idx[q];
    const double need = P_[i] - paint[i];
    const double W = A_[i] * sel_.cosphi[q] * need * static_cast<double>(visible_[q]);
    if (W != 0 && (!needy_only || need > 0)) {
      live_.push_back(static_cast<int64_t>(q));
      Wl_.push_back(W);
      needl_.push_back(need);
    }
  }
  return static_cast<int64_t>(live_.size());
}

double Session::map_kernels(double sigma, double flow, double s0, double ds, int nS, double dt, int nT, double vz,
                            bool paint_score, int n_speeds, const double* speeds, float* GsT, float* rhs) {
  const int64_t L = static_cast<int64_t>(live_.size());
  if (L == 0) return 0.0;
  // "paint" scores read only the U_m fields, "need" only H: the other is not rendered
  const int nf = paint_score ? n_speeds : 1;
  std::vector<float> gt(nT);
  const double norm = 1.0 / (2 * kPi * (sigma * sigma));
  const double sq2pi = std::sqrt(2 * kPi);
  double pos_c = 0, pos_sum = 0;
  gauss_.clear();
  for (int64_t l = 0; l < L; ++l) {
    const size_t q = static_cast<size_t>(live_[l]);
    add_face_rows(gauss_, sel_.a[q], sel_.b[q], sel_.c[q], sigma, s0, ds, nS, vz, dt, nT);
  }
  gauss_.exponentiate();
  for (int64_t l = 0; l < L; ++l) {
    const size_t q = static_cast<size_t>(live_[l]);
    const int64_t i = sel_.idx[q];
    const double c = sel_.c[q];
    gauss_.fill(2 * l, GsT + l * nS, 1);
    gauss_.fill(2 * l + 1, gt.data(), 1);
    float* row = rhs + static_cast<size_t>(l) * nf * nT;
    if (!paint_score) {
      const float w0 = static_cast<float>(Wl_[l] * norm);
      for (int t = 0; t < nT; ++t) row[t] = gt[t] * w0;
    } else {
      const bool needy = needl_[l] > 0 && visible_[q];
      const double base = (needy ? A_[i] * sel_.cosphi[q] / (c * c) : 0.0) * norm;
      for (int f = 0; f < n_speeds; ++f) {
        const double dose = flow / (c * std::max(speeds[f], 1e-4) * sq2pi * sigma);
        const float w = static_cast<float>(base * std::clamp(needl_[l] / dose, 0.0, 1.0));
        float* blk = row + static_cast<size_t>(f) * nT;
        for (int t = 0; t < nT; ++t) blk[t] = gt[t] * w;
      }
    }
    const double pw = std::max(Wl_[l], 0.0);
    pos_c += pw * c;
    pos_sum += pw;
  }
  if (pos_sum > 0) return pos_c / pos_sum;
  // the median depth of the live faces, as np.median
  std::vector<double> cs(L);
  for (int64_t l = 0; l < L; ++l) cs[l] = sel_.c[live_[l]];
  std::sort(cs.begin(), cs.end());
  return L % 2 ? cs[L / 2] : 0.5 * (cs[L / 2 - 1] + cs[L / 2]);
}

double Session::segment(double* paint, const Snapshot& snap, const SegmentParams& p, uint8_t* on) {
  return simulate_segment_on(sel_.size, sel_.idx.data(), C_, N_, A_, P_, sel_.a.data(), sel_.b.data(),
                             sel_.c.data(), visible_.data(), paint, snap, p, on, seg_);
}

}  // namespace hhr::spray
