"""A headset on fovea's WebRTC link, built on aiortc (PyPI) the way the original app is built
on Unity's WebRTC: it answers fovea's offer, takes each eye's frame id from the last 4 bytes of
the frame (the trailer) and strips them before decoding, and sends the app's HeadsetData JSON
as binary data-channel messages at the app's 20 Hz. Prints one JSON line of what it saw.

    python webrtc_headset.py http://HOST:PORT [--token T] [--record-s 4] [--hz 20]
        [--gaze 0.25 0.75] [--save]

Script: 1 s idle, then A held (engaged, recording) for --record-s seconds, then A released
and, with --save, X pressed once (the server saves; it must run with --keep-failed, for the
hands do not move). The gaze is the point (--gaze) of each received image, in its pixels.
"""

import argparse
import asyncio
import json
import logging
import os
import sys
import time
import urllib.request

import aiortc.codecs.vpx as vpx
from aiortc import RTCPeerConnection, RTCSessionDescription
from aiortc.rtcrtpreceiver import RTCRtpReceiver

TRAILER = 4


def http(method, url, body=None):
    data = None if body is None else json.dumps(body).encode()
    request = urllib.request.Request(url, data=data, method=method, headers={"Content-Type": "application/json"})
    with urllib.request.urlopen(request, timeout=10) as reply:
        text = reply.read().decode()
        return json.loads(text) if text else None


def headset_data(engaged, save, gaze_px, ids):
    """The app's message (U:WebRTCStreamer.cs HeadsetData), a still operator."""
    v3 = lambda x, y, z: {"x": x, "y": y, "z": z}
    q = {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}
    v2 = lambda x, y: {"x": x, "y": y}
    return {
        "HPosition": v3(0.0, 1.6, 0.0), "HRotation": q,
        "LPosition": v3(-0.2, 1.2, 0.3), "LRotation": q, "LThumbstick": v2(0.0, 0.0),
        "LIndexTrigger": 0.0, "LHandTrigger": 0.0,
        "LButtonOne": save, "LButtonTwo": False, "LButtonThumbstick": False,
        "RPosition": v3(0.2, 1.2, 0.3), "RRotation": q, "RThumbstick": v2(0.0, 0.0),
        "RIndexTrigger": 0.0, "RHandTrigger": 0.0,
        "RButtonOne": engaged, "RButtonTwo": False, "RButtonThumbstick": False,
        "LEyePixel": v2(*gaze_px[0]), "REyePixel": v2(*gaze_px[1]),
        "LeftTimestamp": ids[0], "RightTimestamp": ids[1],
    }


