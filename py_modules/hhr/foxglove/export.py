"""``hhr log export LOG -o RUN.mcap``: an hhr bus log as MCAP for Foxglove (and PlotJuggler).

Streamed: one pass over the log, one event in memory at a time; the MCAP
writer (the official ``mcap`` crate through ``hhr_mcap``, else the ``mcap``
package) holds one chunk (1 MiB) before compressing it with zstd, so memory
stays flat whatever the log's size. Every message keeps
its log time (when the logger received it) as the MCAP log time and its bus
``utime`` as the publish time.
"""
from __future__ import annotations

import json
import os
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator

from foxglove.messages import FrameTransforms

from hhr.foxglove.convert import Converter, Topic


def read_log(path: Path | str, problems: list | None = None) -> Iterator[tuple[int, str, bytes, int]]:
    """(log utime us, channel, payload, byte offset after the event) for each event of an lcm-logger file,
    through the project's one log reader (hhr.lcmlog): a truncated or corrupted stretch is
    skipped and appended to ``problems`` (hhr.lcmlog.Problem), the rest is read."""
    from hhr.lcmlog import LogReader
    with LogReader(path) as log:
        for ts, channel, data in log.iter_raw():
            yield ts, channel, data, log.bytes_read
        if problems is not None:
            problems.extend(log.problems)


@dataclass
class ExportResult:
    messages_in: int = 0            # bus messages read from the log
    messages_out: int = 0           # MCAP messages written (bus messages + derived)
    topics: dict = field(default_factory=dict)   # topic -> messages written
    undecoded: dict = field(default_factory=dict)
    derive_errors: dict = field(default_factory=dict)
    log_problems: list = field(default_factory=list)   # damaged stretches of the log (hhr.lcmlog), skipped

    def summary(self) -> dict:
        return {"messages_in": self.messages_in, "messages_out": self.messages_out, "topics": self.topics,
                "undecoded": self.undecoded, "derive_errors": self.derive_errors,
                "log_problems": self.log_problems}


def native_writer():
    """The compiled MCAP writer (``hhr_mcap``: the official ``mcap`` crate, built by ``make build``
    from rust_modules/hhr_mcap), or None where it is not built (no cargo on the machine)."""
    try:
        import hhr_mcap
    except ImportError:
        return None
    if not hasattr(hhr_mcap.Writer, "write_lcm"):   # built from an older crate: make build rebuilds it
        print("hhr log export: hhr_mcap is older than this code (no write_lcm): run make build; using the "
              "mcap package's writer", file=sys.stderr)
        return None
    return hhr_mcap.Writer


