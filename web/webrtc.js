// fovea's WebRTC page: the headset app's side of the link in a browser (see webrtc.html).
// window.fovea holds what it saw, for the tests (web/tests/webrtc.mjs).
'use strict';
const params = new URLSearchParams(location.search);
const token = params.get('token');
const auth = token ? `token=${encodeURIComponent(token)}` : '';
const $ = (id) => document.getElementById(id);
const fovea = window.fovea = {
  ids: [[], []], bytes: [0, 0], decoded: [0, 0], welcome: null, feedback: null, feedbackCount: 0,
  originalKeys: null, events: [], errors: [], sent: 0, connection: 'new',
};
const state = { engaged: false, press: null, gaze: null, channel: null };

// The app's message: still hands, the mouse as both eyes' gaze, the newest id of each eye.
function headsetData() {
  const v3 = (x, y, z) => ({ x, y, z });
  const v2 = (x, y) => ({ x, y });
  const q = { x: 0, y: 0, z: 0, w: 1 };
  const last = (eye) => fovea.ids[eye].length ? fovea.ids[eye][fovea.ids[eye].length - 1] : 0;
  const gaze = state.gaze || [0, 0]; // (0, 0): the app's "the eye ray missed"
  const press = state.press;
  state.press = null;
  return {
    HPosition: v3(0, 1.6, 0), HRotation: q,
    LPosition: v3(-0.2, 1.2, 0.3), LRotation: q, LThumbstick: v2(0, 0), LIndexTrigger: 0, LHandTrigger: 0,
    LButtonOne: press === 'save', LButtonTwo: press === 'redo', LButtonThumbstick: false,
    RPosition: v3(0.2, 1.2, 0.3), RRotation: q, RThumbstick: v2(0, 0), RIndexTrigger: 0, RHandTrigger: 0,
    RButtonOne: state.engaged, RButtonTwo: false, RButtonThumbstick: false,
    LEyePixel: v2(gaze[0], gaze[1]), REyePixel: v2(gaze[0], gaze[1]),
    LeftTimestamp: last(0), RightTimestamp: last(1),
  };
}

function onControl(text) {
  const m = JSON.parse(text);
  if (!fovea.originalKeys) fovea.originalKeys = Object.keys(m).filter((k) => k !== 'fovea').sort();
  const f = m.fovea || {};
  if (f.type === 'welcome') fovea.welcome = f;
  else if (f.type === 'feedback') { fovea.feedback = f; fovea.feedbackCount += 1; }
  else if (f.type === 'saved') fovea.events.push(f);
  else if (f.type === 'error') fovea.errors.push(f);
  $('status').textContent = `${m.info}\n${f.type === 'feedback' ? f.status : ''}`;
}

async function start() {
  const reply = await fetch(`/webrtc/offer?${auth}&client=fovea-web/webrtc&gaze_source=mouse`);
  if (!reply.ok) throw new Error(`offer: ${reply.status} ${await reply.text()}`);
  const offer = await reply.json();
  // The eyes in m-line order: left, then right.
  const mids = [];
  let video = false;
  for (const line of offer.sdp.split(/\r?\n/)) {
    if (line.startsWith('m=')) video = line.startsWith('m=video');
    else if (video && line.startsWith('a=mid:')) mids.push(line.slice(6).trim());
  }
  const worker = new Worker('/webrtc-worker.js');
  worker.onmessage = (e) => {
    const { eye, id, bytes } = e.data;
    fovea.ids[eye].push(id);
    fovea.bytes[eye] += bytes;
  };
  const pc = new RTCPeerConnection();
  pc.onconnectionstatechange = () => { fovea.connection = pc.connectionState; };
  pc.ontrack = (e) => {
    const eye = mids.indexOf(e.transceiver.mid);
    if (eye < 0) return;
    e.receiver.transform = new RTCRtpScriptTransform(worker, { eye });
    const element = $(eye === 0 ? 'left' : 'right');
    element.srcObject = new MediaStream([e.track]);
    const count = () => { fovea.decoded[eye] += 1; element.requestVideoFrameCallback(count); };
    element.requestVideoFrameCallback(count);
  };
  pc.ondatachannel = (e) => {
    const channel = e.channel;
    channel.onmessage = (m) => onControl(typeof m.data === 'string' ? m.data : new TextDecoder().decode(m.data));
    channel.onopen = () => {
      state.channel = channel;
      // 20 Hz, as the app; binary UTF-8 JSON, as the app.
      setInterval(() => {
        if (channel.readyState !== 'open') return;
        channel.send(new TextEncoder().encode(JSON.stringify(headsetData())));
        fovea.sent += 1;
      }, 50);
    };
  };
  await pc.setRemoteDescription(offer);
  const answer = await pc.createAnswer();
  await pc.setLocalDescription(answer);
  // Posted at once, without candidates, as the app does: the robot learns this side's address
  // from its connectivity checks.
  const posted = await fetch(`/webrtc/answer?${auth}`, {
    method: 'POST', headers: { 'Content-Type': 'application/json' },
    body: JSON.stringify({ sdp: answer.sdp, type: 'answer' }),
  });
  if (!posted.ok) throw new Error(`answer: ${posted.status} ${await posted.text()}`);
}

$('left').addEventListener('mousemove', (e) => {
  const v = e.target;
  if (!v.videoWidth) return;
  // Pixels of the received image, origin top-left (the app's LEyePixel).
  state.gaze = [e.offsetX / v.clientWidth * v.videoWidth, e.offsetY / v.clientHeight * v.videoHeight];
});
$('left').addEventListener('mouseleave', () => { state.gaze = null; });
addEventListener('keydown', (e) => {
  if (e.repeat) return;
  if (e.code === 'Space') { state.engaged = !state.engaged; e.preventDefault(); }
  if (e.code === 'Enter') state.press = 'save';
  if (e.code === 'Backspace') state.press = 'redo';
});
start().catch((e) => { fovea.errors.push(String(e)); $('status').textContent = String(e); });
