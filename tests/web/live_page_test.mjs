// The live page in a real browser (Debian's Chromium, driven by
// playwright-core): the server streams a studio scene, the page must draw
// both people's skeletons from its WebSocket.
//
//   node tests/web/live_page_test.mjs --build build
// (ctest runs it; it starts its own server, studio dataset and client.)
import { spawn, execFileSync } from 'node:child_process';
import { mkdtempSync, rmSync } from 'node:fs';
import { tmpdir } from 'node:os';
import path from 'node:path';
import { createRequire } from 'node:module';

const args = process.argv.slice(2);
const build = path.resolve(args[args.indexOf('--build') + 1] || 'build');
const source = path.resolve(path.dirname(new URL(import.meta.url).pathname), '..', '..');
const require = createRequire(path.join(source, 'web', 'package.json'));
const { chromium } = require('playwright-core');

function fail(msg) { console.error(`FAIL: ${msg}`); process.exitCode = 1; }

const tmp = mkdtempSync(path.join(tmpdir(), 'voxcap_web_'));
const dataset = path.join(tmp, 'dataset');
execFileSync(path.join(build, 'sim', 'voxcap-studio'),
  ['render', '--scene', path.join(source, 'scenes', 'two_people.yaml'), '--out', dataset, '--frames', '90', '--no-truth'],
  { stdio: 'ignore' });

const server = spawn(path.join(build, 'server', 'voxcap-server'),
  ['--grpc', '127.0.0.1:0', '--http', '127.0.0.1:0', '--db', path.join(tmp, 'voxcap.db'),
   '--web-root', path.join(source, 'web'), '--token', 'page-token']);
const ports = await new Promise((resolve, reject) => {
  let out = '';
  const timer = setTimeout(() => reject(new Error(`server did not start: ${out}`)), 60000);
  server.stdout.on('data', (d) => {
    out += d;
    const g = /gRPC on [\d.]+:(\d+)/.exec(out), h = /HTTP on [\d.]+:(\d+)/.exec(out);
    if (g && h && out.includes('database')) { clearTimeout(timer); resolve({ grpc: g[1], http: h[1] }); }
  });
  server.on('exit', (c) => reject(new Error(`server exited ${c}: ${out}`)));
});

let browser;
try {
  browser = await chromium.launch({
    executablePath: '/usr/bin/chromium',
    args: ['--headless', '--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run',
           '--disable-background-networking', '--disable-component-update', '--disable-sync',
           '--use-angle=swiftshader', '--enable-unsafe-swiftshader'],
  });
  const page = await browser.newPage({ viewport: { width: 1000, height: 700 } });
  const errors = [];
  page.on('pageerror', (e) => errors.push(String(e)));
  page.on('console', (m) => { if (m.type() === 'error') errors.push(m.text()); });
  page.on('response', (r) => { if (r.status() >= 400) errors.push(`${r.status()} ${r.url()}`); });
  // Without the token the page itself is refused (in a page of its own, so
  // the refusal's console message stays out of `errors`).
  const probe = await browser.newPage();
  const refused = await probe.goto(`http://127.0.0.1:${ports.http}/live.html`);
  if (refused.status() !== 401) fail(`live.html without the token: HTTP ${refused.status()}, expected 401`);
  await probe.close();
  // With ?token= the page loads; its scripts and WebSocket carry the cookie.
  const res = await page.goto(`http://127.0.0.1:${ports.http}/live.html?token=page-token`);
  if (res.status() !== 200) fail(`live.html: HTTP ${res.status()}`);
  // The page waits for a session; the client creates one and streams.
  const client = spawn(path.join(build, 'client', 'voxcap'),
    ['--server', `127.0.0.1:${ports.grpc}`, '--token', 'page-token', 'upload', dataset, '--pace', 'capture', '--quiet']);
  const clientDone = new Promise((r) => client.on('exit', r));
  await page.waitForFunction(() => Number(document.body.dataset.frames || 0) >= 30 &&
                                   document.body.dataset.people === '2', null, { timeout: 60000 });
  const hud = await page.textContent('#hud');
  if (!/person 1/.test(hud) || !/person 2/.test(hud)) fail(`HUD does not list both people: ${hud}`);
  if (!/fps/.test(hud)) fail(`HUD shows no frame rate: ${hud}`);
  // The canvas really shows something: count non-background pixels.
  const drawn = await page.evaluate(() => {
    const c = document.querySelector('canvas');
    const g = document.createElement('canvas');
    g.width = c.width; g.height = c.height;
    const ctx = g.getContext('2d');
    ctx.drawImage(c, 0, 0);
    const d = ctx.getImageData(0, 0, g.width, g.height).data;
    let coloured = 0;
    for (let i = 0; i < d.length; i += 4) if (d[i] > 150 && d[i] - d[i + 2] > 60) ++coloured;  // red-ish: person 1
    return coloured;
  });
  if (drawn < 50) fail(`person 1's skeleton is not on the canvas (${drawn} red pixels)`);
  await page.screenshot({ path: path.join(tmp, 'live.png') });
  if (process.env.VOXCAP_WEB_SCREENSHOT) await page.screenshot({ path: process.env.VOXCAP_WEB_SCREENSHOT });
  const code = await clientDone;
  if (code !== 0) fail(`the client exited ${code}`);
  if (errors.length) fail(`page errors: ${errors.join('; ')}`);
  console.log(`live page: ${await page.evaluate(() => document.body.dataset.frames)} results drawn, ${drawn} skeleton pixels of person 1`);
} catch (e) {
  fail(e.stack || String(e));
} finally {
  if (browser) await browser.close();
  server.kill('SIGTERM');
  await new Promise((r) => server.on('exit', r));
  rmSync(tmp, { recursive: true, force: true });
}
if (!process.exitCode) console.log('PASS');
