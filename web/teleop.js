// fovea teleop client: desktop (keyboard + mouse gaze) and WebXR (head, controllers, head-ray
// gaze). Speaks protocol 1 (docs/teleop-protocol.md). Poses are in the WebXR frame: +x right,
// +y up, -z forward, metres; quaternions [x, y, z, w]. Gaze in pixels of the received image.
'use strict';

const PROTOCOL = 1;
const MOVE_M_PER_S = 0.12;
const TURN_RAD_PER_S = Math.PI / 3;
const HEAD_RAD_PER_S = Math.PI / 4;

const $ = (id) => document.getElementById(id);
const params = new URLSearchParams(location.search);

// --- quaternions [x, y, z, w] --------------------------------------------------------------
function qmul(a, b) {
  const [ax, ay, az, aw] = a, [bx, by, bz, bw] = b;
  return [aw * bx + ax * bw + ay * bz - az * by, aw * by - ax * bz + ay * bw + az * bx,
          aw * bz + ax * by - ay * bx + az * bw, aw * bw - ax * bx - ay * by - az * bz];
}
function qaxis(axis, angle) {
  const s = Math.sin(angle / 2);
  return [axis[0] * s, axis[1] * s, axis[2] * s, Math.cos(angle / 2)];
}
function qnorm(q) {
  const n = Math.hypot(...q);
  return q.map((v) => v / n);
}

// --- state (window.fovea: for the console and the browser test) ----------------------------
const state = {
  ws: null,
  image: { width: 320, height: 240 },
  stereo: params.get('mono') === null,
  gazeSource: 'mouse',
  displayed: { left: null, right: null },
  lastReplied: null,
  frames: 0,
  fps: 0,
  feedback: null,
  episode: null,
  welcome: null,
  events: [],
  errors: [],
  gaze: null,
  engaged: false,
  selected: 'right',
  keys: new Set(),
  head: { position: [0, 1.6, 0], orientation: [0, 0, 0, 1] },
  hands: {
    left: { position: [-0.2, 1.2, -0.4], orientation: [0, 0, 0, 1], trigger: 0, grip: 0, thumbstick: [0, 0], buttons: [] },
    right: { position: [0.2, 1.2, -0.4], orientation: [0, 0, 0, 1], trigger: 0, grip: 0, thumbstick: [0, 0], buttons: [] },
  },
  gripperClosed: { left: false, right: false },
  xr: null,
};
window.fovea = state;

const canvases = { left: $('left'), right: $('right') };
const contexts = { left: canvases.left.getContext('2d'), right: canvases.right.getContext('2d') };
const bitmaps = { left: null, right: null };

// --- connection ---------------------------------------------------------------------------
// Reconnects after the old socket has closed (the server keeps one operator at a time), and
// retries while the server says it is busy.
function connect() {
  const old = state.ws;
  if (old && old.readyState !== WebSocket.CLOSED) {
    old.onclose = () => openSocket();
    old.close();
  } else {
    openSocket();
  }
}

// The WebRTC mode keeps the page's token.
if (params.get('token')) {
  document.getElementById('webrtc-mode').href = `/webrtc.html?token=${encodeURIComponent(params.get('token'))}`;
}

function openSocket() {
  const url = new URL('ws', location.href);
  url.protocol = location.protocol === 'https:' ? 'wss:' : 'ws:';
  if (params.get('token')) url.searchParams.set('token', params.get('token'));
  const ws = new WebSocket(url);
  ws.binaryType = 'arraybuffer';
  state.ws = ws;
  state.displayed = { left: null, right: null };
  state.lastReplied = null;
  ws.onopen = () => {
    $('connection').textContent = 'connected';
    $('connection').className = 'open';
    send({ type: 'hello', protocol: PROTOCOL, client: 'fovea-web/' + (state.xr ? 'webxr' : 'desktop'),
           gaze_source: state.gazeSource, stereo: state.stereo });
  };
  ws.onclose = (ev) => {
    if (state.ws !== ws) return;
    $('connection').textContent = 'disconnected' + (ev.reason ? ` (${ev.reason})` : '');
    $('connection').className = 'closed';
    if (ev.code === 1013) setTimeout(() => { if (state.ws === ws) openSocket(); }, 1000); // busy: retry
  };
  ws.onmessage = (ev) => {
    if (typeof ev.data === 'string') onText(JSON.parse(ev.data));
    else onFrame(ev.data);
  };
}

function send(message) {
  if (state.ws && state.ws.readyState === WebSocket.OPEN) state.ws.send(JSON.stringify(message));
}

