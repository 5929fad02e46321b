//! An LCM payload -> the JSON `hhr log export` writes for it, driven by the parsed `.lcm` schema
//! (py_modules/hhr/foxglove/lcmschema.py `native_spec`): one generic walker for every type, so a
//! new `.lcm` file needs no code here.
//!
//! The bytes are exactly what the Python path writes (`orjson.dumps` of the decoded message):
//! fields in `.lcm` order, floats as their shortest round-trip digits in orjson's notation
//! (fixed for decimal exponents -5..=15, else `1.5e-7` / `1e+16`), NaN and infinities as `null`,
//! `float` widened to double as Python does, strings with orjson's escapes, invalid UTF-8
//! replaced as Python's `decode('utf-8', 'replace')` does. tests/py_modules/foxglove/test_native.py
//! holds it to the Python decode + orjson byte for byte on every type.
//!
//! The LCM wire layout (lcm-gen's): big-endian; the 8-byte fingerprint first (top level only);
//! booleans one byte; strings int32 length (with the NUL) then the bytes and a NUL; arrays
//! element after element, a variable dimension sized by an earlier integer field of the struct;
//! nested structs inline without a fingerprint.

#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Kind {
    I8,
    I16,
    I32,
    I64,
    F32,
    F64,
    Bool,
    Byte,
    Str,
    Struct(usize),
}

#[derive(Clone, Copy, Debug)]
pub enum Dim {
    Fixed(usize),
    Var(usize), // index of an earlier integer field of the same struct
}

#[derive(Clone, Debug)]
pub struct FieldSpec {
    key: Vec<u8>, // `"name":`, pre-encoded
    kind: Kind,
    dims: Vec<Dim>,
}

/// One LCM type: structs[0] is the message, the others its nested structs.
#[derive(Clone, Debug)]
pub struct TypeSpec {
    structs: Vec<Vec<FieldSpec>>,
}

/// What a caller wants kept from the top-level struct while it is written.
#[derive(Default)]
pub struct Capture {
    pub utime_idx: Option<usize>,
    pub pos_idx: Option<usize>,  // a double[3]
    pub quat_idx: Option<usize>, // a double[4]
    pub angle_idx: Option<usize>, // a double[n] (JOINT_STATE's angles, for the tool chain)
    pub utime: Option<i64>,
    pub angles: Vec<f64>,
    pub pos: [f64; 3],
    pub quat: [f64; 4],
}

pub type Spec = Vec<Vec<(String, String, i64, Vec<i64>)>>;

impl TypeSpec {
    /// From lcmschema.native_spec: per struct, per field (name, primitive type or "" for a struct,
    /// struct index, dims: n >= 0 fixed, -(k+1) sized by field k).
    pub fn new(spec: &Spec) -> Result<TypeSpec, String> {
        let mut structs = Vec::with_capacity(spec.len());
        for (si, fields) in spec.iter().enumerate() {
            let mut out = Vec::with_capacity(fields.len());
            for (fi, (name, prim, sub, dims)) in fields.iter().enumerate() {
                let kind = match prim.as_str() {
                    "int8_t" => Kind::I8,
                    "int16_t" => Kind::I16,
                    "int32_t" => Kind::I32,
                    "int64_t" => Kind::I64,
                    "float" => Kind::F32,
                    "double" => Kind::F64,
                    "boolean" => Kind::Bool,
                    "byte" => Kind::Byte,
                    "string" => Kind::Str,
                    "" if *sub >= 0 && (*sub as usize) < spec.len() => Kind::Struct(*sub as usize),
                    other => return Err(format!("struct {si} field {name}: unknown type {other:?} / {sub}")),
                };
                let mut ds = Vec::with_capacity(dims.len());
                for &d in dims {
                    if d >= 0 {
                        ds.push(Dim::Fixed(d as usize));
                    } else {
                        let k = (-d - 1) as usize;
                        if k >= fi {
                            return Err(format!("field {name}: its length field {k} is not an earlier field"));
                        }
                        ds.push(Dim::Var(k));
                    }
                }
                let mut key = Vec::with_capacity(name.len() + 3);
                write_str(&mut key, name.as_bytes());
                key.push(b':');
                out.push(FieldSpec { key, kind, dims: ds });
            }
            structs.push(out);
        }
        if structs.is_empty() {
            return Err("no struct".into());
        }
        Ok(TypeSpec { structs })
    }

