#!/usr/bin/env node
// The browser viewer (clients/web), end to end: a real `femrad serve`, headless Chromium
// with software WebGL (SwiftShader), a cornell job submitted through the form, and the
// picture checked pixel by pixel; then invalid values, whose server messages must appear
// next to their fields.
//
//   node tests/e2e/viewer.test.mjs [FEMRAD_BINARY] [ARTIFACTS_DIR]
//
// The binary defaults to $FEMRAD_BINARY, then build/server/femrad; screenshots go to
// ARTIFACTS_DIR, $FEMRAD_ARTIFACTS or the working directory. With
// FEMRAD_VIEWER_SCREENSHOT=path the page with the solved job is also saved there (the
// README's picture, docs/images/viewer.png).
//
// Exit 0 when every check passes, 1 when one fails, 77 (skipped) without
// /usr/bin/chromium or clients/web/node_modules (npm ci in clients/web).
import { spawn } from 'node:child_process';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { fileURLToPath, pathToFileURL } from 'node:url';
import zlib from 'node:zlib';

const SKIP = 77;
const here = path.dirname(fileURLToPath(import.meta.url));
const root = path.resolve(here, '..', '..');
const webDir = path.join(root, 'clients', 'web');
const chromiumPath = process.env.CHROMIUM || '/usr/bin/chromium';
const binary = path.resolve(process.argv[2] || process.env.FEMRAD_BINARY || path.join(root, 'build', 'server', 'femrad'));
const artifacts = path.resolve(process.argv[3] || process.env.FEMRAD_ARTIFACTS || process.cwd());
const docScreenshot = process.env.FEMRAD_VIEWER_SCREENSHOT ? path.resolve(process.env.FEMRAD_VIEWER_SCREENSHOT) : null;
const started = Date.now();

function skip(why) {
  console.log(`SKIP: ${why}`);
  process.exit(SKIP);
}

if (!fs.existsSync(chromiumPath)) skip(`${chromiumPath} is missing (Debian package chromium)`);
const playwrightEntry = path.join(webDir, 'node_modules', 'playwright-core', 'index.mjs');
if (!fs.existsSync(playwrightEntry)) skip(`${path.relative(root, playwrightEntry)} is missing (run npm ci in clients/web)`);
if (!fs.existsSync(path.join(webDir, 'node_modules', 'three', 'build', 'three.module.js'))) {
  skip('clients/web/node_modules/three is missing (run npm ci in clients/web)');
}
if (!fs.existsSync(binary)) {
  console.log(`FAIL: no femrad binary at ${binary}`);
  process.exit(1);
}
const { chromium } = await import(pathToFileURL(playwrightEntry).href);
const basis = await import(pathToFileURL(path.join(webDir, 'public', 'basis.js')).href);

// ---------------------------------------------------------------------------------------
// Reporting

let passed = 0;
let failed = 0;
function check(name, ok, detail = '') {
  if (ok) passed++;
  else failed++;
  console.log(`${ok ? 'ok' : 'not ok'} - ${name}${detail ? ` (${detail})` : ''}`);
  return ok;
}

// ---------------------------------------------------------------------------------------
// PNG decoding (8-bit RGB or RGBA, not interlaced: what Chromium's screenshots are)

