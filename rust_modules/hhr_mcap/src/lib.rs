//! hhr_mcap: the official MCAP library (the `mcap` crate, which foxglove-sdk also writes with)
//! behind one small Python class, for `hhr log export` (py_modules/hhr/foxglove/export.py).
//!
//! Why not foxglove-sdk's own MCAP sink: it writes every message with publish time = log time,
//! and the export keeps the bus time (`utime`) as each message's publish time. Why not the `mcap`
//! Python package's writer: it is pure Python, ~6-13 us per message, more than the whole rest of
//! the export. Here a message costs one call (~0.3 us): the crate builds the chunks, message
//! indexes, chunk indexes, statistics and summary, and compresses the chunks (zstd).
mod chain;
mod lcmjson;
mod logwalk;
mod sink;

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::BufWriter;

use mcap::records::{MessageHeader, Metadata};
use mcap::{Compression, WriteOptions};
use pyo3::exceptions::{PyOSError, PyValueError};
use pyo3::prelude::*;
use pyo3::buffer::PyBuffer;
use pyo3::types::{PyBytes, PyList, PyTuple};

use lcmjson::{Capture, Spec, TypeSpec};

fn os_err(e: impl std::fmt::Display) -> PyErr {
    PyOSError::new_err(e.to_string())
}

