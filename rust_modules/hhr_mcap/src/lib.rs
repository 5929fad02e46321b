//! hhr_mcap: the official MCAP library (the `mcap` crate, which foxglove-sdk also writes with)
//! behind one small Python class, for `hhr log export` (py_modules/hhr/foxglove/export.py).
//!
//! Why not foxglove-sdk's own MCAP sink: it writes every message with publish time = log time,
//! and the export keeps the bus time (`utime`) as each message's publish time. Why not the `mcap`
//! Python package's writer: it is pure Python, ~6-13 us per message, more than the whole rest of
//! the export. Here a message costs one call (~0.3 us): the crate builds the chunks, message
//! indexes, chunk indexes, statistics and summary, and compresses the chunks (zstd).
mod lcmjson;
mod sink;

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;

use mcap::records::{MessageHeader, Metadata};
use mcap::{Compression, WriteOptions};
use pyo3::exceptions::{PyOSError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyBytes;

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
    tip: Option<[f64; 3]>, // the measured tool tip in the world (set_tip), for the routes' tip_error
    error_channel: Option<u16>, // /hhr/error, once registered (set_error_channel)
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
                   error_channel: None })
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
    /// position's error against the tip of `set_tip` is written on the channel of
    /// `set_error_channel`, as Converter._p_target writes it (until that channel is set, such a
    /// message's pose is returned instead, for the caller to register the channel: a channel is
    /// registered when its first message is written, as in the Python path). Returns the route's id.
    #[pyo3(signature = (spec, json_channel, utime_idx, pos_idx = -1, quat_idx = -1, tf = None, give_pose = false,
                        tip_error = false))]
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
        self.routes.push(Route {
            spec,
            json_channel,
            utime_idx: idx(utime_idx),
            pos_idx: idx(pos_idx),
            quat_idx: idx(quat_idx),
            tf: tf.map(|(c, p, ch)| (c, p.into_bytes(), ch.into_bytes())),
            give_pose,
            tip_error,
        });
        Ok(self.routes.len() - 1)
    }

    /// Write one LCM payload (fingerprint first) through route `route`: its JSON (log time
    /// `log_time` ns, publish time its utime, else the log time) and the route's /tf. Returns the
    /// publish time (with `give_pose`: (publish time, utime, pos, quat or None)), or None for a
    /// payload that does not decode (nothing written).
    fn write_lcm<'py>(&mut self, py: Python<'py>, route: usize, log_time: u64, data: &[u8]) -> PyResult<Option<Bound<'py, PyAny>>> {
        let r = self.routes.get(route).ok_or_else(|| PyValueError::new_err(format!("unknown route {route}")))?;
        let mut cap = Capture {
            utime_idx: r.utime_idx,
            pos_idx: r.pos_idx,
            quat_idx: r.quat_idx,
            ..Default::default()
        };
        // the JSON is written in place (into the thread's batch); the publish time is the utime
        // found while writing it, so the header is patched after
        let seq = next_seq(&mut self.seq, r.json_channel)?;
        let mut header = MessageHeader { channel_id: r.json_channel, sequence: seq, log_time, publish_time: log_time };
        let mut ok = true;
        let spec = &r.spec;
        let capref = &mut cap;
        let written = self
            .w
            .write_with_header(&mut header, &mut self.buf, |out, h| {
                if spec.to_json(data, out, capref).is_err() {
                    ok = false;
                    return false;
                }
                h.publish_time = match capref.utime {
                    Some(u) if u >= 0 => (u as u64).checked_mul(1000).unwrap_or(log_time),
                    _ => log_time,
                };
                true
            })
            .map_err(os_err)?;
        if !written || !ok {
            // nothing written: the sequence number is not used
            self.seq[r.json_channel as usize] = self.seq[r.json_channel as usize].wrapping_sub(1);
            return Ok(None);
        }
        let publish_time = header.publish_time;
        if let Some((c, parent, child)) = &r.tf {
            let seq = next_seq(&mut self.seq, *c)?;
            let header = MessageHeader { channel_id: *c, sequence: seq, log_time, publish_time };
            let (pos, quat) = (cap.pos, cap.quat);
            self.w
                .write_with(header, &mut self.buf, |out| {
                    lcmjson::frame_transform(out, log_time, parent, child, &pos, &quat);
                    true
                })
                .map_err(os_err)?;
        }
        let give_pose = r.give_pose;
        if let (true, Some(tip), Some(utime)) = (r.tip_error, self.tip, cap.utime) {
            let Some(c) = self.error_channel else {
                let t = (publish_time, cap.utime, (cap.pos[0], cap.pos[1], cap.pos[2]), None::<(f64, f64, f64, f64)>);
                return Ok(Some(t.into_pyobject(py)?.into_any()));
            };
            let seq = next_seq(&mut self.seq, c)?;
            let header = MessageHeader { channel_id: c, sequence: seq, log_time, publish_time };
            let pos = cap.pos;
            self.w
                .write_with(header, &mut self.buf, |out| {
                    lcmjson::tip_error(out, utime, &tip, &pos);
                    true
                })
                .map_err(os_err)?;
        }
        if give_pose {
            let quat = if r.quat_idx.is_some() { Some(cap.quat) } else { None };
            let t = (publish_time, cap.utime, (cap.pos[0], cap.pos[1], cap.pos[2]),
                     quat.map(|q| (q[0], q[1], q[2], q[3])));
            return Ok(Some(t.into_pyobject(py)?.into_any()));
        }
        Ok(Some(publish_time.into_pyobject(py)?.into_any()))
    }

    /// The measured tool tip in the world (the tool chain on the latest STATE_ROBOT), for the
    /// routes with a tip_error; None: not known (no error is written).
    #[pyo3(signature = (tip))]
    fn set_tip(&mut self, tip: Option<(f64, f64, f64)>) {
        self.tip = tip.map(|t| [t.0, t.1, t.2]);
    }

    /// The channel of /hhr/error, for the routes with a tip_error.
    fn set_error_channel(&mut self, channel_id: u16) -> PyResult<()> {
        if self.seq.get(channel_id as usize).is_none() {
            return Err(PyValueError::new_err(format!("unknown channel id {channel_id}")));
        }
        self.error_channel = Some(channel_id);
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
    m.add_function(wrap_pyfunction!(frame_transform, m)?)?;
    m.add_function(wrap_pyfunction!(format_floats, m)?)?;
    m.add_function(wrap_pyfunction!(tip_error, m)?)?;
    Ok(())
}