    /// The JSON of payload `b` (fingerprint first) appended to `out`; Err on a truncated or
    /// malformed payload (then `out` is restored).
    pub fn to_json(&self, b: &[u8], out: &mut Vec<u8>, cap: &mut Capture) -> Result<(), &'static str> {
        let start = out.len();
        if b.len() < 8 {
            return Err("shorter than a fingerprint");
        }
        let mut c = Cur { b, o: 8 };
        let r = self.walk(0, &mut c, out, Some(cap));
        if r.is_err() {
            out.truncate(start);
        }
        r
    }

    fn walk(&self, si: usize, c: &mut Cur, out: &mut Vec<u8>, mut cap: Option<&mut Capture>) -> Result<(), &'static str> {
        let fields = &self.structs[si];
        let mut ints = [0i64; 64];
        let mut ints_v: Vec<i64>;
        let ints: &mut [i64] = if fields.len() <= 64 {
            &mut ints[..fields.len()]
        } else {
            ints_v = vec![0; fields.len()];
            &mut ints_v
        };
        out.push(b'{');
        for (fi, f) in fields.iter().enumerate() {
            if fi > 0 {
                out.push(b',');
            }
            out.extend_from_slice(&f.key);
            if f.dims.is_empty() {
                if let Some(v) = self.value(f.kind, c, out)? {
                    ints[fi] = v;
                    if let Some(cp) = cap.as_deref_mut() {
                        if cp.utime_idx == Some(fi) {
                            cp.utime = Some(v);
                        }
                    }
                }
            } else {
                let at = c.o;
                self.array(f, 0, c, out, ints)?;
                if let Some(cp) = cap.as_deref_mut() {
                    if f.kind == Kind::F64 {
                        if cp.pos_idx == Some(fi) && c.o - at == 24 {
                            for k in 0..3 {
                                cp.pos[k] = f64::from_be_bytes(b8(&c.b[at + 8 * k..]));
                            }
                        } else if cp.quat_idx == Some(fi) && c.o - at == 32 {
                            for k in 0..4 {
                                cp.quat[k] = f64::from_be_bytes(b8(&c.b[at + 8 * k..]));
                            }
                        } else if cp.angle_idx == Some(fi) && f.dims.len() == 1 {
                            cp.angles = c.b[at..c.o].chunks_exact(8).map(|x| f64::from_be_bytes(b8(x))).collect();
                        }
                    }
                }
            }
        }
        out.push(b'}');
        Ok(())
    }

    fn array(&self, f: &FieldSpec, d: usize, c: &mut Cur, out: &mut Vec<u8>, ints: &[i64]) -> Result<(), &'static str> {
        let n = match f.dims[d] {
            Dim::Fixed(n) => n,
            Dim::Var(k) => {
                let v = ints[k];
                if v < 0 {
                    return Err("negative array length");
                }
                v as usize
            }
        };
        // every element takes at least a byte (a string 4): a length beyond the payload is malformed
        if !matches!(f.kind, Kind::Struct(_)) && n > c.b.len() - c.o {
            return Err("array runs past the payload");
        }
        out.push(b'[');
        for i in 0..n {
            if i > 0 {
                out.push(b',');
            }
            if d + 1 < f.dims.len() {
                self.array(f, d + 1, c, out, ints)?;
            } else {
                self.value(f.kind, c, out)?;
            }
        }
        out.push(b']');
        Ok(())
    }

    /// One element; returns an integer element's value (for the sizes of later arrays).
    #[inline]
    fn value(&self, k: Kind, c: &mut Cur, out: &mut Vec<u8>) -> Result<Option<i64>, &'static str> {
        let mut ib = itoa_buf();
        Ok(match k {
            Kind::I8 => {
                let v = c.take(1)?[0] as i8 as i64;
                out.extend_from_slice(fmt_int(&mut ib, v));
                Some(v)
            }
            Kind::Byte => {
                let v = c.take(1)?[0] as i64;
                out.extend_from_slice(fmt_int(&mut ib, v));
                Some(v)
            }
            Kind::I16 => {
                let v = i16::from_be_bytes(c.take(2)?.try_into().unwrap()) as i64;
                out.extend_from_slice(fmt_int(&mut ib, v));
                Some(v)
            }
            Kind::I32 => {
                let v = i32::from_be_bytes(c.take(4)?.try_into().unwrap()) as i64;
                out.extend_from_slice(fmt_int(&mut ib, v));
                Some(v)
            }
            Kind::I64 => {
                let v = i64::from_be_bytes(b8(c.take(8)?));
                out.extend_from_slice(fmt_int(&mut ib, v));
                Some(v)
            }
            Kind::F32 => {
                let v = f32::from_be_bytes(c.take(4)?.try_into().unwrap()) as f64;
                write_f64(out, v);
                None
            }
            Kind::F64 => {
                write_f64(out, f64::from_be_bytes(b8(c.take(8)?)));
                None
            }
            Kind::Bool => {
                out.extend_from_slice(if c.take(1)?[0] != 0 { b"true" } else { b"false" });
                None
            }
            Kind::Str => {
                let n = i32::from_be_bytes(c.take(4)?.try_into().unwrap());
                if n < 1 || n as usize > c.b.len() - c.o {
                    return Err("truncated string");
                }
                let s = c.take(n as usize)?;
                let s = &s[..s.len() - 1];
                match std::str::from_utf8(s) {
                    Ok(t) => write_str(out, t.as_bytes()),
                    Err(_) => write_str(out, String::from_utf8_lossy(s).as_bytes()),
                }
                None
            }
            Kind::Struct(si) => {
                self.walk(si, c, out, None)?;
                None
            }
        })
    }
}

