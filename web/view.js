// fovea view: the browser half of `fovea view PATH` (crate fovea-view). A dataset: episodes,
// frames with each eye's gaze dot, state/action/gaze curves, the replayed reward stages. An
// evaluation folder: success per task variant with Wilson intervals, the episodes with their
// highest stage, and their videos or strips.
//
// Gaze is normalised to [-1, 1], x right, y down, on the pixel-centre convention
// (-1 = the image's left edge): pixel x = (g + 1) / 2 * width. `left_eye` belongs to
// zed_cam_left, `right_eye` to zed_cam_right.
//
// window.fovea exposes what the page drew, for tests (web/tests/view.mjs).
'use strict';

const EYE_OF_CAMERA = { zed_cam_left: 'left_eye', zed_cam_right: 'right_eye' };
const DOT_COLOUR = { left_eye: [0, 255, 0], right_eye: [255, 0, 255] };
// Stage s of a task whose success is stage `max`: grey (0) through blue to green (success).
function stageColour(s, max) {
  if (s === 0) return '#eceff1';
  if (s >= max) return '#2e7d32';
  return `hsl(${200 + 40 * (s - 1) / Math.max(max - 2, 1)}, 80%, ${70 - 35 * (s - 1) / Math.max(max - 2, 1)}%)`;
}

window.fovea = { ready: false, errors: [], dots: {}, frame: 0, episode: null };
window.addEventListener('unhandledrejection', (e) => window.fovea.errors.push(String(e.reason)));

// Playback of the episode on display (one at a time, across episode switches), and which
// episode load is the newest: a slower, older one draws nothing.
let player = null;
let episodeGeneration = 0;
function stopPlaying() {
  if (player) { clearTimeout(player); player = null; }
  const b = document.getElementById('play');
  if (b) b.textContent = 'play';
}
window.addEventListener('error', (e) => window.fovea.errors.push(String(e.message)));

const el = (tag, attrs = {}, ...children) => {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (k === 'class') e.className = v; else if (k.startsWith('on')) e[k] = v; else e.setAttribute(k, v);
  }
  for (const c of children) e.append(c);
  return e;
};

async function getJson(url) {
  const r = await fetch(url);
  if (!r.ok) throw new Error(`${url}: ${r.status} ${await r.text()}`);
  return r.json();
}

/// Pixel of a normalised gaze point in an image of width w, height h.
function gazeToPixel([gx, gy], w, h) {
  return [(gx + 1) / 2 * w, (gy + 1) / 2 * h];
}

function lineColour(i, n) {
  return `hsl(${Math.round(360 * i / Math.max(n, 1))}, 70%, 42%)`;
}

/// A line plot of rows[t][k] over t, every component k, with a cursor at `cursor`.
function plot(canvas, rows, cursor) {
  const dpr = window.devicePixelRatio || 1;
  const w = canvas.clientWidth * dpr, h = canvas.clientHeight * dpr;
  canvas.width = w; canvas.height = h;
  const g = canvas.getContext('2d');
  g.clearRect(0, 0, w, h);
  if (!rows || rows.length === 0) return;
  const n = rows[0].length;
  let lo = Infinity, hi = -Infinity;
  for (const r of rows) for (const v of r) { if (v < lo) lo = v; if (v > hi) hi = v; }
  if (hi - lo < 1e-9) { hi += 1; lo -= 1; }
  const x = (t) => (t / Math.max(rows.length - 1, 1)) * (w - 8) + 4;
  const y = (v) => h - 4 - (v - lo) / (hi - lo) * (h - 8);
  g.lineWidth = dpr;
  for (let k = 0; k < n; k++) {
    g.strokeStyle = lineColour(k, n);
    g.beginPath();
    rows.forEach((r, t) => (t ? g.lineTo(x(t), y(r[k])) : g.moveTo(x(t), y(r[k]))));
    g.stroke();
  }
  g.strokeStyle = '#000';
  g.beginPath(); g.moveTo(x(cursor), 0); g.lineTo(x(cursor), h); g.stroke();
  g.fillStyle = '#555'; g.font = `${10 * dpr}px sans-serif`;
  g.fillText(hi.toFixed(2), 6, 12 * dpr); g.fillText(lo.toFixed(2), 6, h - 6);
}