function onText(m) {
  switch (m.type) {
    case 'welcome':
      state.welcome = m;
      state.image = m.image;
      for (const c of Object.values(canvases)) { c.width = m.image.width; c.height = m.image.height; }
      break;
    case 'episode':
      state.episode = m;
      state.engaged = false;
      $('episode').textContent = `${m.index} (seed ${m.seed}, ${m.variant})`;
      break;
    case 'feedback':
      state.feedback = m;
      showFeedback(m);
      break;
    case 'saved':
      state.events.push(m);
      $('message').textContent = `saved episode ${m.episode_index}: ${m.frames} frames, round trip p95 ${m.latency.p95_ms.toFixed(1)} ms`;
      break;
    case 'error':
      state.errors.push(m);
      $('message').textContent = `${m.code}: ${m.message}`;
      break;
  }
}

function showFeedback(f) {
  const line = $('stateline');
  line.textContent = `${f.state} — ${f.status}`;
  line.className = f.state === 'running' ? 'running' : f.state === 'done' ? 'done' : '';
  $('step').textContent = `${f.step} / ${f.max_steps}`;
  $('reward').textContent = `${f.reward} (best ${f.max_reward}) / ${state.welcome?.max_reward ?? 5}`;
  $('saved').textContent = f.saved_episodes;
  $('latency').textContent = f.latency.count ? `${f.latency.mean_ms.toFixed(1)} ms mean, ${f.latency.p95_ms.toFixed(1)} ms p95` : '–';
  const sync = !f.out_of_sync_left && !f.out_of_sync_right;
  $('sync').textContent = sync ? 'yes' : 'NO: display is behind the stream';
  $('sync').className = sync ? '' : 'warn';
  $('rejected').textContent = f.rejected_messages;
}

async function onFrame(buffer) {
  const view = new DataView(buffer);
  const id = view.getUint32(0, false);
  const eye = view.getUint8(4) === 0 ? 'left' : 'right';
  const bitmap = await createImageBitmap(new Blob([new Uint8Array(buffer, 5)], { type: 'image/jpeg' }));
  // Decoding is asynchronous: never replace a newer image with an older one.
  if (state.displayed[eye] !== null && id < state.displayed[eye]) {
    bitmap.close();
    return;
  }
  if (bitmaps[eye]) bitmaps[eye].close();
  bitmaps[eye] = bitmap;
  contexts[eye].drawImage(bitmap, 0, 0, canvases[eye].width, canvases[eye].height);
  if (state.xr) state.xr.upload(eye, bitmap);
  state.displayed[eye] = id;
  if (eye === 'left') countFrame();
  // One control message per displayed frame: when both eyes show it (or the left, in mono).
  const shown = state.stereo ? state.displayed.left === id && state.displayed.right === id : eye === 'left';
  if (shown && state.lastReplied !== id) {
    state.lastReplied = id;
    sendControl();
  }
}

let fpsCount = 0, fpsStart = performance.now();
function countFrame() {
  state.frames += 1;
  fpsCount += 1;
  const now = performance.now();
  if (now - fpsStart > 1000) {
    state.fps = (1000 * fpsCount) / (now - fpsStart);
    $('fps').textContent = state.fps.toFixed(1);
    fpsCount = 0;
    fpsStart = now;
  }
}

function controller(h) {
  return { pose: { position: h.position, orientation: h.orientation }, trigger: h.trigger, grip: h.grip,
           thumbstick: h.thumbstick, buttons: h.buttons };
}

function sendControl() {
  const g = state.gaze;
  send({
    type: 'control',
    engaged: state.engaged,
    head: { position: state.head.position, orientation: state.head.orientation },
    left: controller(state.hands.left),
    right: controller(state.hands.right),
    gaze: g ? { left: g, right: state.stereo ? g : null } : {},
    displayed: { left: state.displayed.left, right: state.stereo ? state.displayed.right : null },
    t_ms: performance.now(),
  });
}

// --- desktop input --------------------------------------------------------------------------
for (const [eye, canvas] of Object.entries(canvases)) {
  canvas.addEventListener('mousemove', (e) => {
    const r = canvas.getBoundingClientRect();
    const x = ((e.clientX - r.left) / r.width) * state.image.width;
    const y = ((e.clientY - r.top) / r.height) * state.image.height;
    state.gaze = [x, y];
    $('gaze').textContent = `${x.toFixed(0)}, ${y.toFixed(0)} px (${eye} image)`;
  });
  canvas.addEventListener('mouseleave', () => { state.gaze = null; $('gaze').textContent = 'off the image'; });
}

