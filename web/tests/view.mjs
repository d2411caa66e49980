// Drives `fovea view` in headless Chromium (playwright-core + the system browser) and prints
// what the page drew as one JSON line; crates/fovea/tests/view.rs checks it against the data.
//
//   node web/tests/view.mjs http://127.0.0.1:PORT/ dataset EPISODE FRAME
//   node web/tests/view.mjs http://127.0.0.1:PORT/ evaluation
import { launch } from './browser.mjs';

const [url, kind, episode = '0', frame = '0'] = process.argv.slice(2);
if (!url || !['dataset', 'evaluation'].includes(kind)) {
  console.error('usage: node web/tests/view.mjs URL dataset EPISODE FRAME | URL evaluation');
  process.exit(2);
}
const browser = await launch();
try {
  const page = await browser.newPage({ viewport: { width: 1400, height: 900 } });
  page.on('pageerror', (e) => console.error('page error:', e.message));
  await page.goto(url);
  await page.waitForFunction(() => window.fovea && (window.fovea.ready || window.fovea.errors.length), null,
                             { timeout: 30000 });
  let seen;
  if (kind === 'dataset') {
    seen = await page.evaluate(async ([e, f]) => {
      if (window.fovea.episode !== e) await window.fovea.loadEpisode(e);
      await window.fovea.setFrame(f);
      const pixel = (cam, x, y) => Array.from(document.getElementById(`frame-${cam}`).getContext('2d')
        .getImageData(Math.floor(x), Math.floor(y), 1, 1).data.slice(0, 3));
      const dots = window.fovea.dots;
      const atDots = Object.fromEntries(Object.entries(dots).map(([eye, d]) => [eye, pixel(d.camera, d.px, d.py)]));
      // Every camera's four corner pixels: the frame itself, away from the dots.
      const corners = {};
      for (const c of document.querySelectorAll('canvas[id^=frame-]')) {
        const cam = c.id.slice('frame-'.length);
        corners[cam] = [[1, 1], [c.width - 2, 1], [1, c.height - 2], [c.width - 2, c.height - 2]]
          .map(([x, y]) => ({ x, y, rgb: pixel(cam, x, y) }));
      }
      return { episode: window.fovea.episode, frame: window.fovea.frame, length: window.fovea.length, dots, atDots,
               corners, stages: window.fovea.stages, plots: document.querySelectorAll('canvas.plot').length,
               errors: window.fovea.errors };
    }, [Number(episode), Number(frame)]);
  } else {
    const first = page.locator('#episodes tr.pick').first();
    const withMedia = await first.count();
    if (withMedia) await first.click();
    seen = await page.evaluate(() => ({
      rows: window.fovea.rows,
      aggregates: Array.from(document.querySelectorAll('#aggregates tr')).slice(1)
        .map((r) => Array.from(r.children).map((c) => c.textContent)),
      media_shown: Array.from(document.querySelectorAll('#media img, #media video')).map((m) => m.getAttribute('src')),
      errors: window.fovea.errors,
    }));
    if (seen.media_shown.length) {
      // The image or video the page points at is served.
      const r = await page.request.get(new URL(seen.media_shown[0], url).toString());
      seen.media_status = r.status();
      seen.media_type = r.headers()['content-type'];
    }
  }
  console.log(JSON.stringify(seen));
} finally {
  await browser.close();
}