async def main():
    if os.environ.get("FOVEA_WEBRTC_DEBUG"):
        logging.basicConfig(level=logging.DEBUG, stream=sys.stderr)
    parser = argparse.ArgumentParser()
    parser.add_argument("server")
    parser.add_argument("--token")
    parser.add_argument("--record-s", type=float, default=4.0)
    parser.add_argument("--hz", type=float, default=20.0)
    parser.add_argument("--gaze", type=float, nargs=2, default=[0.25, 0.75])
    parser.add_argument("--save", action="store_true")
    parser.add_argument("--malformed", action="store_true",
                        help="first send bad messages of five kinds; each must come back as an error")
    args = parser.parse_args()
    token = f"token={args.token}&" if args.token else ""

    pc = RTCPeerConnection()  # no ICE servers: host candidates, as fovea's default
    receivers = []  # left, right: the offer's m-line order
    arrivals = [[], []]  # (frame id, arrival time s) of each frame's last packet, per eye
    payload_bytes = [0, 0]
    decoded = [0, 0]

    # The app's encoded-frame transform, at the packet level: the last packet of a frame
    # (RTP marker) ends with the 4-byte big-endian id (aiortc's jitter buffer would hand the
    # frame over only when the next one starts, a frame period later).
    handle_rtp = RTCRtpReceiver._handle_rtp_packet

    async def on_rtp(self, packet, arrival_time_ms):
        if self in receivers:
            eye = receivers.index(self)
            payload_bytes[eye] += len(packet.payload)
            if packet.marker and len(packet.payload) >= TRAILER:
                frame_id = int.from_bytes(packet.payload[-TRAILER:], "big")
                if not any(f == frame_id for f, _ in arrivals[eye][-4:]):  # retransmissions
                    arrivals[eye].append((frame_id, time.monotonic()))
        await handle_rtp(self, packet, arrival_time_ms)

    RTCRtpReceiver._handle_rtp_packet = on_rtp
    # ... and the frame goes to the decoder without its trailer.
    decode = vpx.Vp8Decoder.decode

    def decode_without_trailer(self, frame):
        frame.data = frame.data[:-TRAILER]
        return decode(self, frame)

    vpx.Vp8Decoder.decode = decode_without_trailer

    control = {"channel": None, "welcome": None, "saved": None, "episodes": [], "feedback": 0,
               "original_keys": None, "errors": [], "rejections": [], "bad_sent": 0}
    opened = asyncio.Event()
    saved = asyncio.Event()

    @pc.on("datachannel")
    def on_datachannel(channel):
        control["channel"] = channel
        control["label"] = channel.label

        @channel.on("message")
        def on_message(message):
            if not isinstance(message, str):
                control["errors"].append("the robot sent a binary control message")
                return
            m = json.loads(message)
            keys = sorted(k for k in m if k != "fovea")
            if control["original_keys"] is None:
                control["original_keys"] = keys
            fovea = m.get("fovea") or {}
            kind = fovea.get("type")
            if kind == "welcome":
                control["welcome"] = fovea
                opened.set()
            elif kind == "feedback":
                control["feedback"] += 1
                control["last_info"] = m.get("info")
            elif kind == "episode":
                control["episodes"].append(fovea)
            elif kind == "saved":
                control["saved"] = fovea
                saved.set()
            elif kind == "error":
                if fovea.get("code") in ("malformed", "too_large") and len(control["rejections"]) < control["bad_sent"]:
                    control["rejections"].append(fovea["code"])
                else:
                    control["errors"].append(fovea)

    async def count(track, eye):
        try:
            while True:
                await track.recv()
                decoded[eye] += 1
        except Exception:
            pass

    @pc.on("connectionstatechange")
    def on_state():
        print(f"connection: {pc.connectionState}", file=sys.stderr)

    offer = http("GET", f"{args.server}/webrtc/offer?{token}client=aiortc-headset&gaze_source=scripted")
    await pc.setRemoteDescription(RTCSessionDescription(offer["sdp"], offer["type"]))
    transceivers = pc.getTransceivers()
    video = [t for t in transceivers if t.kind == "video"]
    receivers.extend(t.receiver for t in video)
    counters = [asyncio.ensure_future(count(t.receiver.track, k)) for k, t in enumerate(video)]
    answer = await pc.createAnswer()
    await pc.setLocalDescription(answer)  # aiortc gathers here: the answer has its candidates
    http("POST", f"{args.server}/webrtc/answer?{token[:-1]}", {"sdp": pc.localDescription.sdp, "type": "answer"})

    await asyncio.wait_for(opened.wait(), 20)
    image = control["welcome"]["image"]
    w, h = image["width"], image["height"]
    gaze_px = [(args.gaze[0] * w, args.gaze[1] * h)] * 2
    period = 1.0 / args.hz
    if args.malformed:
        # Not UTF-8, not JSON, a key missing, a trigger out of range, too large: answered and
        # counted by the server, never applied.
        good = headset_data(False, False, gaze_px, [0, 0])
        missing = dict(good)
        del missing["RightTimestamp"]
        squeezed = dict(good, RIndexTrigger=1.5)
        bad = [b"\xff\xfe", b"not json", json.dumps(missing).encode(), json.dumps(squeezed).encode(),
               b" " * (16 * 1024 + 1)]
        control["bad_sent"] = len(bad)
        for message in bad:
            control["channel"].send(message)
        deadline = time.monotonic() + 5
        while len(control["rejections"]) < len(bad) and time.monotonic() < deadline:
            await asyncio.sleep(0.05)
    start = time.monotonic()
    engaged_window = None
    pressed = False
    sent = 0
    while True:
        now = time.monotonic() - start
        ids = [a[-1][0] if a else 0 for a in arrivals]
        engaged = 1.0 <= now < 1.0 + args.record_s
        if engaged and engaged_window is None:
            engaged_window = [time.monotonic(), None]
        if not engaged and engaged_window is not None and engaged_window[1] is None:
            engaged_window[1] = time.monotonic()
        save = args.save and now >= 1.5 + args.record_s and not pressed
        pressed |= save
        control["channel"].send(json.dumps(headset_data(engaged, save, gaze_px, ids)).encode())
        sent += 1
        if now >= 1.0 + args.record_s + (1.0 if args.save else 0.5):
            break
        await asyncio.sleep(period)
    if args.save:
        try:
            await asyncio.wait_for(saved.wait(), 10)
        except asyncio.TimeoutError:
            control["errors"].append("no saved message within 10 s")
    t0, t1 = engaged_window
    per_eye = []
    for eye in range(2):
        ids = [f for f, _ in arrivals[eye]]
        during = [f for f, t in arrivals[eye] if t0 <= t <= t1]
        per_eye.append({
            "frames": len(ids),
            "increasing": all(a < b for a, b in zip(ids, ids[1:])),
            "frames_per_s": len(during) / (t1 - t0),
            "decoded": decoded[eye],
            "payload_kbit_per_s": payload_bytes[eye] * 8 / 1000 / (time.monotonic() - start),
        })
    both = set(f for f, _ in arrivals[0]) & set(f for f, _ in arrivals[1])
    report = {
        "eyes": per_eye,
        "ids_in_both_eyes": len(both),
        "first_ids": [[f for f, _ in a[:3]] for a in arrivals],
        "label": control.get("label"),
        "original_keys": control["original_keys"],
        "welcome": control["welcome"],
        "feedback_messages": control["feedback"],
        "feedback_per_s": control["feedback"] / (time.monotonic() - start),
        "last_info": control.get("last_info"),
        "saved": control["saved"],
        "headset_messages_sent": sent,
        "errors": [str(e) for e in control["errors"]],
        "rejections": control["rejections"],
    }
    for c in counters:
        c.cancel()
    await pc.close()
    print(json.dumps(report))


asyncio.run(main())