window.addEventListener('keydown', (e) => {
  if (e.target instanceof HTMLInputElement) return;
  const k = e.key.toLowerCase();
  if (['tab', ' ', 'enter', 'backspace', 'arrowup', 'arrowdown', 'arrowleft', 'arrowright'].includes(k)) e.preventDefault();
  if (e.repeat) return;
  if (k === ' ') { state.engaged = !state.engaged; sendControl(); }
  else if (k === 'enter') send({ type: 'command', action: 'save' });
  else if (k === 'backspace') send({ type: 'command', action: 'redo' });
  else if (k === 'tab') { state.selected = state.selected === 'right' ? 'left' : 'right'; $('arm').textContent = state.selected; }
  else if (k === 'c') state.gripperClosed[state.selected] = !state.gripperClosed[state.selected];
  else if (k === 'm') setStereo(!state.stereo);
  else state.keys.add(k);
});
window.addEventListener('keyup', (e) => state.keys.delete(e.key.toLowerCase()));
window.addEventListener('blur', () => state.keys.clear());
$('mono').addEventListener('click', () => setStereo(!state.stereo));

function setStereo(stereo) {
  state.stereo = stereo;
  $('views').className = stereo ? '' : 'mono';
  connect();
}

let lastTick = performance.now();
function tick(now) {
  const dt = Math.min(0.1, (now - lastTick) / 1000);
  lastTick = now;
  if (!state.xr) integrateKeys(dt);
  requestAnimationFrame(tick);
}

function integrateKeys(dt) {
  const h = state.hands[state.selected];
  const k = state.keys;
  const axis = (plus, minus) => (k.has(plus) ? 1 : 0) - (k.has(minus) ? 1 : 0);
  h.position = [h.position[0] + axis('d', 'a') * MOVE_M_PER_S * dt,
                h.position[1] + axis('r', 'f') * MOVE_M_PER_S * dt,
                h.position[2] + axis('s', 'w') * MOVE_M_PER_S * dt];
  // Turns about the hand's own axes: pitch x, yaw y, roll z.
  for (const [a, plus, minus] of [[[1, 0, 0], 'i', 'k'], [[0, 1, 0], 'j', 'l'], [[0, 0, 1], 'u', 'o']]) {
    const v = axis(plus, minus);
    if (v) h.orientation = qnorm(qmul(h.orientation, qaxis(a, v * TURN_RAD_PER_S * dt)));
  }
  for (const side of ['left', 'right']) {
    const hand = state.hands[side];
    const target = state.gripperClosed[side] ? 1 : 0;
    hand.trigger += Math.sign(target - hand.trigger) * Math.min(Math.abs(target - hand.trigger), 4 * dt);
  }
  // The head turns about the world up axis (yaw) and its own x axis (pitch).
  const yaw = axis('arrowleft', 'arrowright'), pitch = axis('arrowup', 'arrowdown');
  if (yaw) state.head.orientation = qnorm(qmul(qaxis([0, 1, 0], yaw * HEAD_RAD_PER_S * dt), state.head.orientation));
  if (pitch) state.head.orientation = qnorm(qmul(state.head.orientation, qaxis([1, 0, 0], pitch * HEAD_RAD_PER_S * dt)));
}

// A control message at least every 50 ms even without new frames (engage, redo after a stall).
setInterval(() => { if (state.displayed.left !== null) sendControl(); }, 50);

// --- WebXR ---------------------------------------------------------------------------------
async function offerXR() {
  if (!navigator.xr) return;
  const ok = await navigator.xr.isSessionSupported('immersive-vr').catch(() => false);
  $('xr').hidden = !ok;
}

