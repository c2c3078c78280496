// Browser test of the viewer: headless Chromium loads the page `unigesture serve` hosts, uploads
// a WAV, generates, and checks that the animation advances, the audio element plays, and the
// download link serves the BVH; then saves a screenshot.
//
//   node tests/e2e.mjs URL WAV SCREENSHOT.png
//
// Chromium and its flags: tests/browser.mjs.
import { cliArgs, fail, launch } from './browser.mjs';

const [url, wav, screenshot] = cliArgs('e2e.mjs');
const browser = await launch();
const errors = [];
try {
  const page = await browser.newPage({ viewport: { width: 1100, height: 720 } });
  page.on('console', (m) => console.log(`[page ${m.type()}] ${m.text()}`));
  page.on('pageerror', (e) => errors.push(e.message));

  await page.goto(url);
  await page.waitForFunction(() => window.unigesture && window.unigesture.ready, null, { timeout: 30000 });
  const skeletons = await page.$$eval('#skeleton option', (o) => o.map((x) => x.value));
  if (skeletons.length === 0) fail('no skeletons offered');

  await page.setInputFiles('#wav', wav);
  await page.selectOption('#style', 'Happy');
  await page.selectOption('#steps', '10');
  await page.check('#ik');
  await page.click('#generate');
  await page.waitForFunction(() => window.unigesture.generations >= 1 || window.unigesture.error, null, {
    timeout: 120000,
  });
  const after = await page.evaluate(() => ({ ...window.unigesture }));
  if (after.error) fail(`the page reported: ${after.error}`);
  if (!(after.frames > 0)) fail(`no frames loaded: ${JSON.stringify(after)}`);

  // The animation follows the audio clock: both must advance.
  const first = await page.evaluate(() => ({
    frame: window.unigesture.frame,
    time: document.getElementById('audio').currentTime,
  }));
  await page.waitForTimeout(1200);
  const later = await page.evaluate(() => {
    const a = document.getElementById('audio');
    return {
      frame: window.unigesture.frame, shown: window.unigesture.time, time: a.currentTime, paused: a.paused,
      src: a.currentSrc,
    };
  });
  console.log(`renderer ${after.renderer}; frames ${after.frames}; frame ${first.frame} → ${later.frame}; ` +
    `audio ${first.time.toFixed(2)} → ${later.time.toFixed(2)} s, paused ${later.paused}`);
  if (!later.src) fail('the audio element has no source');
  if (later.paused && later.time < 0.5) fail('the audio element is not playing');
  if (!(later.time > first.time + 0.3)) fail(`audio did not advance: ${first.time} → ${later.time}`);
  if (!(later.frame > first.frame)) fail(`animation did not advance: frame ${first.frame} → ${later.frame}`);
  // In sync: the frame shown is the audio time's frame (within a frame or two of rendering lag).
  // On a loaded machine the software renderer draws a few frames a second; then the frame shown
  // must be the frame of the audio time it was drawn at, which trails the audio clock by at most
  // that lag.
  const expected = Math.floor(later.time * after.fps);
  const drawnAt = Math.floor(later.shown * after.fps + 1e-6);
  const lag = later.time - later.shown;
  if (Math.abs(later.frame - expected) > 3 && !(Math.abs(later.frame - drawnAt) <= 1 && lag >= 0 && lag <= 0.5)) {
    fail(`frame ${later.frame} vs audio frame ${expected} (drawn at ${later.shown.toFixed(2)} s)`);
  }

  const href = await page.getAttribute('#download', 'href');
  const head = await page.evaluate(async (h) => (await (await fetch(h)).text()).slice(0, 9), href);
  if (head !== 'HIERARCHY') fail(`the download link ${href} does not serve a BVH (${head})`);

  await page.screenshot({ path: screenshot });
  if (errors.length) fail(`page errors: ${errors.join('; ')}`);
  console.log(`ok: screenshot ${screenshot}`);
} finally {
  await browser.close();
}
