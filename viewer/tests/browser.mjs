// What the browser tests share: their command line (URL FILE SCREENSHOT.png: a WAV, or a BVH), a failure that
// ends the script, and headless Chromium (Debian's /usr/bin/chromium, or $CHROMIUM) driven by
// playwright-core with software WebGL, so the three.js renderer runs without a GPU.
import { chromium } from 'playwright-core';

/** `[url, wav, screenshot]` from the command line of `script`, or the usage and exit 2. */
export function cliArgs(script) {
  const [url, wav, screenshot] = process.argv.slice(2);
  if (!url || !wav || !screenshot) {
    console.error(`usage: node tests/${script} URL WAV SCREENSHOT.png`);
    process.exit(2);
  }
  return [url, wav, screenshot];
}

export const fail = (msg) => {
  throw new Error(msg);
};

/** Headless Chromium with the common flags and `extra` ones. */
export function launch(extra = []) {
  return chromium.launch({
    executablePath: process.env.CHROMIUM || '/usr/bin/chromium',
    headless: true,
    args: [
      '--no-sandbox',
      '--no-first-run',
      '--disable-background-networking',
      '--disable-component-update',
      '--disable-sync',
      '--disable-quic',
      '--autoplay-policy=no-user-gesture-required',
      '--use-angle=swiftshader',
      '--enable-unsafe-swiftshader',
      ...extra,
    ],
  });
}