struct Cur<'a> {
    b: &'a [u8],
    o: usize,
}

impl<'a> Cur<'a> {
    #[inline]
    fn take(&mut self, n: usize) -> Result<&'a [u8], &'static str> {
        if self.b.len() - self.o < n {
            return Err("truncated payload");
        }
        let s = &self.b[self.o..self.o + n];
        self.o += n;
        Ok(s)
    }
}

#[inline]
fn b8(s: &[u8]) -> [u8; 8] {
    s[..8].try_into().unwrap()
}

fn itoa_buf() -> [u8; 20] {
    [0u8; 20]
}

#[inline]
fn fmt_int(buf: &mut [u8; 20], v: i64) -> &[u8] {
    let neg = v < 0;
    let mut u = v.unsigned_abs();
    let mut i = buf.len();
    loop {
        i -= 1;
        buf[i] = b'0' + (u % 10) as u8;
        u /= 10;
        if u == 0 {
            break;
        }
    }
    if neg {
        // i64::MIN's 19 digits + '-' = 20: fits
        i -= 1;
        buf[i] = b'-';
    }
    &buf[i..]
}

/// A double as orjson writes it: `null` if not finite, else the shortest round-trip digits; ryu
/// already uses fixed notation for exactly orjson's range (decimal exponent -5..=15, `.0` on
/// integers), and only its exponent lacks orjson's `+` (`1e16` -> `1e+16`).
#[inline]
pub fn write_f64(out: &mut Vec<u8>, v: f64) {
    if !v.is_finite() {
        out.extend_from_slice(b"null");
        return;
    }
    let mut buf = ryu::Buffer::new();
    let s = buf.format_finite(v).as_bytes();
    match s.iter().position(|&c| c == b'e') {
        Some(p) if s.get(p + 1) != Some(&b'-') => {
            out.extend_from_slice(&s[..=p]);
            out.push(b'+');
            out.extend_from_slice(&s[p + 1..]);
        }
        _ => out.extend_from_slice(s),
    }
}

/// A JSON string as orjson writes it: `"` and `\` escaped, \b \t \n \f \r short, the other
/// control characters as \u00xx, everything else (DEL, non-ASCII) as UTF-8.
pub fn write_str(out: &mut Vec<u8>, s: &[u8]) {
    const HEX: &[u8; 16] = b"0123456789abcdef";
    out.push(b'"');
    let mut start = 0;
    for (i, &ch) in s.iter().enumerate() {
        let esc: &[u8] = match ch {
            b'"' => b"\\\"",
            b'\\' => b"\\\\",
            b'\n' => b"\\n",
            b'\t' => b"\\t",
            b'\r' => b"\\r",
            0x08 => b"\\b",
            0x0c => b"\\f",
            0..=0x1f => b"",
            _ => continue,
        };
        out.extend_from_slice(&s[start..i]);
        if esc.is_empty() {
            out.extend_from_slice(b"\\u00");
            out.push(HEX[(ch >> 4) as usize]);
            out.push(HEX[(ch & 15) as usize]);
        } else {
            out.extend_from_slice(esc);
        }
        start = i + 1;
    }
    out.extend_from_slice(&s[start..]);
    out.push(b'"');
}