/// An MCAP file being written: Writer(path, chunk_size=1 MiB, compression="zstd"|"lz4"|"",
/// compression_level=0 (the library's default), profile="", library="hhr", thread=True).
/// Sequence numbers are counted per channel (1, 2, ...). thread: the crate's writer (chunks,
/// indexes, zstd) runs on a thread of its own, fed in batches (sink.rs); errors then surface at a
/// later call or at finish.
#[pyclass(module = "hhr_mcap", unsendable)]
struct Writer {
    w: sink::Sink,
    seq: Vec<u32>,
    routes: Vec<Route>,
    buf: Vec<u8>,
    tip: Option<[f64; 3]>, // the measured tool tip in the world (the chain's, or set_tip), for tip_error
    // the channels of the derived messages, registered (set_channel) when the first one is written,
    // as in the Python path: slot 0 /tf (the tool chain's), slot 1 /hhr/error
    slots: [Option<u16>; 2],
    // derived messages waiting for their slot's channel: (slot, log time, publish time, bytes)
    pending: Vec<(usize, u64, u64, Vec<u8>)>,
    // what Python must do after the last write: ("channel", slot) / ("derive_error", key)
    notes: Vec<(&'static str, Note)>,
    chain: Option<chain::Chain>,
    track: chain::Track,
    last_robot: Option<([f64; 3], [f64; 4])>, // STATE_ROBOT's latest pose
    // pump: (raw channel -> [(fingerprint, route)]) written without Python; the key of the last event
    // handed to Python (bind_last)
    bound: HashMap<Vec<u8>, Vec<([u8; 8], usize)>>,
    last_key: Option<(Vec<u8>, [u8; 8])>,
    started: bool,
}

#[derive(IntoPyObject)]
enum Note {
    Slot(usize),
    Key(String),
}

/// What one write_route did.
enum Wrote {
    Failed, // not decoded: nothing written
    Pub(u64),
    Pose(u64, Option<i64>, [f64; 3], Option<[f64; 4]>),
}

/// An LCM (channel, type) written by `write_lcm`: its JSON on one channel, optionally its pose as
/// a /tf transform world -> `child` on another.
struct Route {
    spec: TypeSpec,
    json_channel: u16,
    utime_idx: Option<usize>,
    pos_idx: Option<usize>,
    quat_idx: Option<usize>,
    tf: Option<(u16, Vec<u8>, Vec<u8>)>, // channel, parent, child
    give_pose: bool,
    tip_error: bool, // {utime, tip_err_m = tip - pos, tip_err_norm_m} on /hhr/error
    track: u8, // 1: STATE_ROBOT (the ESKF track, the latest pose), 2: TRUTH_ROBOT (its error on /hhr/error)
    angle_idx: Option<usize>, // Some: JOINT_STATE, the tool chain from this field (/tf, the tip)
    channel: String,          // for the derive_errors key
}

fn idx(i: i64) -> Option<usize> {
    if i >= 0 {
        Some(i as usize)
    } else {
        None
    }
}

fn next_seq(seq: &mut [u32], channel_id: u16) -> PyResult<u32> {
    match seq.get_mut(channel_id as usize) {
        Some(s) => {
            *s = s.wrapping_add(1);
            Ok(*s)
        }
        None => Err(PyValueError::new_err(format!("unknown channel id {channel_id}"))),
    }
}

#[pymethods]
impl Writer {
    #[new]
    #[pyo3(signature = (path, chunk_size = 1 << 20, compression = "zstd", compression_level = 0, profile = "",
                        library = "hhr", thread = true))]
    fn new(
        path: &str,
        chunk_size: u64,
        compression: &str,
        compression_level: u32,
        profile: &str,
        library: &str,
        thread: bool,
    ) -> PyResult<Self> {
        let comp = match compression {
            "zstd" => Some(Compression::Zstd),
            "lz4" => Some(Compression::Lz4),
            "" => None,
            other => return Err(PyValueError::new_err(format!("compression {other:?}: give zstd, lz4 or ''"))),
        };
        let f = File::create(path).map_err(|e| os_err(format!("{path}: {e}")))?;
        let w = WriteOptions::new()
            .compression(comp)
            .compression_level(compression_level)
            .chunk_size(Some(chunk_size))
            .profile(profile)
            .library(library)
            .compression_threads(0) // zstd's own workers start per job (>= 1 chunk): the thread below instead
            .create(BufWriter::with_capacity(1 << 20, f))
            .map_err(os_err)?;
        let w = sink::Sink::new(w, thread).map_err(os_err)?;
        Ok(Writer { w, seq: Vec::new(), routes: Vec::new(), buf: Vec::with_capacity(4096), tip: None,
                   slots: [None, None], pending: Vec::new(), notes: Vec::new(), chain: None,
                   track: chain::Track::default(), last_robot: None, bound: HashMap::new(), last_key: None,
                   started: false })
    }

    /// Register a schema; returns its id.
    fn add_schema(&mut self, name: &str, encoding: &str, data: &[u8]) -> PyResult<u16> {
        self.w.add_schema(name, encoding, data).map_err(os_err)
    }

    /// Register a channel on a schema id; returns its id.
    fn add_channel(
        &mut self,
        schema_id: u16,
        topic: &str,
        message_encoding: &str,
        metadata: BTreeMap<String, String>,
    ) -> PyResult<u16> {
        let id = self.w.add_channel(schema_id, topic, message_encoding, metadata).map_err(os_err)?;
        if self.seq.len() <= id as usize {
            self.seq.resize(id as usize + 1, 0);
        }
        Ok(id)
    }

    /// Write one message on a registered channel (log and publish time in ns).
    fn write(&mut self, channel_id: u16, log_time: u64, publish_time: u64, data: &[u8]) -> PyResult<()> {
        let seq = next_seq(&mut self.seq, channel_id)?;
        let header = MessageHeader { channel_id, sequence: seq, log_time, publish_time };
        self.w
            .write_with(header, &mut self.buf, |out| {
                out.extend_from_slice(data);
                true
            })
            .map(|_| ())
            .map_err(os_err)
    }

    /// Register an LCM type written by `write_lcm` (decoded and turned into JSON here, the bytes the
    /// Python path writes): `spec` from lcmschema.native_spec, its JSON on `json_channel`,
    /// publish time from field `utime_idx` (-1: none); `pos_idx` / `quat_idx`: a double[3] / [4]
    /// field read while writing; with `tf` = (channel, parent, child) the pose is also written as a
    /// foxglove.FrameTransforms; with `give_pose` `write_lcm` returns it; with `tip_error` the
    /// position's error against the tip is written on /hhr/error, as Converter._p_target writes it;
    /// `track` 1 (STATE_ROBOT): the pose is kept for the truth match and the tip, 2 (TRUTH_ROBOT):
    /// its error against the nearest kept state on /hhr/error (Converter._p_state); `angle_idx`
    /// (JOINT_STATE): the tool chain of that double[n] field as /tf and the tip (set_chain first;
    /// Converter._d_joints). A derived message whose channel is not registered yet waits for
    /// `set_channel` (a note says so, see `take_notes`), so channels are registered in the order
    /// the Python path registers them. `channel`: the bus channel, for the derive_errors keys.
    /// Returns the route's id.
    #[pyo3(signature = (spec, json_channel, utime_idx, pos_idx = -1, quat_idx = -1, tf = None, give_pose = false,
                        tip_error = false, track = 0, angle_idx = -1, channel = String::new()))]
    #[allow(clippy::too_many_arguments)]
    fn add_lcm_route(
        &mut self,
        spec: Spec,
        json_channel: u16,
        utime_idx: i64,
        pos_idx: i64,
        quat_idx: i64,
        tf: Option<(u16, String, String)>,
        give_pose: bool,
        tip_error: bool,
        track: u8,
        angle_idx: i64,
        channel: String,
    ) -> PyResult<usize> {
        let spec = TypeSpec::new(&spec).map_err(PyValueError::new_err)?;
        for c in std::iter::once(json_channel).chain(tf.as_ref().map(|t| t.0)) {
            if self.seq.get(c as usize).is_none() {
                return Err(PyValueError::new_err(format!("unknown channel id {c}")));
            }
        }
        if tf.is_some() && (pos_idx < 0 || quat_idx < 0) {
            return Err(PyValueError::new_err("a /tf needs the pos and quat fields"));
        }
        if tip_error && (pos_idx < 0 || utime_idx < 0) {
            return Err(PyValueError::new_err("a tip error needs the utime and pos fields"));
        }
        if track > 2 || (track == 1 && (pos_idx < 0 || quat_idx < 0 || utime_idx < 0))
            || (track == 2 && (pos_idx < 0 || utime_idx < 0))
        {
            return Err(PyValueError::new_err("track 1 needs utime, pos and quat; track 2 utime and pos"));
        }
        if angle_idx >= 0 && self.chain.is_none() {
            return Err(PyValueError::new_err("a tool chain route needs set_chain first"));
        }
        self.routes.push(Route {
            spec,
            json_channel,
            utime_idx: idx(utime_idx),
            pos_idx: idx(pos_idx),
            quat_idx: idx(quat_idx),
            tf: tf.map(|(c, p, ch)| (c, p.into_bytes(), ch.into_bytes())),
            give_pose,
            tip_error,
            track,
            angle_idx: idx(angle_idx),
            channel,
        });
        Ok(self.routes.len() - 1)
    }

    /// The tool chain's geometry (convert.ToolChain.native_params): t_delta, q_delta, t_pitch,
    /// t_yaw, t_tip, q_nozzle, R_nozzle (rows), t_nozzle, the delta's rb - re, upper arm, forearm²,
    /// the three arm directions (cos, sin).
    #[allow(clippy::too_many_arguments)]
    fn set_chain(
        &mut self,
        t_delta: [f64; 3],
        q_delta: [f64; 4],
        t_pitch: [f64; 3],
        t_yaw: [f64; 3],
        t_tip: [f64; 3],
        q_nozzle: [f64; 4],
        r_nozzle: [[f64; 3]; 3],
        t_nozzle: [f64; 3],
        rb_re: f64,
        l: f64,
        f2: f64,
        u: [(f64, f64); 3],
    ) {
        self.chain = Some(chain::Chain { t_delta, q_delta, t_pitch, t_yaw, t_tip, q_nozzle, r_nozzle, t_nozzle,
                                         rb_re, l, f2, u });
    }

    /// Write one LCM payload (fingerprint first) through route `route`: its JSON (log time
    /// `log_time` ns, publish time its utime, else the log time) and the route's derived
    /// messages. Returns the publish time (with `give_pose`: (publish time, utime, pos, quat or
    /// None)), or None for a payload that does not decode (nothing written). Then `take_notes`.
    fn write_lcm<'py>(&mut self, py: Python<'py>, route: usize, log_time: u64, data: &[u8]) -> PyResult<Option<Bound<'py, PyAny>>> {
        if route >= self.routes.len() {
            return Err(PyValueError::new_err(format!("unknown route {route}")));
        }
        Ok(match self.write_route(route, log_time, data).map_err(os_err)? {
            Wrote::Failed => None,
            Wrote::Pub(p) => Some(p.into_pyobject(py)?.into_any()),
            Wrote::Pose(p, u, pos, quat) => {
                let t = (p, u, (pos[0], pos[1], pos[2]), quat.map(|q| (q[0], q[1], q[2], q[3])));
                Some(t.into_pyobject(py)?.into_any())
            }
        })
    }

    /// What the last writes left for Python, in order: ("channel", slot): register that slot's
    /// topic (0 /tf, 1 /hhr/error) and `set_channel` it; ("derive_error", key): a derived view
    /// failed (Converter's derive_errors key).
    fn take_notes<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        let notes = std::mem::take(&mut self.notes);
        PyList::new(py, notes.into_iter().map(|(k, n)| (k, n)))
    }

    /// The channel of a derived slot (0 /tf, 1 /hhr/error); writes what waited for it.
    fn set_channel(&mut self, slot: usize, channel_id: u16) -> PyResult<()> {
        if slot > 1 || self.seq.get(channel_id as usize).is_none() {
            return Err(PyValueError::new_err(format!("slot {slot} / channel id {channel_id}")));
        }
        self.slots[slot] = Some(channel_id);
        while let Some((s, _, _, _)) = self.pending.first() {
            let Some(c) = self.slots[*s] else { break };
            let (_, log_time, publish_time, bytes) = self.pending.remove(0);
            self.put(c, log_time, publish_time, &bytes).map_err(os_err)?;
        }
        Ok(())
    }

    /// The measured tool tip in the world, for the routes with a tip_error (the tool chain routes
    /// set it themselves); None: not known (no error is written).
    #[pyo3(signature = (tip))]
    fn set_tip(&mut self, tip: Option<(f64, f64, f64)>) {
        self.tip = tip.map(|t| [t.0, t.1, t.2]);
    }

    /// The channel of /hhr/error (set_channel(1, ...)).
    fn set_error_channel(&mut self, channel_id: u16) -> PyResult<()> {
        self.set_channel(1, channel_id)
    }

    /// Write the events of `walk` (a LogWalk) whose (channel, fingerprint) is bound (`bind_last`)
    /// straight from the log: no Python per message. Stops and returns what needs Python: None at
    /// the end of the log; (0, offset) after `max_events` events or `max_bytes` bytes (progress);
    /// (1, log utime us, channel, payload, offset): an event for Python to write (the first, an
    /// unbound key, one that does not decode: nothing of it written); (2, offset): an event was
    /// written and left notes (`take_notes`).
    #[pyo3(signature = (walk, max_events = 16384, max_bytes = 8 << 20))]
    fn pump<'py>(&mut self, py: Python<'py>, walk: &Bound<'py, LogWalk>, max_events: usize, max_bytes: usize)
        -> PyResult<Option<Bound<'py, PyTuple>>> {
        let mut lw = walk.borrow_mut();
        let LogWalk { buf, walk: wk } = &mut *lw;
        let Some(buf) = buf.as_ref() else { return Err(PyValueError::new_err("LogWalk released")) };
        // SAFETY: the buffer (LogReader's read-only map) stays exported, so mapped, while we hold it
        let mm: &[u8] = unsafe { std::slice::from_raw_parts(buf.buf_ptr() as *const u8, buf.len_bytes()) };
        let start = wk.pos;
        for _ in 0..max_events {
            let Some((_off, _num, ts, ch, data)) = wk.next(mm) else { return Ok(None) };
            let pos = wk.pos;
            let rid = if self.started && ts >= 0 && ts <= (u64::MAX / 1000) as i64 && data.len() >= 8 {
                let fp: [u8; 8] = data[..8].try_into().unwrap();
                self.bound.get(ch).and_then(|v| v.iter().find(|(f, _)| *f == fp)).map(|e| e.1)
            } else {
                None
            };
            let handed = match rid {
                None => true,
                Some(r) => matches!(self.write_route(r, ts as u64 * 1000, data).map_err(os_err)?, Wrote::Failed),
            };
            if handed {
                self.started = true;
                self.last_key = if data.len() >= 8 { Some((ch.to_vec(), data[..8].try_into().unwrap())) } else { None };
                let chs = String::from_utf8_lossy(ch);
                return Ok(Some(PyTuple::new(py, [1i64.into_pyobject(py)?.into_any(), ts.into_pyobject(py)?.into_any(),
                    chs.into_pyobject(py)?.into_any(), PyBytes::new(py, data).into_any(),
                    pos.into_pyobject(py)?.into_any()])?));
            }
            if !self.notes.is_empty() {
                return Ok(Some(PyTuple::new(py, [2usize, pos])?));
            }
            if pos - start >= max_bytes {
                break;
            }
        }
        Ok(Some(PyTuple::new(py, [0usize, wk.pos])?))
    }

    /// `pump` writes the (channel, fingerprint) of the event it last handed over through `route`
    /// from now on (a route with nothing left for Python to derive).
    fn bind_last(&mut self, route: usize) -> PyResult<()> {
        if route >= self.routes.len() {
            return Err(PyValueError::new_err(format!("unknown route {route}")));
        }
        if let Some((ch, fp)) = self.last_key.take() {
            let v = self.bound.entry(ch).or_default();
            v.retain(|(f, _)| *f != fp);
            v.push((fp, route));
        }
        Ok(())
    }

    /// A metadata record (name, string -> string).
    fn add_metadata(&mut self, name: String, metadata: BTreeMap<String, String>) -> PyResult<()> {
        self.w.metadata(Metadata { name, metadata }).map_err(os_err)
    }

    /// Write the summary and close the file; returns {channel id: messages written}.
    fn finish(&mut self) -> PyResult<BTreeMap<u16, u64>> {
        self.w.finish().map_err(os_err)
    }
}