class McapSink:
    """Converter output -> an MCAP file (schemas and channels registered once, sequence numbers per
    channel from 1).

    ``writer="native"`` (the default where it is built): ``hhr_mcap.Writer``, the official ``mcap``
    crate, ~0.5 us a message; ``"python"``: the ``mcap`` package's ``Writer``, ~6-13 us a message
    (it writes each record field by field into a BytesIO), the fallback where the native one is not
    built. Both write the same records: zstd chunks of ``chunk_size`` uncompressed bytes, message
    and chunk indexes, statistics, summary.
    """

    def __init__(self, path: Path | str, chunk_size: int = 1 << 20, writer: str | None = None,
                 thread: bool = True):
        native = native_writer()
        if writer is None:
            writer = "native" if native is not None else "python"
            if native is None:
                print("hhr log export: the native MCAP writer (hhr_mcap) is not built (make build; it needs "
                      "cargo): writing with the mcap package's Python writer (decode, JSON and every derived view in Python: the export takes ~4x the CPU)", file=sys.stderr)
        if writer == "native":
            if native is None:
                raise RuntimeError("the native MCAP writer (hhr_mcap) is not built: run make build "
                                   "(it needs cargo), or use the mcap package's writer")
            # zstd level 1: on our JSON as small as the default level 3 and ~1.7x faster
            # thread: chunks, indexes and zstd on the writer's own thread (a second core's work)
            self.w = native(str(path), chunk_size=chunk_size, compression="zstd", compression_level=1,
                            library="hhr log export", thread=thread)
            self._f = None
            self._add_schema = self.w.add_schema
            self._add_channel = self.w.add_channel
            self.write_id = self.w.write            # (channel id, log ns, publish ns, data)
        elif writer == "python":
            from mcap.writer import CompressionType, Writer
            self._f = open(path, "wb")
            self.w = Writer(self._f, chunk_size=chunk_size, compression=CompressionType.ZSTD)
            self.w.start(profile="", library="hhr log export")
            self._add_schema = self.w.register_schema
            self._add_channel = lambda sid, topic, enc, md: self.w.register_channel(topic, enc, sid, md)
            seq: dict[int, int] = {}
            self._seq = seq
            add = self.w.add_message

            def write_id(cid, log_ns, pub_ns, data):
                n = seq[cid] = seq.get(cid, 0) + 1
                add(cid, log_ns, data, pub_ns, n)
            self.write_id = write_id
        else:
            raise ValueError(f"MCAP writer {writer!r}: give 'native' or 'python'")
        self.kind = writer
        self.schemas: dict[tuple, int] = {}
        self.channels: dict[tuple, int] = {}     # Topic.key -> channel id
        self._by_obj: dict[int, tuple] = {}      # id(Topic) -> (Topic, channel id): no tuple hashing per message
        self._topic_of: dict[int, str] = {}
        self.counts: dict[str, int] = {}         # topic -> messages written (after finish)

    def channel_id(self, t: Topic) -> int:
        cid = self.channels.get(t.key)
        if cid is None:
            sk = (t.schema_name, t.schema_encoding, t.schema_data)
            sid = self.schemas.get(sk)
            if sid is None:
                sid = self._add_schema(t.schema_name, t.schema_encoding, t.schema_data)
                self.schemas[sk] = sid
            cid = self._add_channel(sid, t.topic, t.message_encoding, dict(t.metadata))
            self.channels[t.key] = cid
            self._topic_of[cid] = t.topic
        return cid

    def write(self, t: Topic, data: bytes, log_ns: int, pub_ns: int):
        e = self._by_obj.get(id(t))
        if e is None or e[0] is not t:
            e = self._by_obj[id(t)] = (t, self.channel_id(t))
        self.write_id(e[1], log_ns, pub_ns, data)

    def lcm_route(self, plan: dict, channel: str = "") -> int:
        """(native writer only) A route for ``write_lcm`` from ``Converter.native_route``'s plan: the
        message's JSON on its topic, its pose as /tf where the plan says, the pose returned where
        Python derives more from it."""
        tf = plan["tf"]
        cid = self.channel_id(plan["topic"])
        tfa = None if tf is None else (self.channel_id(tf[0]), tf[1], tf[2])
        return self.w.add_lcm_route(plan["spec"], cid, plan["utime"], plan["pos"], plan["quat"], tfa,
                                    plan["pose_derive"] is not None, plan["tip_error"] is not None,
                                    plan.get("track", 0), plan.get("angle", -1), channel)

    def finish(self, metadata: dict[str, str] | None = None):
        if metadata:
            self.w.add_metadata("hhr.export", metadata)
        if self.kind == "native":
            per_channel = self.w.finish()
        else:
            self.w.finish()
            if self._f is not None:
                self._f.close()
            per_channel = self._seq
        self.counts = {}
        for cid, n in per_channel.items():
            topic = self._topic_of[cid]
            self.counts[topic] = self.counts.get(topic, 0) + n


def find_scene(log: Path) -> Path | None:
    """The run folder's scene.json (written by the drawing / spray rigs beside bus.lcmlog), if any."""
    p = log.parent / "scene.json"
    return p if p.exists() else None


def _loop_python(events, conv: Converter, sink: McapSink, bar) -> tuple[int, int]:
    """Every event through ``Converter.convert`` (decode, JSON, derived views in Python) into the
    sink: the path of the mcap package's writer."""
    write = sink.write
    convert = conv.convert
    done = n = 0
    first = True
    for log_us, channel, data, pos in events:
        log_ns = log_us * 1000
        if first:
            first = False
            for t, d, pub in conv.start(log_ns):
                write(t, d, log_ns, pub)
        for t, d, pub in convert(channel, data, log_ns):
            write(t, d, log_ns, pub)
        n += 1
        if bar is not None and n & 0x3FFF == 0:
            bar.update(pos - done)
            done = pos
    return n, done