function legend(names, n) {
  const box = el('div', { class: 'legend' });
  for (let k = 0; k < n; k++) {
    const i = el('i'); i.style.background = lineColour(k, n);
    box.append(el('span', {}, i, names && names[k] ? names[k] : String(k)));
  }
  return box;
}

function timeline(canvas, stages, max, cursor) {
  const dpr = window.devicePixelRatio || 1;
  const w = canvas.clientWidth * dpr, h = canvas.clientHeight * dpr;
  canvas.width = w; canvas.height = h;
  const g = canvas.getContext('2d');
  const step = w / stages.length;
  stages.forEach((s, t) => { g.fillStyle = stageColour(s, max); g.fillRect(t * step, 0, step + 1, h); });
  g.fillStyle = '#000'; g.fillRect((cursor + 0.5) * step - dpr, 0, 2 * dpr, h);
}

// ---------------------------------------------------------------------------------------
// Dataset

async function showDataset(target) {
  document.getElementById('title').textContent =
    `${target.root} — dataset, ${target.episodes.length} episodes at ${target.fps} fps` +
    (target.task ? `, ${target.task}` : '');
  const side = document.getElementById('side');
  const list = el('ul');
  for (const e of target.episodes) {
    const li = el('li', { 'data-episode': e.index }, `episode ${e.index} · ${e.length} frames` +
      (e.seed !== null && e.seed !== undefined ? ` · seed ${e.seed}` : ''));
    li.onclick = () => loadEpisode(target, e.index).catch(showError);
    list.append(li);
  }
  side.replaceChildren(list);
  window.fovea.kind = 'dataset';
  window.fovea.loadEpisode = (i) => loadEpisode(target, i);
  if (target.episodes.length) await loadEpisode(target, target.episodes[0].index);
  else document.getElementById('main').replaceChildren(el('p', {}, 'the dataset has no episodes yet'));
  window.fovea.ready = true;
}

function showError(e) {
  window.fovea.errors.push(String(e));
  document.getElementById('main').replaceChildren(el('p', { class: 'no' }, String(e)));
}