impl Writer {
    fn put(&mut self, c: u16, log_time: u64, publish_time: u64, bytes: &[u8]) -> Result<(), String> {
        let seq = next_seq(&mut self.seq, c).map_err(|e| e.to_string())?;
        let header = MessageHeader { channel_id: c, sequence: seq, log_time, publish_time };
        self.w.write_with(header, &mut self.buf, |out| {
            out.extend_from_slice(bytes);
            true
        })?;
        Ok(())
    }

    /// A derived message on a slot's channel, or kept until Python registers it.
    fn emit(&mut self, slot: usize, log_time: u64, publish_time: u64, bytes: Vec<u8>) -> Result<(), String> {
        match self.slots[slot] {
            Some(c) if self.pending.is_empty() => self.put(c, log_time, publish_time, &bytes),
            _ => {
                if !self.pending.iter().any(|p| p.0 == slot) {
                    self.notes.push(("channel", Note::Slot(slot)));
                }
                self.pending.push((slot, log_time, publish_time, bytes));
                Ok(())
            }
        }
    }

    fn write_route(&mut self, route: usize, log_time: u64, data: &[u8]) -> Result<Wrote, String> {
        let r = &self.routes[route];
        let mut cap = Capture {
            utime_idx: r.utime_idx,
            pos_idx: r.pos_idx,
            quat_idx: r.quat_idx,
            angle_idx: r.angle_idx,
            ..Default::default()
        };
        // the JSON is written in place (into the thread's batch); the publish time is the utime
        // found while writing it, so the header is patched after
        let jc = r.json_channel;
        let seq = next_seq(&mut self.seq, jc).map_err(|e| e.to_string())?;
        let mut header = MessageHeader { channel_id: jc, sequence: seq, log_time, publish_time: log_time };
        let mut ok = true;
        let spec = &r.spec;
        let capref = &mut cap;
        let written = self.w.write_with_header(&mut header, &mut self.buf, |out, h| {
            if spec.to_json(data, out, capref).is_err() {
                ok = false;
                return false;
            }
            h.publish_time = match capref.utime {
                Some(u) if u >= 0 => (u as u64).checked_mul(1000).unwrap_or(log_time),
                _ => log_time,
            };
            true
        })?;
        if !written || !ok {
            // nothing written: the sequence number is not used
            self.seq[jc as usize] = self.seq[jc as usize].wrapping_sub(1);
            return Ok(Wrote::Failed);
        }
        let publish_time = header.publish_time;
        let r = &self.routes[route];
        let (track, tip_error, give_pose, has_quat, chain_route) =
            (r.track, r.tip_error, r.give_pose, r.quat_idx.is_some(), r.angle_idx.is_some());
        if let Some((c, parent, child)) = &r.tf {
            let seq = next_seq(&mut self.seq, *c).map_err(|e| e.to_string())?;
            let header = MessageHeader { channel_id: *c, sequence: seq, log_time, publish_time };
            let (pos, quat) = (cap.pos, cap.quat);
            self.w.write_with(header, &mut self.buf, |out| {
                lcmjson::frame_transform(out, log_time, parent, child, &pos, &quat);
                true
            })?;
        }
        if track == 1 {
            if let Some(u) = cap.utime {
                self.track.push(u, cap.pos);
            }
            self.last_robot = Some((cap.pos, cap.quat));
        } else if track == 2 {
            if let Some(u) = cap.utime {
                if let Some(e) = self.track.error(u, &cap.pos) {
                    let mut b = Vec::with_capacity(128);
                    lcmjson::error_json(&mut b, u, b"eskf_pos_err_m", b"eskf_pos_err_norm_m", &e);
                    self.emit(1, log_time, publish_time, b)?;
                }
            }
        }
        if chain_route {
            let ch = self.chain.as_ref().expect("set_chain before a chain route");
            match ch.frames(&cap.angles) {
                Err((ty, msg)) => {
                    let key: String = format!("{}: {ty}: {msg}", self.routes[route].channel).chars().take(200).collect();
                    self.notes.push(("derive_error", Note::Key(key)));
                }
                Ok(frames) => {
                    if !frames.is_empty() {
                        let mut b = Vec::with_capacity(128 * frames.len());
                        for (p, c, t, q) in &frames {
                            lcmjson::frame_transform(&mut b, log_time, p.as_bytes(), c.as_bytes(), t, q);
                        }
                        self.emit(0, log_time, publish_time, b)?;
                    }
                    if frames.len() == 5 {
                        if let Some((pos, quat)) = &self.last_robot {
                            self.tip = Some(chain::tip_in_world(&frames, pos, quat));
                        }
                    }
                }
            }
        }
        if let (true, Some(tip), Some(utime)) = (tip_error, self.tip, cap.utime) {
            let mut b = Vec::with_capacity(128);
            lcmjson::tip_error(&mut b, utime, &tip, &cap.pos);
            self.emit(1, log_time, publish_time, b)?;
        }
        if give_pose {
            return Ok(Wrote::Pose(publish_time, cap.utime, cap.pos, if has_quat { Some(cap.quat) } else { None }));
        }
        Ok(Wrote::Pub(publish_time))
    }
}

