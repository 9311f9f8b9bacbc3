#!/usr/bin/env node
// The exported glTF against the Khronos glTF validator (npm gltf-validator, installed by
// `npm ci` in clients/web): `femrad solve --export` on the built-in Cornell box at every
// degree and on a real OBJ export as it is (../shared/data/obj), each file with no
// error and no warning.
//
//   node tests/e2e/gltf.test.mjs [FEMRAD_BINARY]
//
// Exit 0 when every file validates, 1 otherwise, 77 (skipped) without
// clients/web/node_modules/gltf-validator.
import { spawnSync } from 'node:child_process';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { fileURLToPath, pathToFileURL } from 'node:url';

const here = path.dirname(fileURLToPath(import.meta.url));
const root = path.resolve(here, '..', '..');
const binary = path.resolve(process.argv[2] || process.env.FEMRAD_BINARY || path.join(root, 'build', 'server', 'femrad'));
const entry = path.join(root, 'clients', 'web', 'node_modules', 'gltf-validator', 'module.mjs');
if (!fs.existsSync(entry)) {
  console.log('SKIP: clients/web/node_modules/gltf-validator is missing (run npm ci in clients/web)');
  process.exit(77);
}
const validator = await import(pathToFileURL(entry).href);
const dir = fs.mkdtempSync(path.join(os.tmpdir(), 'femrad-gltf-'));
let failed = 0;

async function check(name, job) {
  const jobFile = path.join(dir, `${name}.json`);
  const glb = path.join(dir, `${name}.glb`);
  fs.writeFileSync(jobFile, JSON.stringify(job));
  const r = spawnSync(binary, ['solve', jobFile, '-o', path.join(dir, `${name}.result.json`), '--export', glb], { encoding: 'utf8' });
  if (r.status !== 0) {
    failed++;
    console.log(`not ok - ${name}: femrad solve exited ${r.status}: ${r.stderr}`);
    return;
  }
  const report = await validator.validateBytes(new Uint8Array(fs.readFileSync(glb)));
  const { numErrors, numWarnings, messages } = report.issues;
  const ok = numErrors === 0 && numWarnings === 0;
  if (!ok) failed++;
  console.log(`${ok ? 'ok' : 'not ok'} - ${name}: ${numErrors} errors, ${numWarnings} warnings` +
    (ok ? '' : ` (${messages.slice(0, 3).map((m) => `${m.code} ${m.pointer}: ${m.message}`).join('; ')})`));
}

for (const degree of [0, 1, 2, 3]) {
  await check(`cornell-p${degree}`, { scene: 'cornell', basis: { degree }, mesh: { target_elements: 200 }, hemicube: { resolution: 24 } });
}
const model = path.resolve(root, '..', 'shared', 'data', 'obj', 'CornellBox-Original.obj');
if (fs.existsSync(model)) {
  await check('mcguire-box', { scene: { file: model }, hemicube: { resolution: 24 } });
} else {
  console.log(`# no OBJ models at ${path.dirname(model)}`);
}
fs.rmSync(dir, { recursive: true, force: true });
process.exit(failed === 0 ? 0 : 1);
