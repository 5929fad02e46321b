//! Where the Writer's records go: the `mcap` crate's writer, either on the calling thread or on a
//! thread of its own. With the thread, the caller (the export's Python loop) only appends each
//! message to a batch (its JSON is written straight into the batch's buffer); the thread builds
//! the chunks, indexes and statistics and zstd-compresses them, so on two free cores the
//! compression costs the export no wall time. Batches go through a bounded channel (at most
//! `QUEUE` batches of ~`BATCH_BYTES` in flight), so memory stays bounded when the disk or the
//! compressor is slower than the caller. Every record keeps its order: schemas and channels are
//! registered on the thread between the batches, as they were called.
use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::sync::mpsc::{channel, sync_channel, Receiver, Sender, SyncSender};
use std::thread::JoinHandle;

use mcap::records::{MessageHeader, Metadata};

pub type McapWriter = mcap::Writer<BufWriter<File>>;
pub type Counts = BTreeMap<u16, u64>;

const BATCH_BYTES: usize = 256 << 10;
const BATCH_MESSAGES: usize = 8192;
const QUEUE: usize = 4;

#[derive(Default)]
pub struct Batch {
    headers: Vec<(MessageHeader, usize, usize)>, // header, start and end in bytes
    pub bytes: Vec<u8>,
}

pub enum Cmd {
    Batch(Batch),
    Schema(String, String, Vec<u8>, Sender<Result<u16, String>>),
    Channel(u16, String, String, BTreeMap<String, String>, Sender<Result<u16, String>>),
    Metadata(Metadata),
    Finish(Sender<Result<Counts, String>>),
}

pub enum Sink {
    Inline(Option<McapWriter>),
    Thread { tx: Option<SyncSender<Cmd>>, handle: Option<JoinHandle<()>>, batch: Batch },
}

fn finish(mut w: McapWriter) -> Result<Counts, String> {
    let summary = w.finish().map_err(|e| e.to_string())?;
    let mut inner = w.into_inner();
    std::io::Write::flush(&mut inner).map_err(|e| e.to_string())?;
    Ok(summary.stats.map(|s| s.channel_message_counts).unwrap_or_default())
}

fn run(mut w: McapWriter, rx: Receiver<Cmd>) {
    let mut failed: Option<String> = None;
    for cmd in rx {
        match cmd {
            Cmd::Batch(b) => {
                if failed.is_none() {
                    for (h, s, e) in &b.headers {
                        if let Err(err) = w.write_to_known_channel(h, &b.bytes[*s..*e]) {
                            failed = Some(err.to_string());
                            break;
                        }
                    }
                }
            }
            Cmd::Schema(name, enc, data, reply) => {
                let r = match &failed {
                    Some(e) => Err(e.clone()),
                    None => w.add_schema(&name, &enc, &data).map_err(|e| e.to_string()),
                };
                let _ = reply.send(r);
            }
            Cmd::Channel(sid, topic, enc, md, reply) => {
                let r = match &failed {
                    Some(e) => Err(e.clone()),
                    None => w.add_channel(sid, &topic, &enc, &md).map_err(|e| e.to_string()),
                };
                let _ = reply.send(r);
            }
            Cmd::Metadata(m) => {
                if failed.is_none() {
                    if let Err(e) = w.write_metadata(&m) {
                        failed = Some(e.to_string());
                    }
                }
            }
            Cmd::Finish(reply) => {
                let _ = reply.send(match failed {
                    Some(e) => Err(e),
                    None => finish(w),
                });
                return;
            }
        }
    }
}

const DONE: &str = "MCAP writer already finished";

impl Sink {
    pub fn new(w: McapWriter, thread: bool) -> Result<Sink, String> {
        if !thread {
            return Ok(Sink::Inline(Some(w)));
        }
        let (tx, rx) = sync_channel(QUEUE);
        let handle = std::thread::Builder::new()
            .name("hhr_mcap writer".into())
            .spawn(move || run(w, rx))
            .map_err(|e| e.to_string())?;
        Ok(Sink::Thread {
            tx: Some(tx),
            handle: Some(handle),
            batch: Batch { headers: Vec::with_capacity(BATCH_MESSAGES), bytes: Vec::with_capacity(BATCH_BYTES + 4096) },
        })
    }

    /// Send a command to the thread; the thread having stopped (it only stops at Finish) is an error.
    fn send(tx: &Option<SyncSender<Cmd>>, cmd: Cmd) -> Result<(), String> {
        tx.as_ref().ok_or(DONE)?.send(cmd).map_err(|_| "the MCAP writer thread stopped".to_string())
    }