/// An lcm-logger file's events, walked as hhr.lcmlog.LogReader walks them (src/logwalk.rs), over a
/// buffer (LogReader's memory map): LogWalk(buffer); iterating gives (offset, event number,
/// timestamp us, channel, data); `problems` the damaged stretches as (kind, offset, skipped,
/// lost_events, detail); `release()` lets go of the buffer (before the map is closed).
#[pyclass(module = "hhr_mcap", unsendable)]
struct LogWalk {
    buf: Option<PyBuffer<u8>>,
    walk: logwalk::Walk,
}

#[pymethods]
impl LogWalk {
    #[new]
    fn new(buffer: &Bound<'_, PyAny>) -> PyResult<Self> {
        let buf = PyBuffer::<u8>::get(buffer)?;
        if !buf.is_c_contiguous() {
            return Err(PyValueError::new_err("LogWalk needs a contiguous buffer"));
        }
        Ok(LogWalk { buf: Some(buf), walk: logwalk::Walk::default() })
    }

    fn __iter__(slf: PyRef<'_, Self>) -> PyRef<'_, Self> {
        slf
    }

    fn __next__<'py>(&mut self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyTuple>>> {
        let Some(buf) = self.buf.as_ref() else { return Err(PyValueError::new_err("LogWalk released")) };
        // SAFETY: as in Writer.pump
        let mm: &[u8] = unsafe { std::slice::from_raw_parts(buf.buf_ptr() as *const u8, buf.len_bytes()) };
        let Some((off, num, ts, ch, data)) = self.walk.next(mm) else { return Ok(None) };
        Ok(Some(PyTuple::new(py, [off.into_pyobject(py)?.into_any(), num.into_pyobject(py)?.into_any(),
            ts.into_pyobject(py)?.into_any(), String::from_utf8_lossy(ch).into_pyobject(py)?.into_any(),
            PyBytes::new(py, data).into_any()])?))
    }