async function loadEpisode(target, index) {
  stopPlaying();
  const gen = ++episodeGeneration;
  window.fovea.ready = false;
  for (const li of document.querySelectorAll('#side li')) li.classList.toggle('on', li.dataset.episode == index);
  const ep = await getJson(`/api/episode/${index}`);
  if (gen !== episodeGeneration) return;
  const main = document.getElementById('main');
  const frames = el('div', { class: 'frames' });
  const canvases = {};
  for (const cam of target.cameras) {
    const c = el('canvas', { id: `frame-${cam}`, width: target.image_size[0], height: target.image_size[1] });
    canvases[cam] = c;
    const eye = EYE_OF_CAMERA[cam];
    frames.append(el('figure', {}, c, el('figcaption', {}, cam + (eye && ep.series[eye] ? ` · ${eye} gaze` : ''))));
  }
  const slider = el('input', { type: 'range', min: 0, max: Math.max(ep.length - 1, 0), value: 0, id: 'frame-slider' });
  const label = el('span', { id: 'frame-label' });
  const play = el('button', { id: 'play' }, 'play');
  const stageCanvas = el('canvas', { class: 'timeline', id: 'stages' });
  const sections = [frames, el('div', { class: 'controls' }, play, slider, label)];
  sections.push(el('h3', {}, 'reward stage (replayed in the simulation from the recorded states)'));
  if (ep.stages) {
    const lg = el('div', { class: 'legend' });
    for (let s = 0; s <= ep.max_stage; s++) {
      const b = el('i'); b.style.background = stageColour(s, ep.max_stage); b.style.height = '10px';
      lg.append(el('span', {}, b, s === ep.max_stage ? `${s} (success)` : String(s)));
    }
    sections.push(stageCanvas, lg);
  } else {
    sections.push(el('p', { class: 'note' }, ep.stage_note || 'no stages'));
  }
  const plots = [];
  for (const key of ['observation.state', 'action', 'left_eye', 'right_eye', 'observation.environment_state']) {
    const rows = ep.series[key];
    if (!rows) continue;
    const c = el('canvas', { class: 'plot', id: `plot-${key}` });
    plots.push([c, rows]);
    sections.push(el('h3', {}, key), c, legend(ep.names[key], rows[0] ? rows[0].length : 0));
  }
  main.replaceChildren(...sections);

  const images = new Map(); // frame → {camera: HTMLImageElement}
  const loadImage = (cam, f) => new Promise((ok, fail) => {
    const img = new Image();
    img.onload = () => ok(img);
    img.onerror = () => fail(new Error(`frame ${f} of ${cam} did not load`));
    img.src = `/api/episode/${index}/frame/${f}/${cam}.png`;
  });
  let shown = -1;
  let asked = 0; // the newest setFrame: an older one that finishes later draws nothing
  async function setFrame(f) {
    f = Math.max(0, Math.min(ep.length - 1, f | 0));
    const mine = ++asked;
    slider.value = f;
    const loaded = await Promise.all(target.cameras.map((cam) => loadImage(cam, f)));
    if (mine !== asked || gen !== episodeGeneration) return;
    label.textContent = `frame ${f} / ${ep.length - 1} · t = ${(f / ep.fps).toFixed(2)} s` +
      (ep.stages ? ` · stage ${ep.stages[f]}` : '');
    const drawn = {};
    for (const [k, cam] of target.cameras.entries()) {
      const img = loaded[k];
      const c = canvases[cam], g = c.getContext('2d');
      g.drawImage(img, 0, 0);
      const eye = EYE_OF_CAMERA[cam];
      if (eye && ep.series[eye]) {
        const [px, py] = gazeToPixel(ep.series[eye][f], c.width, c.height);
        const [r, gr, b] = DOT_COLOUR[eye];
        const radius = Math.max(2, c.width / 80);
        g.fillStyle = `rgb(${r},${gr},${b})`;
        g.beginPath(); g.arc(px, py, radius, 0, 2 * Math.PI); g.fill();
        g.strokeStyle = '#000'; g.lineWidth = 1;
        g.beginPath(); g.arc(px, py, radius + 1, 0, 2 * Math.PI); g.stroke();
        drawn[eye] = { camera: cam, px, py, radius };
      }
    }
    for (const [c, rows] of plots) plot(c, rows, f);
    if (ep.stages) timeline(stageCanvas, ep.stages, ep.max_stage, f);
    shown = f;
    Object.assign(window.fovea, { episode: index, frame: f, dots: drawn, length: ep.length, stages: ep.stages });
  }
  slider.oninput = () => setFrame(Number(slider.value)).catch(showError);
  // Each frame is drawn before the next is asked for, at most at the recording's rate.
  play.onclick = () => {
    if (player) { stopPlaying(); return; }
    play.textContent = 'pause';
    const tick = async () => {
      const t0 = performance.now();
      await setFrame(shown + 1 >= ep.length ? 0 : shown + 1);
      if (!player || gen !== episodeGeneration) return;
      player = setTimeout(tick, Math.max(0, 1000 / ep.fps - (performance.now() - t0)));
    };
    player = setTimeout(tick, 0);
  };
  window.fovea.setFrame = setFrame;
  await setFrame(0);
  window.fovea.ready = true;
}

// ---------------------------------------------------------------------------------------
// Evaluation

function pct(x) { return (100 * x).toFixed(1); }

