//! The derived views the export computes per message beside the JSON, written out so that each
//! result is bit for bit what the Python converter computes (py_modules/hhr/foxglove/convert.py):
//! the JOINT_STATE tool chain (`ToolChain.frames`, the delta's forward kinematics on scalars, and
//! the tip composed on the latest STATE_ROBOT with `hhr.rotation.qrotate`), and the ESKF track /
//! truth match (`Converter._p_state`). Same operations in the same order (no fused multiply-add,
//! libm's cos/sin as Python's `math`), and Python's exceptions where Python raises one (a domain
//! error for an infinite angle, a division by zero, the forearm spheres not meeting), which the
//! export counts in `derive_errors` under the same key. tests/py_modules/foxglove/test_native.py
//! holds both to the Python code on random and edge-case angles and poses.
use std::collections::VecDeque;

/// The geometry ToolChain hands over (`ToolChain.native_params`).
#[derive(Clone, Debug)]
pub struct Chain {
    pub t_delta: [f64; 3],
    pub q_delta: [f64; 4],
    pub t_pitch: [f64; 3],
    pub t_yaw: [f64; 3],
    pub t_tip: [f64; 3],
    pub q_nozzle: [f64; 4],
    pub r_nozzle: [[f64; 3]; 3],
    pub t_nozzle: [f64; 3],
    pub rb_re: f64,
    pub l: f64,
    pub f2: f64,
    pub u: [(f64, f64); 3],
}

/// What Python would raise (its type name and message, as the derive_errors key writes them).
pub type PyErrText = (&'static str, &'static str);
const DOMAIN: PyErrText = ("ValueError", "math domain error");
const ZERO_DIV: PyErrText = ("ZeroDivisionError", "float division by zero");
const NO_MEET: PyErrText = ("ValueError", "the forearm spheres do not meet");

/// Python's math.cos / math.sin: a ValueError for an infinite argument, NaN passes.
fn cos(a: f64) -> Result<f64, PyErrText> {
    if a.is_infinite() {
        Err(DOMAIN)
    } else {
        Ok(a.cos())
    }
}

fn sin(a: f64) -> Result<f64, PyErrText> {
    if a.is_infinite() {
        Err(DOMAIN)
    } else {
        Ok(a.sin())
    }
}

fn div(a: f64, b: f64) -> Result<f64, PyErrText> {
    if b == 0.0 {
        Err(ZERO_DIV)
    } else {
        Ok(a / b)
    }
}

/// hhr.rotation.qrotate: v rotated by q (w, x, y, z).
pub fn qrotate(q: &[f64; 4], v: &[f64; 3]) -> [f64; 3] {
    let (w, x, y, z) = (q[0], q[1], q[2], q[3]);
    let (vx, vy, vz) = (v[0], v[1], v[2]);
    let tx = 2.0 * (y * vz - z * vy);
    let ty = 2.0 * (z * vx - x * vz);
    let tz = 2.0 * (x * vy - y * vx);
    [vx + w * tx + y * tz - z * ty, vy + w * ty + z * tx - x * tz, vz + w * tz + x * ty - y * tx]
}

/// One link: (parent, child, translation, rotation w x y z).
pub type Frame = (&'static str, &'static str, [f64; 3], [f64; 4]);

const ID: [f64; 4] = [1.0, 0.0, 0.0, 0.0];

impl Chain {
    /// ToolChain.delta: upper-arm angles -> the platform centre in the delta frame.
    pub fn delta(&self, a: [f64; 3]) -> Result<[f64; 3], PyErrText> {
        let (l, rr) = (self.l, self.rb_re);
        let mut c = [[0.0; 3]; 3];
        let mut w = [[0.0; 3]; 3];
        for i in 0..3 {
            let (ux, uy) = self.u[i];
            let (ca, sa) = (cos(a[i])?, sin(a[i])?);
            let r = rr + l * ca;
            c[i] = [r * ux, r * uy, l * sa];
            w[i] = [-sa * ux, -sa * uy, ca];
        }
        let [c0x, c0y, c0z] = c[0];
        let [c1x, c1y, c1z] = c[1];
        let [c2x, c2y, c2z] = c[2];
        let a0 = [2.0 * (c1x - c0x), 2.0 * (c1y - c0y), 2.0 * (c1z - c0z)];
        let a1 = [2.0 * (c2x - c0x), 2.0 * (c2y - c0y), 2.0 * (c2z - c0z)];
        let n0 = c0x * c0x + c0y * c0y + c0z * c0z;
        let r0 = (c1x * c1x + c1y * c1y + c1z * c1z) - n0;
        let r1 = (c2x * c2x + c2y * c2y + c2z * c2z) - n0;
        let g00 = a0[0] * a0[0] + a0[1] * a0[1] + a0[2] * a0[2];
        let g01 = a0[0] * a1[0] + a0[1] * a1[1] + a0[2] * a1[2];
        let g11 = a1[0] * a1[0] + a1[1] * a1[1] + a1[2] * a1[2];
        let det = g00 * g11 - g01 * g01;
        let y0 = div(g11 * r0 - g01 * r1, det)?;
        let y1 = div(g00 * r1 - g01 * r0, det)?;
        let x0 = [a0[0] * y0 + a1[0] * y1, a0[1] * y0 + a1[1] * y1, a0[2] * y0 + a1[2] * y1];
        let n = [a0[1] * a1[2] - a0[2] * a1[1], a0[2] * a1[0] - a0[0] * a1[2], a0[0] * a1[1] - a0[1] * a1[0]];
        let nn = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
        let n = [div(n[0], nn)?, div(n[1], nn)?, div(n[2], nn)?];
        let wv = [x0[0] - c0x, x0[1] - c0y, x0[2] - c0z];
        let b = wv[0] * n[0] + wv[1] * n[1] + wv[2] * n[2];
        let disc = b * b - (wv[0] * wv[0] + wv[1] * wv[1] + wv[2] * wv[2] - self.f2);
        if disc < 0.0 {
            return Err(NO_MEET);
        }
        let mut best: Option<([f64; 3], f64)> = None;
        for sgn in [1.0, -1.0] {
            let k = -b + sgn * disc.sqrt();
            let x = [x0[0] + k * n[0], x0[1] + k * n[1], x0[2] + k * n[2]];
            // Python's min(): the first element, replaced by a later one only if it is smaller
            let mut score = f64::NAN;
            for i in 0..3 {
                let (ci, d) = (c[i], w[i]);
                let s = (x[0] - ci[0]) * d[0] + (x[1] - ci[1]) * d[1] + (x[2] - ci[2]) * d[2];
                if i == 0 || s < score {
                    score = s;
                }
            }
            match best {
                None => best = Some((x, score)),
                Some((_, bs)) if score > bs => best = Some((x, score)),
                _ => {}
            }
        }
        Ok(best.unwrap().0)
    }