    #[getter]
    fn problems(&self) -> Vec<(&'static str, usize, usize, i128, String)> {
        self.walk.problems.iter().map(|p| (p.kind, p.offset, p.skipped, p.lost_events, p.detail.clone())).collect()
    }

    /// Intact events walked so far.
    #[getter]
    fn events(&self) -> u64 {
        self.walk.events
    }

    /// The offset reached.
    #[getter]
    fn pos(&self) -> usize {
        self.walk.pos
    }

    fn release(&mut self) {
        self.buf = None;
    }
}

/// The JSON `write_lcm` writes for one LCM type, on its own (tests, and anyone who wants it):
/// LcmCodec(spec).json(payload) -> bytes, ValueError on a payload that does not decode.
#[pyclass(module = "hhr_mcap", frozen)]
struct LcmCodec {
    spec: TypeSpec,
}

#[pymethods]
impl LcmCodec {
    #[new]
    fn new(spec: Spec) -> PyResult<Self> {
        Ok(LcmCodec { spec: TypeSpec::new(&spec).map_err(PyValueError::new_err)? })
    }

    fn json<'py>(&self, py: Python<'py>, data: &[u8]) -> PyResult<Bound<'py, PyBytes>> {
        let mut out = Vec::with_capacity(256);
        let mut cap = Capture::default();
        self.spec.to_json(data, &mut out, &mut cap).map_err(PyValueError::new_err)?;
        Ok(PyBytes::new(py, &out))
    }
}

