#!/usr/bin/env python3
"""Write the LPC17xx boot ROM's vector checksum into a .bin: word 7 = -(sum of words 0..6)."""
import struct
import sys

path = sys.argv[1]
b = bytearray(open(path, "rb").read())
words = struct.unpack_from("<7I", b, 0)
struct.pack_into("<I", b, 28, (-sum(words)) & 0xFFFFFFFF)
open(path, "wb").write(b)
