"""Reading exported MCAP files back as a third party would: the mcap reader, jsonschema, and
protobuf classes built from the FileDescriptorSet stored in the file (not from our code)."""
from __future__ import annotations

import json

from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from google.protobuf.json_format import MessageToDict


class ProtoDecoder:
    """Decode protobuf messages with the schema carried in the MCAP file / WebSocket advertisement."""

    def __init__(self):
        self.classes = {}

    def cls(self, name: str, data: bytes):
        c = self.classes.get(name)
        if c is None:
            fds = descriptor_pb2.FileDescriptorSet.FromString(data)
            pool = descriptor_pool.DescriptorPool()
            pending = list(fds.file)
            added: set[str] = set()
            while pending:   # add files after their dependencies
                progressed = False
                for fd in list(pending):
                    if all(d in added for d in fd.dependency):
                        pool.Add(fd)
                        added.add(fd.name)
                        pending.remove(fd)
                        progressed = True
                assert progressed, f"unresolvable dependencies in {name}'s schema"
            c = message_factory.GetMessageClass(pool.FindMessageTypeByName(name))
            self.classes[name] = c
        return c

    def decode(self, name: str, schema_data: bytes, payload: bytes) -> dict:
        m = self.cls(name, schema_data).FromString(payload)
        return MessageToDict(m, preserving_proto_field_name=True, always_print_fields_with_no_presence=True)


def read_mcap(path):
    """[(schema, channel, message)] of every message, in file order."""
    from mcap.reader import make_reader
    with open(path, "rb") as f:
        return list(make_reader(f).iter_messages(log_time_order=False))


def ts_ns(ts: dict) -> int:
    """A protobuf Timestamp as MessageToDict gives it (RFC 3339 string) -> ns since the epoch."""
    from google.protobuf.timestamp_pb2 import Timestamp
    t = Timestamp()
    t.FromJsonString(ts)
    return t.seconds * 1_000_000_000 + t.nanos


def schema_json(schema) -> dict:
    return json.loads(schema.data)