function quadRenderer(gl) {
  const vs = `#version 300 es
    in vec2 p; out vec2 uv;
    void main() { uv = vec2(p.x * 0.5 + 0.5, 0.5 - p.y * 0.5); gl_Position = vec4(p * vec2(0.8, 0.6), 0.0, 1.0); }`;
  const fs = `#version 300 es
    precision mediump float; in vec2 uv; uniform sampler2D img; out vec4 color;
    void main() { color = texture(img, uv); }`;
  const program = gl.createProgram();
  for (const [type, src] of [[gl.VERTEX_SHADER, vs], [gl.FRAGMENT_SHADER, fs]]) {
    const s = gl.createShader(type);
    gl.shaderSource(s, src);
    gl.compileShader(s);
    gl.attachShader(program, s);
  }
  gl.linkProgram(program);
  const buffer = gl.createBuffer();
  gl.bindBuffer(gl.ARRAY_BUFFER, buffer);
  gl.bufferData(gl.ARRAY_BUFFER, new Float32Array([-1, -1, 1, -1, -1, 1, 1, 1]), gl.STATIC_DRAW);
  const textures = {};
  for (const eye of ['left', 'right']) {
    textures[eye] = gl.createTexture();
    gl.bindTexture(gl.TEXTURE_2D, textures[eye]);
    gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MIN_FILTER, gl.LINEAR);
    gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_WRAP_S, gl.CLAMP_TO_EDGE);
    gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_WRAP_T, gl.CLAMP_TO_EDGE);
  }
  return {
    upload(eye, bitmap) {
      gl.bindTexture(gl.TEXTURE_2D, textures[eye]);
      gl.texImage2D(gl.TEXTURE_2D, 0, gl.RGBA, gl.RGBA, gl.UNSIGNED_BYTE, bitmap);
    },
    draw(eye) {
      gl.useProgram(program);
      gl.bindBuffer(gl.ARRAY_BUFFER, buffer);
      const loc = gl.getAttribLocation(program, 'p');
      gl.enableVertexAttribArray(loc);
      gl.vertexAttribPointer(loc, 2, gl.FLOAT, false, 0, 0);
      gl.bindTexture(gl.TEXTURE_2D, textures[eye]);
      gl.drawArrays(gl.TRIANGLE_STRIP, 0, 4);
    },
  };
}

async function enterXR() {
  const session = await navigator.xr.requestSession('immersive-vr', { optionalFeatures: ['local-floor'] });
  const gl = document.createElement('canvas').getContext('webgl2', { xrCompatible: true });
  await gl.makeXRCompatible();
  session.updateRenderState({ baseLayer: new XRWebGLLayer(session, gl) });
  const space = await session.requestReferenceSpace('local');
  const renderer = quadRenderer(gl);
  state.xr = { session, gl, space, renderer, upload: renderer.upload, pressed: {} };
  // No browser exposes eye tracking through WebXR: the gaze is the head ray (image centre),
  // and the episodes say so (gaze_source "head-ray").
  state.gazeSource = 'head-ray';
  connect();
  session.addEventListener('end', () => { state.xr = null; state.gazeSource = 'mouse'; connect(); });
  session.requestAnimationFrame(function onXRFrame(t, frame) {
    session.requestAnimationFrame(onXRFrame);
    xrFrame(frame);
  });
}

function xrFrame(frame) {
  const { session, gl, space, renderer, pressed } = state.xr;
  const viewer = frame.getViewerPose(space);
  if (!viewer) return;
  const layer = session.renderState.baseLayer;
  gl.bindFramebuffer(gl.FRAMEBUFFER, layer.framebuffer);
  gl.clearColor(0.05, 0.05, 0.05, 1);
  gl.clear(gl.COLOR_BUFFER_BIT);
  for (const view of viewer.views) {
    const vp = layer.getViewport(view);
    gl.viewport(vp.x, vp.y, vp.width, vp.height);
    renderer.draw(view.eye === 'right' && state.stereo ? 'right' : 'left');
  }
  const t = viewer.transform;
  state.head = { position: [t.position.x, t.position.y, t.position.z],
                 orientation: [t.orientation.x, t.orientation.y, t.orientation.z, t.orientation.w] };
  let engaged = false;
  for (const source of session.inputSources) {
    if (!source.gripSpace || !source.gamepad || (source.handedness !== 'left' && source.handedness !== 'right')) continue;
    const pose = frame.getPose(source.gripSpace, space);
    if (!pose) continue;
    const gp = source.gamepad, p = pose.transform.position, o = pose.transform.orientation;
    const value = (i) => (gp.buttons[i] ? gp.buttons[i].value : 0);
    state.hands[source.handedness] = {
      position: [p.x, p.y, p.z], orientation: [o.x, o.y, o.z, o.w],
      trigger: value(0), grip: value(1),
      thumbstick: [gp.axes[2] || 0, -(gp.axes[3] || 0)],
      buttons: gp.buttons.slice(2, 8).map((b) => b.pressed),
    };
    engaged = engaged || value(1) > 0.5;
    if (source.handedness === 'right') {
      for (const [i, action] of [[4, 'save'], [5, 'redo']]) {
        const down = !!(gp.buttons[i] && gp.buttons[i].pressed);
        if (down && !pressed[i]) send({ type: 'command', action });
        pressed[i] = down;
      }
    }
  }
  state.engaged = engaged;
  state.gaze = [state.image.width / 2, state.image.height / 2];
}

$('xr').addEventListener('click', () => enterXR().catch((e) => { $('message').textContent = `WebXR: ${e}`; }));

$('views').className = state.stereo ? '' : 'mono';
connect();
offerXR();
requestAnimationFrame(tick);
