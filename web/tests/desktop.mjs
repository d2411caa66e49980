// Drives the desktop teleop page in headless Chromium (playwright-core + the system browser):
// waits for frames, puts the mouse at a known point of the left image, engages, records about
// a second, saves, and prints what the page saw as one JSON line. The Rust test
// crates/fovea/tests/teleop.rs checks the recorded gaze against that point.
//
//   node web/tests/desktop.mjs http://127.0.0.1:PORT/ [fx fy]
import { launch } from './browser.mjs';

const [url, fx = '0.25', fy = '0.75'] = process.argv.slice(2);
if (!url) {
  console.error('usage: node web/tests/desktop.mjs URL [fx fy]');
  process.exit(2);
}
const browser = await launch();
try {
  const page = await browser.newPage({ viewport: { width: 1400, height: 900 } });
  page.on('pageerror', (e) => console.error('page error:', e.message));
  await page.goto(url);
  await page.waitForFunction(() => window.fovea && window.fovea.frames >= 10, null, { timeout: 30000 });
  const box = await page.locator('#left').boundingBox();
  await page.mouse.move(box.x + box.width * Number(fx), box.y + box.height * Number(fy));
  await page.keyboard.press('Space');
  await page.waitForFunction(() => window.fovea.feedback && window.fovea.feedback.recorded_frames >= 25, null,
                             { timeout: 30000 });
  // Nudge the right hand forward: the server's IK follows.
  await page.keyboard.down('w');
  await page.waitForTimeout(300);
  await page.keyboard.up('w');
  await page.waitForTimeout(500); // let the arm catch up before saving
  await page.keyboard.press('Enter');
  await page.waitForFunction(() => window.fovea.events.length > 0, null, { timeout: 30000 });
  const seen = await page.evaluate(() => ({
    saved: window.fovea.events[0],
    image: window.fovea.image,
    frames: window.fovea.frames,
    fps: window.fovea.fps,
    errors: window.fovea.errors,
    latency: window.fovea.feedback.latency,
    xr_offered: !document.getElementById('xr').hidden,
  }));
  seen.mouse_px = [Number(fx) * seen.image.width, Number(fy) * seen.image.height];
  console.log(JSON.stringify(seen));
} finally {
  await browser.close();
}