function decodePng(buffer) {
  const signature = Buffer.from([0x89, 0x50, 0x4e, 0x47, 0x0d, 0x0a, 0x1a, 0x0a]);
  if (!buffer.subarray(0, 8).equals(signature)) throw new Error('not a PNG');
  let offset = 8;
  let width = 0, height = 0, colourType = 0, bitDepth = 0, interlace = 0;
  const idat = [];
  while (offset < buffer.length) {
    const length = buffer.readUInt32BE(offset);
    const type = buffer.toString('latin1', offset + 4, offset + 8);
    const data = buffer.subarray(offset + 8, offset + 8 + length);
    if (type === 'IHDR') {
      width = data.readUInt32BE(0);
      height = data.readUInt32BE(4);
      bitDepth = data[8];
      colourType = data[9];
      interlace = data[12];
    } else if (type === 'IDAT') idat.push(data);
    else if (type === 'IEND') break;
    offset += 12 + length;
  }
  if (bitDepth !== 8 || (colourType !== 2 && colourType !== 6) || interlace !== 0) {
    throw new Error(`unsupported PNG: depth ${bitDepth}, colour type ${colourType}, interlace ${interlace}`);
  }
  const channels = colourType === 6 ? 4 : 3;
  const raw = zlib.inflateSync(Buffer.concat(idat));
  const stride = width * channels;
  const out = Buffer.alloc(height * stride);
  for (let y = 0; y < height; y++) {
    const filter = raw[y * (stride + 1)];
    const src = raw.subarray(y * (stride + 1) + 1, (y + 1) * (stride + 1));
    const row = out.subarray(y * stride, (y + 1) * stride);
    const prev = y > 0 ? out.subarray((y - 1) * stride, y * stride) : null;
    for (let i = 0; i < stride; i++) {
      const a = i >= channels ? row[i - channels] : 0;
      const b = prev ? prev[i] : 0;
      const c = prev && i >= channels ? prev[i - channels] : 0;
      let value;
      switch (filter) {
        case 0: value = src[i]; break;
        case 1: value = src[i] + a; break;
        case 2: value = src[i] + b; break;
        case 3: value = src[i] + ((a + b) >> 1); break;
        case 4: {
          const p = a + b - c;
          const pa = Math.abs(p - a), pb = Math.abs(p - b), pc = Math.abs(p - c);
          value = src[i] + (pa <= pb && pa <= pc ? a : pb <= pc ? b : c);
          break;
        }
        default: throw new Error(`bad PNG filter ${filter}`);
      }
      row[i] = value & 0xff;
    }
  }
  return { width, height, channels, data: out };
}

const num3 = (x) => Number(x.toPrecision(3)).toString();

function pixel(img, x, y) {
  const o = (y * img.width + x) * img.channels;
  return [img.data[o], img.data[o + 1], img.data[o + 2]];
}

// Counts red-dominated and green-dominated pixels in a column band [x0, x1) of the
// middle rows.
function wallColours(img, x0, x1) {
  let red = 0, green = 0, total = 0;
  for (let y = Math.floor(img.height * 0.25); y < Math.floor(img.height * 0.75); y++) {
    for (let x = Math.floor(x0); x < Math.floor(x1); x++) {
      const [r, g, b] = pixel(img, x, y);
      total++;
      if (r > 80 && r > 1.6 * g && r > 1.6 * b) red++;
      if (g > 60 && g > 1.25 * r && g > 1.5 * b) green++;
    }
  }
  return { red: red / total, green: green / total };
}

function meanLevel(img) {
  let sum = 0;
  for (let i = 0; i < img.data.length; i++) if (img.channels === 3 || i % 4 !== 3) sum += img.data[i];
  return sum / (img.width * img.height * 3);
}

function differingPixels(a, b) {
  let n = 0;
  for (let y = 0; y < Math.min(a.height, b.height); y++) {
    for (let x = 0; x < Math.min(a.width, b.width); x++) {
      const p = pixel(a, x, y), q = pixel(b, x, y);
      if (Math.abs(p[0] - q[0]) + Math.abs(p[1] - q[1]) + Math.abs(p[2] - q[2]) > 24) n++;
    }
  }
  return n / (a.width * a.height);
}

// ---------------------------------------------------------------------------------------
// Geometry from the data: which side of the picture a surface is on

