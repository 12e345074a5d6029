"""A Foxglove WebSocket viewer, as a third party writes one: Python
`websockets` with the subprotocol `foxglove.sdk.v1`. It connects (trying
until the server is up), reads serverInfo and the advertisement, subscribes
to every channel, and collects the binary messages for SECONDS, decoding each
with the protobuf descriptor its channel advertised. With --stall it stops
reading after the first message (a viewer that hangs).

Usage: live_client.py PORT SECONDS OUT.json [--stall]; writes OUT.json."""

import asyncio
import base64
import json
import struct
import sys
import time

import websockets
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from google.protobuf.json_format import MessageToDict


async def main(port, seconds, out, stall):
    deadline = time.monotonic() + 30
    while True:
        try:
            ws = await websockets.connect(f"ws://127.0.0.1:{port}", subprotocols=["foxglove.sdk.v1"], max_size=None)
            break
        except OSError:
            if time.monotonic() > deadline:
                raise
            await asyncio.sleep(0.05)
    info, channels, subs, got = None, {}, {}, {}
    started = None
    async with ws:
        while time.monotonic() - (started or time.monotonic()) < seconds:
            try:
                msg = await asyncio.wait_for(ws.recv(), timeout=2)
            except (asyncio.TimeoutError, websockets.ConnectionClosed):
                break
            if isinstance(msg, str):
                m = json.loads(msg)
                if m["op"] == "serverInfo":
                    info = m
                elif m["op"] == "advertise":
                    new = []
                    for c in m["channels"]:
                        pool = descriptor_pool.DescriptorPool()
                        fds = descriptor_pb2.FileDescriptorSet.FromString(base64.b64decode(c["schema"]))
                        for f in fds.file:
                            pool.Add(f)
                        cls = message_factory.GetMessageClass(pool.FindMessageTypeByName(c["schemaName"]))
                        channels[c["id"]] = (c, cls)
                        sub = len(subs) + 1
                        subs[sub] = c["id"]
                        new.append({"id": sub, "channelId": c["id"]})
                    await ws.send(json.dumps({"op": "subscribe", "subscriptions": new}))
                continue
            if msg[0] != 1:
                continue
            started = started or time.monotonic()
            sub, log_time = struct.unpack_from("<IQ", msg, 1)
            c, cls = channels[subs[sub]]
            payload = msg[13:]
            decoded = MessageToDict(cls.FromString(payload), preserving_proto_field_name=True)
            got.setdefault(c["topic"], []).append({"t": time.monotonic(), "log_time": log_time, "hex": payload.hex(), "cycle": int(decoded.get("cycle", 0))})
            if stall:
                await asyncio.sleep(seconds)
                break
    adv = [{"topic": c["topic"], "encoding": c["encoding"], "schemaName": c["schemaName"], "schemaEncoding": c.get("schemaEncoding")} for c, _ in channels.values()]
    with open(out, "w") as f:
        json.dump({"server_info": info, "advertised": adv, "messages": got}, f)


asyncio.run(main(int(sys.argv[1]), float(sys.argv[2]), sys.argv[3], "--stall" in sys.argv))
