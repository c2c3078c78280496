// Browser test of the viewer's up-axis detection: opens a BVH written z up (as Blender's exporter
// writes it) through the page's file input and checks that the figure stands along y: the viewer
// reports the file as z up and the figure's first-frame extent is tallest along y.
//
//   node tests/upaxis.mjs URL BVH SCREENSHOT.png
import { cliArgs, fail, launch } from './browser.mjs';

const [url, bvh, screenshot] = cliArgs('upaxis.mjs');
const browser = await launch();
try {
  const page = await browser.newPage({ viewport: { width: 900, height: 700 } });
  const errors = [];
  page.on('pageerror', (e) => errors.push(e.message));
  await page.goto(url);
  await page.waitForFunction(() => window.unigesture && window.unigesture.ready, null, { timeout: 30000 });
  await page.setInputFiles('#bvh-file', bvh);
  await page.waitForFunction(() => window.unigesture.loaded, null, { timeout: 30000 });
  const { up, extent } = await page.evaluate(() => ({ ...window.unigesture }));
  const [x, y, z] = extent;
  console.log(`up ${up}; first-frame extent x ${x.toFixed(1)}, y ${y.toFixed(1)}, z ${z.toFixed(1)}`);
  if (up !== 'z') fail(`the viewer took the file as ${up} up`);
  if (!(y > z && y > 0.5 * x)) fail(`the figure does not stand along y: extent ${extent}`);
  await page.screenshot({ path: screenshot });
  if (errors.length) fail(`page errors: ${errors.join('; ')}`);
  console.log(`ok: screenshot ${screenshot}`);
} finally {
  await browser.close();
}