function showEvaluation(target) {
  const info = target.summary.info || {};
  document.getElementById('title').textContent =
    `${target.root} — evaluation of ${info.agent || '?'} (step ${info.step ?? '?'}, ${info.policy_variant || ''})`;
  const main = document.getElementById('main');
  const agg = el('table', { id: 'aggregates' },
    el('tr', {}, ...['task variant', 'successes', 'success %', 'Wilson 95 %', 'mean highest stage', 'physics resets']
      .map((h) => el('th', {}, h))));
  for (const a of target.summary.aggregates) {
    agg.append(el('tr', {},
      el('td', {}, a.variant), el('td', {}, `${a.successes}/${a.episodes}`), el('td', {}, pct(a.success_rate)),
      el('td', {}, `[${pct(a.ci_low)}, ${pct(a.ci_high)}]`), el('td', {}, a.mean_max_reward.toFixed(2)),
      el('td', {}, String(a.physics_resets ?? 0))));
  }
  // Highest stage per episode: a histogram per task variant.
  const max = target.max_stage ?? target.episodes.reduce((m, e) => Math.max(m, e.max_reward), 0);
  const stages = [...Array(max + 1).keys()];
  const hist = el('table', { id: 'stages' },
    el('tr', {}, el('th', {}, 'highest stage'), ...stages.map((s) => el('th', {}, s === max ? `${s} (success)` : String(s)))));
  const byVariant = new Map();
  for (const e of target.episodes) {
    if (!byVariant.has(e.variant)) byVariant.set(e.variant, stages.map(() => 0));
    byVariant.get(e.variant)[Math.min(Math.max(e.max_reward, 0), max)] += 1;
  }
  for (const [v, counts] of byVariant) hist.append(el('tr', {}, el('td', {}, v), ...counts.map((c) => el('td', {}, String(c)))));

  const media = new Set(target.media);
  // fovea eval names an episode's media VARIANT-SEED.mp4 and VARIANT-SEED-KIND.png.
  const byEpisode = new Map();
  for (const m of target.media) {
    const hit = /^(.*-\d+)(\.mp4|-[a-z]+\.png)$/.exec(m);
    if (!hit) continue;
    if (!byEpisode.has(hit[1])) byEpisode.set(hit[1], []);
    byEpisode.get(hit[1]).push(m);
  }
  const mediaOf = (e) => byEpisode.get(`${e.variant}-${e.seed}`) || [];
  const url = (m) => `/media/${encodeURIComponent(m)}`;
  const mediaBox = el('div', { id: 'media' });
  const episodes = el('table', { id: 'episodes' },
    el('tr', {}, ...['task variant', 'seed', 'success', 'highest stage', 'steps', 'media'].map((h) => el('th', {}, h))));
  const sorted = [...target.episodes].sort((a, b) => (a.variant < b.variant ? -1 : a.variant > b.variant ? 1 : a.seed - b.seed));
  for (const e of sorted) {
    const files = mediaOf(e);
    const row = el('tr', { class: files.length ? 'pick' : '' },
      el('td', {}, e.variant), el('td', {}, String(e.seed)),
      el('td', { class: e.success ? 'ok' : 'no' }, e.success ? 'yes' : 'no'),
      el('td', {}, String(e.max_reward)), el('td', {}, String(e.steps)), el('td', {}, files.join(', ')));
    if (files.length) {
      row.onclick = () => {
        for (const r of episodes.querySelectorAll('tr.on')) r.classList.remove('on');
        row.classList.add('on');
        mediaBox.replaceChildren(el('h3', {}, `${e.variant}, seed ${e.seed}`), ...files.map((f) =>
          f.endsWith('.mp4') ? el('video', { src: url(f), controls: '', autoplay: '', muted: '', loop: '' })
                             : el('img', { src: url(f), alt: f })));
      };
    }
    episodes.append(row);
  }
  const matched = new Set(sorted.flatMap(mediaOf));
  const unmatched = target.media.filter((m) => !matched.has(m));
  const other = unmatched.length
    ? [el('h3', {}, 'other media'), el('p', {}, ...unmatched.map((m) => el('a', { href: url(m), style: 'margin-right: 10px' }, m)))]
    : [];
  main.replaceChildren(el('h3', {}, 'success per task variant'), agg, el('h3', {}, 'episodes per highest stage'), hist,
    mediaBox, el('h3', {}, 'episodes (click one with media)'), episodes, ...other);
  document.getElementById('side').replaceChildren(
    el('p', {}, `${target.episodes.length} episodes`), el('p', {}, `${media.size} media files`));
  Object.assign(window.fovea, { kind: 'evaluation', rows: sorted.length, ready: true });
}

(async () => {
  try {
    const target = await getJson('/api/target');
    if (target.kind === 'dataset') await showDataset(target); else showEvaluation(target);
  } catch (e) {
    window.fovea.errors.push(String(e));
    document.getElementById('main').replaceChildren(el('p', { class: 'no' }, String(e)));
  }
})();