    /// ToolChain.frames (no prefix): the links for 5 joints (five-axis) or 1 (single-axis), else none.
    pub fn frames(&self, a: &[f64]) -> Result<Vec<Frame>, PyErrText> {
        if a.len() == 5 {
            let p = self.delta([a[0], a[1], a[2]])?;
            let q_pitch = [cos(a[3] / 2.0)?, 0.0, sin(a[3] / 2.0)?, 0.0];
            let q_yaw = [cos(a[4] / 2.0)?, -sin(a[4] / 2.0)?, 0.0, 0.0];
            return Ok(vec![
                ("robot", "delta", self.t_delta, self.q_delta),
                ("delta", "platform", p, ID),
                ("platform", "pitch", self.t_pitch, q_pitch),
                ("pitch", "yaw", self.t_yaw, q_yaw),
                ("yaw", "tip", self.t_tip, ID),
            ]);
        }
        if a.len() == 1 {
            let (r, t0) = (&self.r_nozzle, &self.t_nozzle);
            let t = [r[0][2] * a[0] + t0[0], r[1][2] * a[0] + t0[1], r[2][2] * a[0] + t0[2]];
            return Ok(vec![("robot", "nozzle", t, self.q_nozzle)]);
        }
        Ok(Vec::new())
    }
}

/// The tip in the world: the chain's links composed from the tip back to `robot`, then the pose.
pub fn tip_in_world(frames: &[Frame], pos: &[f64; 3], quat: &[f64; 4]) -> [f64; 3] {
    let mut p = [0.0, 0.0, 0.0];
    for (_, _, t, q) in frames.iter().rev() {
        let r = qrotate(q, &p);
        p = [r[0] + t[0], r[1] + t[1], r[2] + t[2]];
    }
    let r = qrotate(quat, &p);
    [r[0] + pos[0], r[1] + pos[1], r[2] + pos[2]]
}

/// Converter._p_state's ESKF track: the last 64 STATE_ROBOT (utime, pos), matched to TRUTH_ROBOT.
#[derive(Default)]
pub struct Track {
    utimes: VecDeque<i64>,
    pos: VecDeque<[f64; 3]>,
}

impl Track {
    pub fn push(&mut self, utime: i64, pos: [f64; 3]) {
        if self.utimes.len() == 64 {
            self.utimes.pop_front();
            self.pos.pop_front();
        }
        self.utimes.push_back(utime);
        self.pos.push_back(pos);
    }

    /// The error STATE_ROBOT - truth of the state nearest in utime (bisect_left, then the nearer of
    /// its two neighbours, the first on a tie), if within 5 ms.
    pub fn error(&self, utime: i64, pos: &[f64; 3]) -> Option<[f64; 3]> {
        let us = &self.utimes;
        if us.is_empty() {
            return None;
        }
        let (mut lo, mut hi) = (0usize, us.len());
        while lo < hi {
            let mid = (lo + hi) / 2;
            if us[mid] < utime {
                lo = mid + 1;
            } else {
                hi = mid;
            }
        }
        let i = lo;
        let d = |k: usize| (us[k] as i128 - utime as i128).abs();
        let (from, to) = (i.saturating_sub(1), (i + 1).min(us.len()));
        let mut j = from;
        for k in from + 1..to {
            if d(k) < d(j) {
                j = k;
            }
        }
        if d(j) > 5000 {
            return None;
        }
        let s = self.pos[j];
        Some([s[0] - pos[0], s[1] - pos[1], s[2] - pos[2]])
    }
}