/// foxglove.FrameTransforms of one transform, as `write_lcm` writes it (for tests).
#[pyfunction]
fn frame_transform<'py>(
    py: Python<'py>,
    stamp_ns: u64,
    parent: &str,
    child: &str,
    t: [f64; 3],
    q: [f64; 4],
) -> Bound<'py, PyBytes> {
    let mut out = Vec::with_capacity(128);
    lcmjson::frame_transform(&mut out, stamp_ns, parent.as_bytes(), child.as_bytes(), &t, &q);
    PyBytes::new(py, &out)
}

/// The /hhr/error JSON of a tip error, as `write_lcm` writes it (for tests).
#[pyfunction]
fn tip_error<'py>(py: Python<'py>, utime: i64, tip: [f64; 3], pos: [f64; 3]) -> Bound<'py, PyBytes> {
    let mut out = Vec::with_capacity(128);
    lcmjson::tip_error(&mut out, utime, &tip, &pos);
    PyBytes::new(py, &out)
}

/// A list of doubles as the JSON numbers `write_lcm` writes (for tests against orjson).
#[pyfunction]
fn format_floats<'py>(py: Python<'py>, v: Vec<f64>) -> Bound<'py, PyBytes> {
    let mut out = Vec::with_capacity(v.len() * 24);
    out.push(b'[');
    for (i, x) in v.iter().enumerate() {
        if i > 0 {
            out.push(b',');
        }
        lcmjson::write_f64(&mut out, *x);
    }
    out.push(b']');
    PyBytes::new(py, &out)
}

#[pymodule]
fn hhr_mcap(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Writer>()?;
    m.add_class::<LcmCodec>()?;
    m.add_class::<LogWalk>()?;
    m.add_function(wrap_pyfunction!(frame_transform, m)?)?;
    m.add_function(wrap_pyfunction!(format_floats, m)?)?;
    m.add_function(wrap_pyfunction!(tip_error, m)?)?;
    Ok(())
}