/// foxglove.FrameTransforms of one transform (parent -> child, translation xyz, rotation wxyz),
/// stamped `stamp_ns`: the bytes of py_modules/hhr/foxglove/wire.py's `transform` (the SDK's
/// encoding: proto3 leaves 0.0 and -0.0 out, NaN is written; the timestamp is always present).
pub fn frame_transform(out: &mut Vec<u8>, stamp_ns: u64, parent: &[u8], child: &[u8], t: &[f64; 3], q: &[f64; 4]) {
    let mut body: Vec<u8> = Vec::with_capacity(128);
    // timestamp = 1
    let (sec, nanos) = (stamp_ns / 1_000_000_000, stamp_ns % 1_000_000_000);
    let mut ts: Vec<u8> = Vec::with_capacity(24);
    if sec != 0 {
        ts.push(0x08);
        varint(&mut ts, sec);
    }
    if nanos != 0 {
        ts.push(0x10);
        varint(&mut ts, nanos);
    }
    body.push(0x0a);
    body.push(ts.len() as u8);
    body.extend_from_slice(&ts);
    if !parent.is_empty() {
        body.push(0x12);
        varint(&mut body, parent.len() as u64);
        body.extend_from_slice(parent);
    }
    if !child.is_empty() {
        body.push(0x1a);
        varint(&mut body, child.len() as u64);
        body.extend_from_slice(child);
    }
    doubles(&mut body, 0x22, &[t[0], t[1], t[2]]);
    doubles(&mut body, 0x2a, &[q[1], q[2], q[3], q[0]]); // Quaternion x, y, z, w = 1..4
    out.push(0x0a);
    varint(out, body.len() as u64);
    out.extend_from_slice(&body);
}

fn doubles(out: &mut Vec<u8>, tag: u8, v: &[f64]) {
    let n = v.iter().filter(|&&x| x != 0.0).count();
    out.push(tag);
    out.push((9 * n) as u8);
    for (i, &x) in v.iter().enumerate() {
        if x != 0.0 {
            out.push((9 + 8 * i) as u8);
            out.extend_from_slice(&x.to_le_bytes());
        }
    }
}

fn varint(out: &mut Vec<u8>, mut n: u64) {
    while n >= 0x80 {
        out.push((n & 0x7f) as u8 | 0x80);
        n >>= 7;
    }
    out.push(n as u8);
}

/// `{"utime":U,"tip_err_m":[e0,e1,e2],"tip_err_norm_m":N}` with e = tip - pos: what
/// Converter._p_target writes (orjson of the dict; the norm summed as Python's `sum` does, from 0).
pub fn tip_error(out: &mut Vec<u8>, utime: i64, tip: &[f64; 3], pos: &[f64; 3]) {
    let e = [tip[0] - pos[0], tip[1] - pos[1], tip[2] - pos[2]];
    error_json(out, utime, b"tip_err_m", b"tip_err_norm_m", &e);
}

/// `{"utime":U,"<name>":[e0,e1,e2],"<norm>":N}`: an /hhr/error message as Converter._error writes it.
pub fn error_json(out: &mut Vec<u8>, utime: i64, name: &[u8], norm_name: &[u8], e: &[f64; 3]) {
    let norm = (0.0 + e[0] * e[0] + e[1] * e[1] + e[2] * e[2]).sqrt();
    let mut ib = itoa_buf();
    out.extend_from_slice(b"{\"utime\":");
    out.extend_from_slice(fmt_int(&mut ib, utime));
    out.extend_from_slice(b",\"");
    out.extend_from_slice(name);
    out.extend_from_slice(b"\":[");
    for (i, x) in e.iter().enumerate() {
        if i > 0 {
            out.push(b',');
        }
        write_f64(out, *x);
    }
    out.extend_from_slice(b"],\"");
    out.extend_from_slice(norm_name);
    out.extend_from_slice(b"\":");
    write_f64(out, norm);
    out.push(b'}');
}
