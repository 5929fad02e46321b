"""The hhr serial protocol in Python: message classes generated from the schema, and the framing.

The message classes are generated at import time from
``firmware/protocol/schema.toml`` by ``firmware/protocol/generate.py`` (the
same generator that writes the firmware's C codec at build time), so both ends
always agree and nothing generated is committed. ``HHR_PROTOCOL_SCHEMA``
overrides the schema path.

Frame: ``COBS(version | type | seq | payload | crc32 le) 0x00`` (see firmware/README.md).
COBS comes from the ``cobs`` package (C implementation, well kept); CRC-32 is zlib's.
"""
from __future__ import annotations

import importlib.util
import os
import struct
import zlib
from collections import Counter
from pathlib import Path
from types import ModuleType
from typing import Any

from cobs import cobs

_REPO = Path(__file__).resolve().parents[4]
SCHEMA = Path(os.environ.get("HHR_PROTOCOL_SCHEMA", _REPO / "firmware" / "protocol" / "schema.toml"))
VECTORS = SCHEMA.with_name("vectors.toml")


def _generate() -> ModuleType:
    gen_path = _REPO / "firmware" / "protocol" / "generate.py"
    spec = importlib.util.spec_from_file_location("hhr_protocol_generate", gen_path)
    if spec is None or spec.loader is None:
        raise ImportError(f"protocol generator not found at {gen_path}")
    gen = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(gen)
    mod = ModuleType("hhr.bridges.codecs._proto")
    exec(compile(gen.python_source(gen.load(SCHEMA)), f"<generated from {SCHEMA}>", "exec"), mod.__dict__)
    return mod


_proto = _generate()
VERSION: int = _proto.VERSION
MAX_FRAME: int = _proto.MAX_FRAME
MESSAGES: dict = _proto.MESSAGES
DecodeError = _proto.DecodeError
# Re-export the generated message classes and constants (Ping, GantryCmd, FLAG_HOMED, NOZZLES, ...).
globals().update({k: v for k, v in _proto.__dict__.items() if not k.startswith("_") and k[0].isupper()})

ERRORS = ("cobs", "crc", "length", "version", "unknown_type")


def __getattr__(name: str) -> Any:
    """Only for a name the schema does not define (its classes and constants are set above, generated
    at import). Declared so that the type checker, which cannot see them, takes ``p.Status`` as a type."""
    raise AttributeError(f"module 'hhr.bridges.codecs.protocol' has no attribute {name!r} (not in {SCHEMA.name})")


class FrameError(ValueError):
    """A frame that failed a check; ``kind`` is one of ERRORS."""

    def __init__(self, kind: str, text: str):
        super().__init__(f"{kind}: {text}")
        self.kind = kind


def encode_frame(msg, seq: int = 0) -> bytes:
    """The whole wire frame of ``msg`` (COBS-encoded, with the trailing 0x00)."""
    body = struct.pack("<BBB", VERSION, msg.ID, seq & 0xFF) + msg.encode_payload()
    raw = body + struct.pack("<I", zlib.crc32(body))
    if len(raw) > MAX_FRAME:
        raise ValueError(f"{msg.NAME}: frame of {len(raw)} B exceeds {MAX_FRAME}")
    return cobs.encode(raw) + b"\x00"


def decode_frame(enc: bytes):
    """Check and decode the bytes between two delimiters -> (seq, msg); raises FrameError."""
    try:
        raw = cobs.decode(enc)
    except cobs.DecodeError as e:
        raise FrameError("cobs", str(e)) from None
    if len(raw) > MAX_FRAME:
        raise FrameError("length", f"{len(raw)} B exceeds {MAX_FRAME}")
    if len(raw) < 7:
        raise FrameError("length", f"{len(raw)} B is shorter than header and CRC")
    body, (crc,) = raw[:-4], struct.unpack("<I", raw[-4:])
    if zlib.crc32(body) != crc:
        raise FrameError("crc", "CRC mismatch")
    if body[0] != VERSION:
        raise FrameError("version", f"version {body[0]}, expected {VERSION}")
    cls = MESSAGES.get(body[1])
    if cls is None:
        raise FrameError("unknown_type", f"type 0x{body[1]:02x}")
    try:
        return body[2], cls.decode_payload(body[3:])
    except DecodeError as e:
        raise FrameError("length", str(e)) from None


class FrameReader:
    """Splits a byte stream at delimiters and decodes frames; bad ones are counted in ``errors`` and dropped.

    ``lost`` counts frames missing from the sender's sequence numbers (frames
    lost whole or dropped as bad), so a link's health is visible even when the
    bytes that were lost left nothing to count.
    """

    MAX_ENCODED = MAX_FRAME + MAX_FRAME // 254 + 2

    def __init__(self):
        self._buf = bytearray()
        self._overflow = False
        self.errors: Counter = Counter()
        self.ok = 0
        self.lost = 0
        self._next_seq: int | None = None

    def feed(self, data: bytes) -> list:
        """Feed received bytes; returns the list of (seq, msg) completed by them."""
        out = []
        while data:
            i = data.find(0)
            if i < 0:
                self._append(data)
                break
            self._append(data[:i])
            data = data[i + 1:]
            frame, overflow = bytes(self._buf), self._overflow
            self._buf.clear()
            self._overflow = False
            if overflow:
                self.errors["length"] += 1
                continue
            if not frame:
                continue  # resync marker
            try:
                seq, msg = decode_frame(frame)
            except FrameError as e:
                self.errors[e.kind] += 1
                continue
            self.ok += 1
            if self._next_seq is not None:
                self.lost += (seq - self._next_seq) & 0xFF
            self._next_seq = (seq + 1) & 0xFF
            out.append((seq, msg))
        return out

    def reset(self):
        """Drop a partial frame (the link went away mid-frame) and forget the sequence."""
        if self._buf or self._overflow:
            self.errors["length"] += 1
        self._buf.clear()
        self._overflow = False
        self._next_seq = None

    def _append(self, b: bytes):
        if self._overflow:
            return
        if len(self._buf) + len(b) > self.MAX_ENCODED:
            self._overflow = True
            self._buf.clear()
        else:
            self._buf += b


def mask_from_nozzles(nozzles) -> bytes:
    """A MASK_BYTES-byte nozzle mask with the given nozzle indices (0..NOZZLES-1) set."""
    m = bytearray(_proto.MASK_BYTES)
    for i in nozzles:
        if not 0 <= i < _proto.NOZZLES:
            raise ValueError(f"nozzle {i} outside 0..{_proto.NOZZLES - 1}")
        m[i // 8] |= 1 << (i % 8)
    return bytes(m)


def nozzles_from_mask(mask: bytes) -> list[int]:
    return [i for i in range(_proto.NOZZLES) if mask[i // 8] >> (i % 8) & 1]