const sub = (a, b) => [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
const dot = (a, b) => a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
const cross = (a, b) => [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];

// −1 when the surface's centroid is left of the view axis, +1 right, seen from `camera`.
function sideOf(camera, surface) {
  const n = surface.vertices.length;
  const c = surface.vertices.reduce((s, v) => [s[0] + v[0] / n, s[1] + v[1] / n, s[2] + v[2] / n], [0, 0, 0]);
  const forward = sub(camera.look_at, camera.position);
  const right = cross(forward, camera.up || [0, 1, 0]);
  return Math.sign(dot(sub(c, camera.position), right));
}

function reddish(s) {
  const [r, g, b] = s.reflectance || [0, 0, 0];
  return r > 0.3 && r > 3 * g && r > 3 * b;
}
function greenish(s) {
  const [r, g, b] = s.reflectance || [0, 0, 0];
  return g > 0.3 && g > 2 * r && g > 3 * b;
}

// ---------------------------------------------------------------------------------------
// The server

function launchServer(store, web) {
  return new Promise((resolve, reject) => {
    const args = ['serve', '--port', '0', '--data', store, '--workers', '1'];
    if (web) args.push('--web', web === true ? webDir : web);
    const child = spawn(binary, args, {
      stdio: ['ignore', 'pipe', 'pipe'],
    });
    let out = '';
    let err = '';
    const timer = setTimeout(() => reject(new Error(`femrad serve did not start in 20 s: ${err}`)), 20000);
    child.stdout.on('data', (chunk) => {
      out += chunk;
      const m = /listening on (http:\/\/[^\s]+)/.exec(out);
      if (m) {
        clearTimeout(timer);
        resolve({ child, url: m[1], stderr: () => err });
      }
    });
    child.stderr.on('data', (chunk) => {
      err += chunk;
    });
    child.on('exit', (code) => {
      clearTimeout(timer);
      const e = new Error(`femrad serve exited with ${code}: ${err}`);
      e.unknownWeb = code === 2 && err.includes("unknown option '--web'");
      reject(e);
    });
  });
}

// Serves this tree's clients/web with --web; a binary whose option parser does not
// take --web yet serves the directory it was built with (FEMRAD_WEB_DIR), which the
// page check below then confirms.
async function startServer(store) {
  try {
    return await launchServer(store, true);
  } catch (e) {
    if (!e.unknownWeb) throw e;
    console.log("# note: this femrad does not accept --web; using its built-in viewer directory");
    return launchServer(store, false);
  }
}

async function stopServer(server) {
  if (!server || server.child.exitCode !== null) return;
  await new Promise((resolve) => {
    const timer = setTimeout(() => {
      server.child.kill('SIGKILL');
      resolve();
    }, 8000);
    server.child.once('exit', () => {
      clearTimeout(timer);
      resolve();
    });
    server.child.kill('SIGTERM');
  });
}

// ---------------------------------------------------------------------------------------

const CHROMIUM_ARGS = [
  '--no-sandbox',
  // WebGL without a GPU: ANGLE on SwiftShader, which Chromium only allows when told.
  '--use-angle=swiftshader',
  '--enable-unsafe-swiftshader',
  '--ignore-gpu-blocklist',
];

function basisChecks() {
  for (let p = 0; p <= 3; p++) {
    const n = basis.nodesPerElement(p);
    let delta = 0;
    for (let k = 0; k < n; k++) {
      const [a, b, c] = basis.nodeBarycentric(p, k);
      const N = basis.shapeFunctions(p, a, b, c);
      for (let i = 0; i < n; i++) delta = Math.max(delta, Math.abs(N[i] - (i === k ? 1 : 0)));
    }
    const N = basis.shapeFunctions(p, 0.15, 0.35, 0.5);
    const unity = Math.abs(N.reduce((s, x) => s + x, 0) - 1);
    check(`basis p=${p}: N_i(x_j) = δ_ij and Σ N_i = 1`, delta < 1e-12 && unity < 1e-12, `max |N_i(x_j) − δ_ij| = ${delta}`);
  }
  // Quadratic along an edge: exact for f(L) = L2², which linear shading between nodes
  // would not reproduce.
  const values = basis.LATTICE[2].map(([, j]) => (j / 2) ** 2);
  const N = basis.shapeFunctions(2, 0.75, 0.25, 0);
  const f = N.reduce((s, w, i) => s + w * values[i], 0);
  check('basis p=2 reproduces a quadratic between its nodes', Math.abs(f - 0.0625) < 1e-12, `got ${f}`);

  // The adaptive indicator's colour scale: η/√A per element, so that four times the
  // area with twice the η is the same density; log-scaled into [0, 1] from the 5th
  // percentile to the largest; nothing without an indicator for every element.
  const tri = (s) => [[0, 0, 0], [s, 0, 0], [0, s, 0]];
  const doc = (eta, sizes) => ({ elements: { vertices: sizes.map(tri) }, adaptive: { indicator: eta } });
  const same = basis.indicatorScale(doc([1, 2, 100], [1, 2, 1]));
  check('indicator scale: density η/√A', same && Math.abs(same.value[0] - same.value[1]) < 1e-12 && same.value[2] === 1,
    JSON.stringify(same));
  const ramp = basis.indicatorScale(doc([1e-6, 1e-5, 1e-4, 1e-3, 0], [1, 1, 1, 1, 1]));
  check('indicator scale: monotone, log, zero for no residual',
    ramp && ramp.value[0] <= ramp.value[1] && ramp.value[1] < ramp.value[2] && ramp.value[3] === 1 && ramp.value[4] === 0 &&
      Math.abs(ramp.hi - (-3 - Math.log10(Math.sqrt(0.5)))) < 1e-12, JSON.stringify(ramp));
  check('indicator scale: none without an indicator per element',
    basis.indicatorScale(doc([1, 2], [1, 1, 1])) === null && basis.indicatorScale({ elements: { vertices: [tri(1)] } }) === null);
  const Y = (c) => 0.2126 * c[0] + 0.7152 * c[1] + 0.0722 * c[2];
  let monotone = true;
  for (let i = 1; i <= 20; i++) monotone = monotone && Y(basis.falseColour(i / 20)) > Y(basis.falseColour((i - 1) / 20));
  check('false colours rise in luminance', monotone);
}

let running = null; // the server, for the watchdog

async function main() {
  fs.mkdirSync(artifacts, { recursive: true });
  basisChecks();

  const store = fs.mkdtempSync(path.join(os.tmpdir(), 'femrad-viewer-'));
  let server = null;
  let browser = null;
  try {
    server = await startServer(store);
    running = server;
    console.log(`# server ${server.url}, store ${store}`);
    browser = await chromium.launch({ executablePath: chromiumPath, headless: true, args: CHROMIUM_ARGS });
    const page = await browser.newPage({ viewport: { width: 1360, height: 1000 }, deviceScaleFactor: 1 });
    const pageErrors = [];
    page.on('pageerror', (e) => pageErrors.push(e.message));
    page.on('console', (m) => {
      // Refused requests (the 422s below, the sweep plot's 404) are expected; they are
      // logged as "Failed to load resource".
      if (m.type() === 'error' && !m.text().startsWith('Failed to load resource')) pageErrors.push(m.text());
    });
    page.setDefaultTimeout(30000);

    const index = await fetch(server.url + '/');
    const indexText = await index.text();
    if (
      !check(
        'GET / serves the viewer',
        index.ok && (index.headers.get('content-type') || '').startsWith('text/html') && indexText.includes('femrad viewer'),
        `${index.status} ${index.headers.get('content-type')}`,
      )
    ) return;
    const three = await fetch(server.url + '/vendor/three/build/three.module.js', { method: 'HEAD' });
    check('three.js is served at /vendor/three as JavaScript', three.ok && /javascript/.test(three.headers.get('content-type') || ''), `${three.status} ${three.headers.get('content-type')}`);

    await page.goto(server.url + '/');
    const renderer = await page.evaluate(() => {
      const gl = document.createElement('canvas').getContext('webgl2');
      if (!gl) return null;
      const info = gl.getExtension('WEBGL_debug_renderer_info');
      return gl.getParameter(info ? info.UNMASKED_RENDERER_WEBGL : gl.RENDERER);
    });
    if (!check('WebGL 2 works headless', Boolean(renderer), renderer || 'no context')) return;
    await page.waitForSelector('#f-scene option[value="fig1"]', { state: 'attached' });
    check('the scene list comes from GET /v1/scenes', true);

    // --- A small cornell job through the form -------------------------------------
    await page.selectOption('#f-scene', 'cornell');
    await page.selectOption('#f-degree', '2');
    await page.selectOption('#f-method', 'collocation');
    await page.fill('#f-resolution', '32');
    await page.fill('#f-target-elements', '300');
    const posted = page.waitForResponse((r) => r.url().endsWith('/v1/jobs') && r.request().method() === 'POST');
    await page.click('#submit');
    const response = await posted;
    check('POST /v1/jobs from the form is accepted', response.status() === 202, `status ${response.status()}`);
    const { id } = await response.json();
    await page.waitForSelector(`#viewer[data-state="ready"][data-job-id="${id}"]`, { timeout: 45000 });
    check('the job succeeds and opens in the viewer', true, id);
    const rowStatus = await page.getAttribute(`#jobs-body tr[data-job-id="${id}"]`, 'data-status');
    check('the job list shows it succeeded', rowStatus === 'succeeded', `row status ${rowStatus}`);

    // The viewer's node order against the service's data: local node k of every element
    // sits at the barycentric point basis.js gives it.
    const result = await (await fetch(`${server.url}/v1/jobs/${id}/result`)).json();
    const p = result.elements.degree;
    let worst = 0;
    result.elements.nodes.forEach((local, e) => {
      const [v0, v1, v2] = result.elements.vertices[e];
      local.forEach((node, k) => {
        const [L1, L2, L3] = basis.nodeBarycentric(p, k);
        const x = result.nodes.position[node];
        for (let c = 0; c < 3; c++) worst = Math.max(worst, Math.abs(L1 * v0[c] + L2 * v1[c] + L3 * v2[c] - x[c]));
      });
    });
    check(
      `the result's element nodes follow basis.js's local order (p = ${p})`,
      worst < 1e-6 * result.elements.max_edge,
      `largest offset ${worst.toExponential(2)} for h = ${num3(result.elements.max_edge)}`,
    );

    // The data: where the red and the green walls are as seen from the scene's camera.
    const job = await (await fetch(`${server.url}/v1/jobs/${id}/job`)).json();
    const camera = job.scene.camera;
    const reds = job.scene.surfaces.filter(reddish);
    const greens = job.scene.surfaces.filter(greenish);
    const redSides = new Set(reds.map((s) => sideOf(camera, s)));
    const greenSides = new Set(greens.map((s) => sideOf(camera, s)));
    check(
      'from the cornell camera the red wall is on the left and the green on the right (data)',
      reds.length > 0 && greens.length > 0 && redSides.size === 1 && redSides.has(-1) && greenSides.size === 1 && greenSides.has(1),
      `red: ${reds.map((s) => s.name).join(', ')}; green: ${greens.map((s) => s.name).join(', ')}`,
    );

    const canvas = page.locator('#view-canvas');
    const shot = await canvas.screenshot({ path: path.join(artifacts, 'viewer-canvas.png') });
    const img = decodePng(shot);
    const left = wallColours(img, 0, img.width / 2);
    const right = wallColours(img, img.width / 2, img.width);
    const pct = (x) => `${(100 * x).toFixed(1)} %`;
    check(
      'the picture has the red wall on the left',
      left.red > 0.03 && left.red > 5 * right.red,
      `red pixels: left ${pct(left.red)}, right ${pct(right.red)}`,
    );
    check(
      'the picture has the green wall on the right',
      right.green > 0.03 && right.green > 5 * left.green,
      `green pixels: right ${pct(right.green)}, left ${pct(left.green)}`,
    );

    // The floor height field and the result panel.
    const floorVisible = await page.isVisible('#floor-panel');
    let floorLevel = 0;
    if (floorVisible) {
      const floorShot = decodePng(await page.locator('#floor-canvas').screenshot({ path: path.join(artifacts, 'viewer-floor.png') }));
      floorLevel = meanLevel(floorShot);
    }
    check('the floor height field is drawn', floorVisible && floorLevel > 30, `mean level ${floorLevel.toFixed(1)}`);
    const total = await page.textContent('#metrics [data-metric="total_s"] td');
    check('the result panel shows the timings', Boolean(total) && total !== '—', `total ${total}`);

    // The sweep's plot: shown exactly when the service has it.
    const sweep = await fetch(`${server.url}/sweep/error_vs_time_fig1.png`, { method: 'HEAD' });
    const sweepShown = await page.isVisible('#sweep-panel');
    check(
      'the sweep panel is shown only when /sweep/error_vs_time_fig1.png loads',
      sweepShown === (sweep.status === 200),
      `HTTP ${sweep.status}, panel ${sweepShown ? 'shown' : 'hidden'}`,
    );

    // Exposure and mesh edges change the picture.
    const frame = async () => Number(await canvas.getAttribute('data-frames'));
    const waitFrame = async (after) => page.waitForFunction((n) => Number(document.getElementById('view-canvas').dataset.frames) > n, after);
    let n = await frame();
    await page.evaluate(() => {
      const s = document.getElementById('exposure');
      s.value = String(Number(s.value) - 3);
      s.dispatchEvent(new Event('input', { bubbles: true }));
    });
    await waitFrame(n);
    const darker = decodePng(await canvas.screenshot());
    check('three stops less exposure darkens the picture', meanLevel(darker) < 0.7 * meanLevel(img), `mean ${meanLevel(img).toFixed(1)} → ${meanLevel(darker).toFixed(1)}`);
    n = await frame();
    await page.click('#exposure-auto');
    await waitFrame(n);
    n = await frame();
    await page.check('#wireframe');
    await waitFrame(n);
    const wire = decodePng(await canvas.screenshot({ path: path.join(artifacts, 'viewer-wireframe.png') }));
    const changed = differingPixels(img, wire);
    check('the mesh edges toggle draws the element edges', changed > 0.01, `${pct(changed)} of the pixels changed`);
    n = await frame();
    await page.uncheck('#wireframe');
    await waitFrame(n);
    await page.screenshot({ path: path.join(artifacts, 'viewer-page.png'), fullPage: true });
    if (docScreenshot) {
      fs.mkdirSync(path.dirname(docScreenshot), { recursive: true });
      await page.screenshot({ path: docScreenshot, fullPage: true });
      console.log(`# saved ${docScreenshot}`);
    }

    // --- Invalid values: the server's message next to the field ---------------------
    const refused = async (expectPointer) => {
      const r = page.waitForResponse((x) => x.url().endsWith('/v1/jobs') && x.request().method() === 'POST');
      await page.click('#submit');
      const res = await r;
      const body = await res.json();
      return { status: res.status(), body, matches: body.pointer === expectPointer };
    };

    await page.fill('#f-resolution', '3');
    const bad = await refused('/hemicube/resolution');
    check('hemicube N = 3 reaches the server and is refused', bad.status === 422 && bad.matches, `${bad.status} ${bad.body.pointer}`);
    const slot = page.locator('[data-error-for="hemicube.resolution"]');
    await slot.waitFor({ state: 'visible' });
    const message = (await slot.textContent()) || '';
    check(
      "the server's message is shown next to the hemicube field",
      message.includes('not an even number') && bad.body.detail.includes(message.trim()),
      JSON.stringify(message),
    );
    check('the field is marked invalid', (await page.getAttribute('#f-resolution', 'aria-invalid')) === 'true');
    check('nothing is shown at the form top for it', !(await page.isVisible('[data-error-for="form"]')));
    await page.locator('#job-form').screenshot({ path: path.join(artifacts, 'viewer-invalid.png') });

    // --- A discontinuity mesh: accepted, with its estimate ---------------------------
    // Changing the form validates it (POST /v1/jobs:validate); the estimate is shown
    // below the form and no field carries an error.
    await page.fill('#f-resolution', '32');
    const validated = page.waitForResponse((x) => {
      if (!x.url().endsWith('/v1/jobs:validate') || x.request().method() !== 'POST') return false;
      try {
        const job = x.request().postDataJSON();
        return job.mesh.type === 'discontinuity' && job.hemicube.resolution === 32;
      } catch {
        return false;
      }
    });
    await page.selectOption('#f-mesh-type', 'discontinuity');
    const checked = await validated;
    const verdict = await checked.json();
    check(
      'a discontinuity mesh is accepted by the server',
      checked.status() === 200 && verdict.job?.mesh?.type === 'discontinuity',
      `${checked.status()} ${verdict.pointer || ''}`,
    );
    const elements = verdict.estimate?.elements;
    if (Number.isInteger(elements)) {
      await page.waitForFunction(
        (n) => (document.getElementById('estimate').textContent || '').startsWith(`${n.toLocaleString('en-US')} elements`),
        elements,
      );
    }
    const estimate = (await page.textContent('#estimate')) || '';
    check(
      'its estimate is shown below the form',
      Number.isInteger(elements) && elements > 0 && estimate.includes('nodes') && estimate.includes('hemicubes'),
      JSON.stringify(estimate),
    );
    check('nothing is shown next to the mesh type', !(await page.isVisible('[data-error-for="mesh.type"]')));
    check('the mesh type is not marked invalid', (await page.getAttribute('#f-mesh-type', 'aria-invalid')) === null);
    check('the hemicube error is gone once the value is valid', !(await page.isVisible('[data-error-for="hemicube.resolution"]')));
    check('nothing is shown at the form top', !(await page.isVisible('[data-error-for="form"]')));

    // --- A real OBJ export (../shared/data/obj, as it is) through the file input ------
    const models = path.resolve(root, '..', 'shared', 'data', 'obj');
    if (fs.existsSync(path.join(models, 'CornellBox-Original.obj'))) {
      await page.setInputFiles('#f-model', [
        path.join(models, 'CornellBox-Original.obj'),
        path.join(models, 'CornellBox-Original.mtl'),
      ]);
      await page.waitForFunction(() => /CornellBox-Original\.obj with 1 MTL/.test(document.getElementById('model-description').textContent));
      await page.selectOption('#f-mesh-type', 'uniform');
      await page.selectOption('#f-degree', '1');
      await page.selectOption('#f-method', 'collocation');
      await page.fill('#f-resolution', '32');
      await page.fill('#f-target-elements', '300');
      const postedModel = page.waitForResponse((r) => r.url().endsWith('/v1/jobs') && r.request().method() === 'POST');
      await page.click('#submit');
      const mr = await postedModel;
      check('a model chosen in the file input is accepted', mr.status() === 202, `status ${mr.status()}`);
      const sent = JSON.parse(mr.request().postData() || '{}');
      check('the model is sent as its texts', typeof sent.scene?.obj === 'string' && typeof sent.scene?.mtl?.['CornellBox-Original.mtl'] === 'string');
      const { id: modelId } = await mr.json();
      await page.waitForSelector(`#viewer[data-state="ready"][data-job-id="${modelId}"]`, { timeout: 45000 });
      const solved = await (await fetch(`${server.url}/v1/jobs/${modelId}/result`)).json();
      check('the import\'s warnings reach the result', solved.warnings.some((w) => w.includes('split into 2 triangles')), solved.warnings.join(' | '));
      const brightest = Math.max(...solved.nodes.radiosity.map((b) => Math.max(...b)));
      const darkest = Math.min(...solved.nodes.radiosity.map((b) => Math.min(...b)));
      check('the model is lit by its own light', brightest > 0 && darkest >= 0, `${darkest} .. ${brightest}`);
      await page.selectOption('#f-scene', 'cornell');
      check('choosing a scene from the list drops the model', (await page.evaluate(() => document.getElementById('f-model').files.length)) === 0);
    } else {
      console.log(`# no OBJ models at ${models}: the upload is not tried`);
    }

    // --- An adaptive job: its indicator per element as false colours -------------------
    {
      const adaptiveJob = {
        scene: 'fig1',
        mesh: { type: 'adaptive', start: 'uniform', target_elements: 150, max_rounds: 3 },
        hemicube: { resolution: 32 },
      };
      const posted = await fetch(`${server.url}/v1/jobs`, {
        method: 'POST',
        headers: { 'Content-Type': 'application/json' },
        body: JSON.stringify(adaptiveJob),
      });
      const { id: adaptiveId } = await posted.json();
      let solved = null;
      for (let i = 0; i < 300 && !solved; i++) {
        const r = await fetch(`${server.url}/v1/jobs/${adaptiveId}/result`);
        if (r.status === 200) solved = await r.json();
        else await new Promise((ok) => setTimeout(ok, 200));
      }
      check('an adaptive job reports its rounds', solved?.adaptive?.rounds?.length === 3 && solved.adaptive.indicator.length === solved.elements.nodes.length);
      await page.goto(`${server.url}/#job=${adaptiveId}`);
      await page.waitForSelector(`#viewer[data-state="ready"][data-job-id="${adaptiveId}"]`, { timeout: 45000 });
      const offered = await page.evaluate(() => !document.querySelector('#colour-by option[value="indicator"]').disabled);
      check('the indicator view is offered for an adaptive job', offered);

      // Framed by hand first, as a user inspecting a corner would: orbit (drag), pan
      // (right drag) and zoom (wheel). Switching the colouring must leave that view.
      const cameraNow = () => page.evaluate(() => window.femrad.cameraState());
      const afterFrames = () => page.evaluate(() => new Promise((ok) => requestAnimationFrame(() => requestAnimationFrame(ok))));
      const home = await cameraNow();
      const bounds = await canvas.boundingBox();
      const cx = bounds.x + bounds.width / 2;
      const cy = bounds.y + bounds.height / 2;
      await page.mouse.move(cx, cy);
      await page.mouse.down();
      await page.mouse.move(cx + 90, cy + 30, { steps: 5 });
      await page.mouse.up();
      await page.mouse.down({ button: 'right' });
      await page.mouse.move(cx + 60, cy + 50, { steps: 5 });
      await page.mouse.up({ button: 'right' });
      await page.mouse.wheel(0, -200);
      await afterFrames();
      const framed = await cameraNow();
      const length = (v) => Math.hypot(...v);
      const reach = length(sub(home.position, home.target));
      check(
        'the camera orbits, pans and zooms',
        length(sub(framed.position, home.position)) > 0.05 * reach && length(sub(framed.target, home.target)) > 1e-3 * reach &&
          Math.abs(length(sub(framed.position, framed.target)) - reach) > 1e-3 * reach,
        `position ${JSON.stringify(framed.position.map(num3))}, target ${JSON.stringify(framed.target.map(num3))}`,
      );
      // The largest difference between two camera states.
      const cameraMoved = (a, b) =>
        Math.max(
          ...['position', 'target', 'up'].flatMap((key) => a[key].map((x, i) => Math.abs(x - b[key][i]))),
          Math.abs(a.zoom - b.zoom),
          Math.abs(a.fov - b.fov),
        );
      const resultFetches = [];
      const onRequest = (r) => {
        if (new URL(r.url()).pathname === `/v1/jobs/${adaptiveId}/result`) resultFetches.push(r.url());
      };
      page.on('request', onRequest);

      const lit = decodePng(await canvas.screenshot({ path: path.join(artifacts, 'viewer-framed.png') }));
      await page.selectOption('#colour-by', 'indicator');
      await page.waitForFunction((id) => {
        const v = document.getElementById('viewer');
        return v.dataset.state === 'ready' && v.dataset.jobId === id && /indicator/.test(document.getElementById('viewer-caption').textContent);
      }, adaptiveId, { timeout: 45000 });
      const coloured = decodePng(await canvas.screenshot({ path: path.join(artifacts, 'viewer-indicator.png') }));
      const changed = differingPixels(lit, coloured);
      check('the indicator view recolours the elements', changed > 0.2, `${pct(changed)} of the pixels changed`);
      const drift = cameraMoved(framed, await cameraNow());
      check('switching to the indicator keeps the camera where it was', drift < 1e-9, `moved by ${drift.toExponential(2)}`);

      await page.selectOption('#colour-by', 'radiosity');
      await page.waitForFunction(() => {
        const v = document.getElementById('viewer');
        return v.dataset.state === 'ready' && !/indicator/.test(document.getElementById('viewer-caption').textContent);
      }, null, { timeout: 45000 });
      const back = decodePng(await canvas.screenshot());
      const driftBack = cameraMoved(framed, await cameraNow());
      const restored = differingPixels(lit, back);
      check(
        'and back to the radiosity: the same camera and the same picture',
        driftBack < 1e-9 && restored < 0.001,
        `moved by ${driftBack.toExponential(2)}, ${pct(restored)} of the pixels differ`,
      );
      page.off('request', onRequest);
      check('switching the colouring fetches nothing again', resultFetches.length === 0, `${resultFetches.length} result requests`);
    }

    check('no script errors on the page', pageErrors.length === 0, pageErrors.join(' | '));

    // --- A viewer without three.js says it cannot start, and so does the server ---------
    const bare = fs.mkdtempSync(path.join(os.tmpdir(), 'femrad-web-'));
    const bareStore = fs.mkdtempSync(path.join(os.tmpdir(), 'femrad-viewer-bare-'));
    fs.symlinkSync(path.join(webDir, 'public'), path.join(bare, 'public'));
    const broken = await launchServer(bareStore, bare);
    try {
      const page2 = await browser.newPage();
      await page2.goto(broken.url + '/');
      const said = await page2
        .waitForSelector('#jobs-empty[data-state="broken"]', { timeout: 15000 })
        .then((h) => h.textContent())
        .catch(() => null);
      check('without three.js the page says the viewer cannot start', Boolean(said && /could not start/.test(said)), said || 'it said nothing');
      check('and the server says so when it starts', broken.stderr().includes('needs three.js'), broken.stderr());
      await page2.close();
    } finally {
      await stopServer(broken);
      fs.rmSync(bare, { recursive: true, force: true });
      fs.rmSync(bareStore, { recursive: true, force: true });
    }
  } finally {
    if (browser) await browser.close().catch(() => {});
    await stopServer(server);
    fs.rmSync(store, { recursive: true, force: true });
  }
}

const watchdog = setTimeout(() => {
  console.log('not ok - the test did not finish within 150 s');
  if (running && running.child.exitCode === null) running.child.kill('SIGKILL');
  process.exit(1);
}, 150000);

try {
  await main();
} catch (e) {
  check('the test ran to its end', false, e.stack || String(e));
}
clearTimeout(watchdog);
console.log(`# ${((Date.now() - started) / 1000).toFixed(1)} s, artefacts in ${artifacts}`);
console.log(`${passed} passed, ${failed} failed`);
process.exit(failed === 0 && passed > 0 ? 0 : 1);
