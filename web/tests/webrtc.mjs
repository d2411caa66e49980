// Drives the WebRTC page in headless Chromium (the headset app's link with Chromium's own
// WebRTC stack and an RTCRtpScriptTransform reading the frame-id trailer): waits for frames of
// both eyes, puts the mouse at a known point of the left image, holds A for about a second and
// a half of recording, lets it go, presses X, and prints what the page saw as one JSON line.
// The Rust test crates/fovea/tests/teleop.rs checks the ids and the recorded gaze.
//
//   node web/tests/webrtc.mjs http://HOST:PORT/webrtc.html?token=T [fx fy]
import { launch } from './browser.mjs';

const [url, fx = '0.25', fy = '0.75'] = process.argv.slice(2);
if (!url) {
  console.error('usage: node web/tests/webrtc.mjs URL [fx fy]');
  process.exit(2);
}
const browser = await launch();
try {
  const page = await browser.newPage({ viewport: { width: 1200, height: 800 } });
  page.on('pageerror', (e) => console.error('page error:', e.message));
  await page.goto(url);
  await page.waitForFunction(() => window.fovea.ids[0].length >= 10 && window.fovea.ids[1].length >= 10
                             && window.fovea.decoded[0] >= 5, null, { timeout: 30000 });
  const box = await page.locator('#left').boundingBox();
  await page.mouse.move(box.x + box.width * Number(fx), box.y + box.height * Number(fy));
  await page.waitForTimeout(200);
  await page.keyboard.press('Space');
  await page.waitForFunction(() => window.fovea.feedback && window.fovea.feedback.recorded_frames >= 35, null,
                             { timeout: 30000 });
  await page.keyboard.press('Space');
  await page.waitForTimeout(300);
  await page.keyboard.press('Enter');
  await page.waitForFunction(() => window.fovea.events.length > 0, null, { timeout: 30000 });
  const seen = await page.evaluate(() => {
    const f = window.fovea;
    const rising = (ids) => ids.every((id, k) => k === 0 || ids[k - 1] < id);
    return {
      eyes: [0, 1].map((k) => ({ frames: f.ids[k].length, increasing: rising(f.ids[k]), decoded: f.decoded[k],
                                 bytes: f.bytes[k], first: f.ids[k].slice(0, 3) })),
      same_ids: f.ids[0].filter((id) => f.ids[1].includes(id)).length,
      original_keys: f.originalKeys, welcome: f.welcome, feedback_count: f.feedbackCount,
      saved: f.events[0], errors: f.errors, sent: f.sent, connection: f.connection,
    };
  });
  console.log(JSON.stringify(seen));
} finally {
  await browser.close();
}