    fn flush(&mut self) -> Result<(), String> {
        if let Sink::Thread { tx, batch, .. } = self {
            if !batch.headers.is_empty() {
                let b = std::mem::replace(
                    batch,
                    Batch { headers: Vec::with_capacity(BATCH_MESSAGES), bytes: Vec::with_capacity(BATCH_BYTES + 4096) },
                );
                Self::send(tx, Cmd::Batch(b))?;
            }
        }
        Ok(())
    }

    fn call<T>(&mut self, make: impl FnOnce(Sender<Result<T, String>>) -> Cmd) -> Result<T, String> {
        self.flush()?;
        let Sink::Thread { tx, .. } = self else { unreachable!() };
        let (rtx, rrx) = channel();
        Self::send(tx, make(rtx))?;
        rrx.recv().map_err(|_| "the MCAP writer thread stopped".to_string())?
    }

    pub fn add_schema(&mut self, name: &str, enc: &str, data: &[u8]) -> Result<u16, String> {
        match self {
            Sink::Inline(w) => w.as_mut().ok_or(DONE)?.add_schema(name, enc, data).map_err(|e| e.to_string()),
            Sink::Thread { .. } => self.call(|r| Cmd::Schema(name.into(), enc.into(), data.to_vec(), r)),
        }
    }

    pub fn add_channel(&mut self, sid: u16, topic: &str, enc: &str, md: BTreeMap<String, String>) -> Result<u16, String> {
        match self {
            Sink::Inline(w) => w.as_mut().ok_or(DONE)?.add_channel(sid, topic, enc, &md).map_err(|e| e.to_string()),
            Sink::Thread { .. } => self.call(|r| Cmd::Channel(sid, topic.into(), enc.into(), md, r)),
        }
    }

    pub fn metadata(&mut self, m: Metadata) -> Result<(), String> {
        match self {
            Sink::Inline(w) => w.as_mut().ok_or(DONE)?.write_metadata(&m).map_err(|e| e.to_string()),
            Sink::Thread { .. } => {
                self.flush()?;
                let Sink::Thread { tx, .. } = self else { unreachable!() };
                Self::send(tx, Cmd::Metadata(m))
            }
        }
    }

    /// Write one message whose bytes `fill` appends to the buffer it is given (so the JSON is
    /// written in place); `fill` returning false writes nothing. Returns what `fill` returned.
    pub fn write_with(&mut self, mut header: MessageHeader, scratch: &mut Vec<u8>, fill: impl FnOnce(&mut Vec<u8>) -> bool) -> Result<bool, String> {
        self.write_with_header(&mut header, scratch, |out, _| fill(out))
    }

    /// As `write_with`, and `fill` may still change the header (the publish time found in the payload).
    pub fn write_with_header(
        &mut self,
        header: &mut MessageHeader,
        scratch: &mut Vec<u8>,
        fill: impl FnOnce(&mut Vec<u8>, &mut MessageHeader) -> bool,
    ) -> Result<bool, String> {
        match self {
            Sink::Inline(w) => {
                let w = w.as_mut().ok_or(DONE)?;
                scratch.clear();
                if !fill(scratch, header) {
                    return Ok(false);
                }
                w.write_to_known_channel(header, scratch).map_err(|e| e.to_string())?;
                Ok(true)
            }
            Sink::Thread { tx, batch, .. } => {
                if tx.is_none() {
                    return Err(DONE.into());
                }
                let start = batch.bytes.len();
                if !fill(&mut batch.bytes, header) {
                    batch.bytes.truncate(start);
                    return Ok(false);
                }
                batch.headers.push((header.clone(), start, batch.bytes.len()));
                if batch.bytes.len() >= BATCH_BYTES || batch.headers.len() >= BATCH_MESSAGES {
                    self.flush()?;
                }
                Ok(true)
            }
        }
    }

    pub fn finish(&mut self) -> Result<Counts, String> {
        match self {
            Sink::Inline(w) => finish(w.take().ok_or(DONE)?),
            Sink::Thread { .. } => {
                let r = self.call(Cmd::Finish);
                if let Sink::Thread { tx, handle, .. } = self {
                    *tx = None;
                    if let Some(h) = handle.take() {
                        let _ = h.join();
                    }
                }
                r
            }
        }
    }
}

impl Drop for Sink {
    fn drop(&mut self) {
        // a writer dropped unfinished: the thread ends with the channel (the crate's writer
        // finishes the file when it is dropped)
        if let Sink::Thread { tx, handle, .. } = self {
            *tx = None;
            if let Some(h) = handle.take() {
                let _ = h.join();
            }
        }
    }
}
