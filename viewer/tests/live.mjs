// Browser test of the viewer's Live mode: headless Chromium with a fake microphone that plays a
// WAV file, Live on; the figure's pose must change while the speech plays, and the page must
// show a latency figure. Then saves a screenshot.
//
//   node tests/live.mjs URL WAV SCREENSHOT.png
//
// Chromium and its flags: tests/browser.mjs.
import { cliArgs, fail, launch } from './browser.mjs';

const [url, wav, screenshot] = cliArgs('live.mjs');
// The microphone: this WAV file, with the permission granted.
const browser = await launch([
  '--use-fake-ui-for-media-stream',
  '--use-fake-device-for-media-stream',
  `--use-file-for-fake-audio-capture=${wav}`,
]);
const errors = [];
try {
  const context = await browser.newContext({ viewport: { width: 1100, height: 720 } });
  await context.grantPermissions(['microphone'], { origin: new URL(url).origin });
  const page = await context.newPage();
  page.on('console', (m) => console.log(`[page ${m.type()}] ${m.text()}`));
  page.on('pageerror', (e) => errors.push(e.message));
  await page.goto(url);
  await page.waitForFunction(() => window.unigesture && window.unigesture.ready, null, { timeout: 30000 });
  await page.click('#live');
  await page.waitForFunction(() => window.unigesture.live.frames > 0 || window.unigesture.error, null, { timeout: 30000 });
  const first = await page.evaluate(() => JSON.parse(JSON.stringify(window.unigesture.live)));
  if (!first.pose) fail(`no pose: ${JSON.stringify(await page.evaluate(() => window.unigesture.error))}`);
  await page.waitForTimeout(2500);
  const later = await page.evaluate(() => JSON.parse(JSON.stringify(window.unigesture.live)));
  const latency = await page.textContent('#latency');
  // How far the joints moved between the two poses (cm, summed).
  let moved = 0;
  first.pose.forEach((p, j) => {
    const q = later.pose[j];
    moved += Math.hypot(p[0] - q[0], p[1] - q[1], p[2] - q[2]);
  });
  console.log(`live: frame ${first.frame} → ${later.frame} (${later.frames} frames received), joints moved ${moved.toFixed(1)} cm in all, latency shown '${latency}'`);
  if (!(later.frame > first.frame + 30)) fail(`frames did not keep coming: ${first.frame} → ${later.frame}`);
  if (!(moved > 1)) fail(`the pose did not change (${moved} cm)`);
  if (!/^\d+ ms$/.test(latency.trim())) fail(`no latency figure shown: '${latency}'`);
  await page.screenshot({ path: screenshot });
  await page.click('#live');
  await page.waitForFunction(() => !window.unigesture.live.on, null, { timeout: 10000 });
  if (errors.length) fail(`page errors: ${errors.join('; ')}`);
} finally {
  await browser.close();
}
