#!/usr/bin/env python3
"""glb_to_gltf.py IN.glb OUT.gltf: the same asset as JSON glTF with its one buffer as a data URI
(a seed for fuzz_gltf that exercises the JSON and base64 paths as well as the binary one)."""
import base64
import json
import struct
import sys

data = open(sys.argv[1], "rb").read()
magic, _version, _length = struct.unpack_from("<4sII", data, 0)
assert magic == b"glTF", "not a .glb"
pos, doc, binary = 12, None, b""
while pos < len(data):
    size, kind = struct.unpack_from("<II", data, pos)
    chunk = data[pos + 8:pos + 8 + size]
    if kind == 0x4E4F534A:  # JSON
        doc = json.loads(chunk)
    elif kind == 0x004E4942:  # BIN
        binary = chunk
    pos += 8 + size
doc["buffers"][0]["uri"] = "data:application/octet-stream;base64," + base64.b64encode(binary).decode()
json.dump(doc, open(sys.argv[2], "w"))
