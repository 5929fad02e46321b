//! The events of an lcm-logger file, walked as `hhr.lcmlog.LogReader._walk` walks them (the
//! project's one log reader, py_modules/hhr/lcmlog.py): the same plausibility checks, the same
//! resynchronisation on a damaged stretch and the same problems recorded (kind, offset, bytes
//! skipped, events lost, detail), so the export reads a damaged log exactly as every other tool.
//! It walks a buffer Python hands it (LogReader's memory map), so the file is opened, checked and
//! released by LogReader. tests/py_modules/foxglove/test_native.py holds it to LogReader on
//! randomly damaged logs.

pub const SYNC: [u8; 4] = [0xED, 0xA1, 0xDA, 0x01];
const HEADER: usize = 28;
const MAX_CHANNEL: i64 = 255;
const MAX_DATA: i64 = 1 << 30;

#[derive(Clone, Debug)]
pub struct Problem {
    pub kind: &'static str,
    pub offset: usize,
    pub skipped: usize,
    pub lost_events: i128,
    pub detail: String,
}

#[derive(Default)]
pub struct Walk {
    pub pos: usize,
    last_num: Option<i64>,
    pending: Option<usize>,
    pub problems: Vec<Problem>,
    pub events: u64,
}

/// One intact event: (offset, number, timestamp us, channel bytes, data bytes).
pub type Event<'a> = (usize, i64, i64, &'a [u8], &'a [u8]);

fn be_i64(b: &[u8], o: usize) -> i64 {
    i64::from_be_bytes(b[o..o + 8].try_into().unwrap())
}

fn be_i32(b: &[u8], o: usize) -> i64 {
    i32::from_be_bytes(b[o..o + 4].try_into().unwrap()) as i64
}

/// Python's mm.find(SYNC, from): the first sync word at or after `from`.
fn find(mm: &[u8], from: usize) -> Option<usize> {
    if from >= mm.len() {
        return None;
    }
    let hay = &mm[from..];
    let mut i = 0;
    while i + 4 <= hay.len() {
        match hay[i..].iter().position(|&b| b == SYNC[0]) {
            None => return None,
            Some(k) => {
                i += k;
                if i + 4 <= hay.len() && hay[i..i + 4] == SYNC {
                    return Some(from + i);
                }
                i += 1;
            }
        }
    }
    None
}

impl Walk {
    fn truncated(&mut self, pos: usize, skipped: usize, detail: String) {
        self.problems.push(Problem { kind: "truncated", offset: pos, skipped, lost_events: -1, detail });
    }

    fn resync(&mut self, mm: &[u8], pos: usize, detail: String) -> Option<usize> {
        let size = mm.len();
        let mut nxt = find(mm, pos + 1);
        while let Some(n) = nxt {
            // a sync word inside garbage is only a resync point if a plausible header follows
            if size - n >= HEADER {
                let (clen, dlen) = (be_i32(mm, n + 20), be_i32(mm, n + 24));
                if 0 < clen && clen <= MAX_CHANNEL && (0..=MAX_DATA).contains(&dlen)
                    && n as i64 + HEADER as i64 + clen + dlen <= size as i64
                {
                    break;
                }
            } else {
                break;
            }
            nxt = find(mm, n + 1);
        }
        let skipped = nxt.unwrap_or(size) - pos;
        let detail = if nxt.is_some() { detail } else { detail + "; no event after it" };
        self.problems.push(Problem { kind: "corrupt", offset: pos, skipped, lost_events: -1, detail });
        self.pending = Some(self.problems.len() - 1);
        nxt
    }

    /// The next intact event, or None at the end of the buffer.
    pub fn next<'a>(&mut self, mm: &'a [u8]) -> Option<Event<'a>> {
        let size = mm.len();
        while self.pos < size {
            let pos = self.pos;
            if size - pos < HEADER {
                self.truncated(pos, size - pos, format!("{} bytes left, an event header is {HEADER}", size - pos));
                self.pos = size;
                break;
            }
            let sync = &mm[pos..pos + 4];
            let (num, ts, clen, dlen) = (be_i64(mm, pos + 4), be_i64(mm, pos + 12), be_i32(mm, pos + 20), be_i32(mm, pos + 24));
            if sync != SYNC || !(0 < clen && clen <= MAX_CHANNEL) || !(0..=MAX_DATA).contains(&dlen) {
                let detail = if sync != SYNC {
                    "no event header here".to_string()
                } else {
                    format!("implausible lengths (channel {clen}, data {dlen})")
                };
                match self.resync(mm, pos, detail) {
                    Some(p) => self.pos = p,
                    None => {
                        self.pos = size;
                        break;
                    }
                }
                continue;
            }
            let end = pos + HEADER + clen as usize + dlen as usize;
            if end > size {
                if find(mm, pos + 4).is_none() {
                    self.truncated(pos, size - pos, format!("event {num} needs {} bytes, {} are in the file", end - pos, size - pos));
                    self.pos = size;
                    break;
                }
                match self.resync(mm, pos, format!("event {num}'s lengths run past the end of the file")) {
                    Some(p) => self.pos = p,
                    None => {
                        self.pos = size;
                        break;
                    }
                }
                continue;
            }
            if size - end >= 4 && mm[end..end + 4] != SYNC {
                match self.resync(mm, pos, format!("event {num} is not followed by an event header")) {
                    Some(p) => self.pos = p,
                    None => {
                        self.pos = size;
                        break;
                    }
                }
                continue;
            }
            if let Some(k) = self.pending.take() {
                // the first good event after a gap: the writer's counter says how many were lost
                if let Some(last) = self.last_num {
                    self.problems[k].lost_events = (num as i128 - last as i128 - 1).max(0);
                }
            }
            self.last_num = Some(num);
            self.events += 1;
            self.pos = end;
            let ch = &mm[pos + HEADER..pos + HEADER + clen as usize];
            return Some((pos, num, ts, ch, &mm[pos + HEADER + clen as usize..end]));
        }
        None
    }
}