def _loop_native(log: Path, conv: Converter, sink: McapSink, bar, problems: list) -> tuple[int, int]:
    """The same messages as ``_loop_python``, written by the compiled writer: it walks the log
    itself (``hhr_mcap.LogWalk`` over hhr.lcmlog.LogReader's map, LogReader's walk and damage
    handling) and writes each bus message's JSON and what the export derives from the poses, the
    joint angles and the targets (/tf of each pose and of the tool chain, the ESKF-vs-truth and
    tip errors) with no Python per message (``Writer.pump``). It hands Python only what Python
    derives (the scene's progress, RIG_STATUS, paint, PM_OUTPUT), the first event of each
    (channel, type), payloads that do not decode, and notes: a derived channel to register, a
    failed derived view."""
    import mmap

    import hhr_mcap
    from hhr.lcmlog import RELEASE_BYTES, LogReader, Problem
    w = sink.w
    write = sink.write
    write_lcm = w.write_lcm
    pump = w.pump
    routes: dict[tuple, tuple | None] = {}
    r: Any    # a route, None (not an hhr type) or False (not seen yet)
    undecoded = conv.undecoded
    derive_errors = conv.derive_errors
    slot_topic = {0: lambda: conv._wk_topic("/tf", FrameTransforms), 1: conv._error_topic}

    def notes():
        for kind, v in w.take_notes():
            if kind == "channel":       # the first derived message on it: registered now, as the Python path does
                w.set_channel(v, sink.channel_id(slot_topic[v]()))
            else:                       # a derived view failed: counted (Converter's key)
                derive_errors[v] = derive_errors.get(v, 0) + 1

    done = 0
    first = True
    with LogReader(log) as reader:
        mm = reader._mm
        release = getattr(mm, "madvise", None) if hasattr(mmap, "MADV_DONTNEED") else None
        released = 0
        walk = hhr_mcap.LogWalk(mm)
        try:
            while True:
                ev = pump(walk)
                if ev is None:
                    pos = walk.pos
                    break
                if ev[0] == 1:
                    _, log_us, channel, data, pos = ev
                    log_ns = log_us * 1000
                    if first:
                        first = False
                        for t, d, pub in conv.start(log_ns):
                            write(t, d, log_ns, pub)
                    key = (channel, data[:8])
                    r = routes.get(key, False)
                    if r is False:
                        plan = conv.native_route(channel, key[1])
                        if plan is None:
                            r = None
                        else:
                            if plan["angle"] >= 0:
                                w.set_chain(*conv._chainer().native_params())
                            r = (sink.lcm_route(plan, channel), plan["decode"], plan["derive"], plan["pose_derive"])
                            if r[2] is None and r[3] is None:
                                w.bind_last(r[0])      # nothing for Python: the writer does it from now on
                        routes[key] = r
                    if r is None:
                        undecoded[channel] = undecoded.get(channel, 0) + 1
                    else:
                        rid, decode, derive, pose_derive = r
                        pub = write_lcm(rid, log_ns, data)
                        notes()
                        if pub is None:
                            undecoded[channel] = undecoded.get(channel, 0) + 1
                        elif derive is not None or type(pub) is tuple:
                            conv._stamp_ns = log_ns
                            out: list = []
                            try:
                                if type(pub) is tuple:
                                    pub, utime, p, q = pub
                                    pose_derive(conv, channel, utime, p, q, pub, out)
                                else:
                                    derive(conv, channel, decode(data), pub, out)
                            except Exception as e:   # a derived view must never stop the export; counted
                                k = f"{channel}: {type(e).__name__}: {e}"[:200]
                                derive_errors[k] = derive_errors.get(k, 0) + 1
                            for t, d, p in out:
                                write(t, d, log_ns, p)
                elif ev[0] == 2:
                    pos = ev[1]
                    notes()
                else:
                    pos = ev[1]
                    if bar is not None:
                        bar.update(pos - done)
                        done = pos
                # the pages behind the read position go back (as LogReader does), else RSS grows with the log
                if release is not None and pos - released >= RELEASE_BYTES and pos - pos % mmap.PAGESIZE > released:
                    upto = pos - pos % mmap.PAGESIZE
                    release(mmap.MADV_DONTNEED, released, upto - released)
                    released = upto
            n = walk.events
            problems.extend(Problem(*p) for p in walk.problems)
        finally:
            walk.release()
    return n, done


def export(log: Path, out: Path, scene: dict | None = None, progress: bool = False,
           converter: Converter | None = None, writer: str | None = None) -> ExportResult:
    """Write ``log`` as MCAP to ``out`` (see the module doc); returns the counts."""
    conv = converter or Converter(scene=scene)
    res = ExportResult()
    size = os.path.getsize(log)
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=size, unit="B", unit_scale=True, desc=f"export {log.name}", file=sys.stderr,
                   mininterval=0.5)
    tmp = out.with_name(out.name + ".part")
    sink = McapSink(tmp, writer=writer)
    problems: list = []
    if sink.kind == "native":
        n, done = _loop_native(log, conv, sink, bar, problems)
    else:
        n, done = _loop_python(read_log(log, problems), conv, sink, bar)
    res.messages_in = n
    res.undecoded = dict(conv.undecoded)
    res.derive_errors = dict(conv.derive_errors)
    res.log_problems = [str(pr) for pr in problems]
    for pr in res.log_problems:
        print(f"hhr log export: {log}: damaged log, {pr}", file=sys.stderr)
    sink.finish({"source_log": log.name, "messages_in": str(n),
                 "undecoded": json.dumps(res.undecoded), "derive_errors": json.dumps(res.derive_errors),
                 "log_problems": json.dumps(res.log_problems)})
    res.topics = dict(sink.counts)
    res.messages_out = sum(sink.counts.values())
    os.replace(tmp, out)
    if bar is not None:
        bar.update(size - done)
        bar.close()
    return res
