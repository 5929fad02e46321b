//! hhr_mcap: the official MCAP library (the `mcap` crate, which foxglove-sdk also writes with)
//! behind one small Python class, for `hhr log export` (py_modules/hhr/foxglove/export.py).
//!
//! Why not foxglove-sdk's own MCAP sink: it writes every message with publish time = log time,
//! and the export keeps the bus time (`utime`) as each message's publish time. Why not the `mcap`
//! Python package's writer: it is pure Python, ~6-13 us per message, more than the whole rest of
//! the export. Here a message costs one call (~0.3 us): the crate builds the chunks, message
//! indexes, chunk indexes, statistics and summary, and compresses the chunks (zstd).
use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;

use mcap::records::{MessageHeader, Metadata};
use mcap::{Compression, WriteOptions};
use pyo3::exceptions::{PyOSError, PyValueError};
use pyo3::prelude::*;

fn os_err(e: impl std::fmt::Display) -> PyErr {
    PyOSError::new_err(e.to_string())
}

/// An MCAP file being written: Writer(path, chunk_size=1 MiB, compression="zstd"|"lz4"|"",
/// compression_level=0 (the library's default), profile="", library="hhr").
/// Sequence numbers are counted per channel (1, 2, ...).
#[pyclass(module = "hhr_mcap", unsendable)]
struct Writer {
    w: Option<mcap::Writer<BufWriter<File>>>,
    seq: Vec<u32>,
}

impl Writer {
    fn writer(&mut self) -> PyResult<&mut mcap::Writer<BufWriter<File>>> {
        self.w.as_mut().ok_or_else(|| PyValueError::new_err("MCAP writer already finished"))
    }
}

#[pymethods]
impl Writer {
    #[new]
    #[pyo3(signature = (path, chunk_size = 1 << 20, compression = "zstd", compression_level = 0, profile = "",
                        library = "hhr"))]
    fn new(
        path: &str,
        chunk_size: u64,
        compression: &str,
        compression_level: u32,
        profile: &str,
        library: &str,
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
            .compression_threads(0) // compress on this thread: the export's CPU time is all it costs
            .create(BufWriter::with_capacity(1 << 20, f))
            .map_err(os_err)?;
        Ok(Writer { w: Some(w), seq: Vec::new() })
    }

    /// Register a schema; returns its id.
    fn add_schema(&mut self, name: &str, encoding: &str, data: &[u8]) -> PyResult<u16> {
        self.writer()?.add_schema(name, encoding, data).map_err(os_err)
    }

    /// Register a channel on a schema id; returns its id.
    fn add_channel(
        &mut self,
        schema_id: u16,
        topic: &str,
        message_encoding: &str,
        metadata: BTreeMap<String, String>,
    ) -> PyResult<u16> {
        let id = self.writer()?.add_channel(schema_id, topic, message_encoding, &metadata).map_err(os_err)?;
        if self.seq.len() <= id as usize {
            self.seq.resize(id as usize + 1, 0);
        }
        Ok(id)
    }

    /// Write one message on a registered channel (log and publish time in ns).
    fn write(&mut self, channel_id: u16, log_time: u64, publish_time: u64, data: &[u8]) -> PyResult<()> {
        let seq = match self.seq.get_mut(channel_id as usize) {
            Some(s) => {
                *s = s.wrapping_add(1);
                *s
            }
            None => return Err(PyValueError::new_err(format!("unknown channel id {channel_id}"))),
        };
        let header = MessageHeader { channel_id, sequence: seq, log_time, publish_time };
        self.writer()?.write_to_known_channel(&header, data).map_err(os_err)
    }

    /// A metadata record (name, string -> string).
    fn add_metadata(&mut self, name: String, metadata: BTreeMap<String, String>) -> PyResult<()> {
        self.writer()?.write_metadata(&Metadata { name, metadata }).map_err(os_err)
    }

    /// Write the summary and close the file; returns {channel id: messages written}.
    fn finish(&mut self) -> PyResult<BTreeMap<u16, u64>> {
        let mut w = self.w.take().ok_or_else(|| PyValueError::new_err("MCAP writer already finished"))?;
        let summary = w.finish().map_err(os_err)?;
        let mut inner = w.into_inner();
        std::io::Write::flush(&mut inner).map_err(os_err)?;
        Ok(summary.stats.map(|s| s.channel_message_counts).unwrap_or_default())
    }
}

#[pymodule]
fn hhr_mcap(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Writer>()?;
    Ok(())
}
