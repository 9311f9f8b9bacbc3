// The femrad viewer: a form that submits jobs, the job list, and the views of a
// finished job (docs/service.md for the API).
import { api, ProblemError } from './api.js';
import { FloorView, SceneView } from './view.js';

const $ = (id) => document.getElementById(id);

const form = $('job-form');
const state = {
  jobs: new Map(), // id → status document
  meta: new Map(), // id → {scene, degree, method, resolution} | 'pending' | 'gone'
  follow: null, // id of the job just submitted: opened when it finishes
  shown: null, // id of the job in the views
  drawn: null, // {id, job, result, info} of the job the views hold, once drawn
  polling: false,
  validateSeq: 0,
  sceneView: null,
  model: null, // a model from the file input: {obj, name, mtl}
  floorView: null,
  autoExposure: null, // tone map → the shown job's auto exposure in stops
};

// ---------------------------------------------------------------------------------------
// Small helpers

function el(tag, attrs = {}, ...children) {
  const node = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (v === undefined || v === null || v === false) continue;
    if (k === 'class') node.className = v;
    else if (k === 'dataset') Object.assign(node.dataset, v);
    else if (k === 'text') node.textContent = v;
    else node.setAttribute(k, v === true ? '' : v);
  }
  for (const c of children) if (c !== null && c !== undefined) node.append(c);
  return node;
}

function num(x, digits = 3) {
  if (x === null || x === undefined || !Number.isFinite(x)) return '—';
  if (x !== 0 && (Math.abs(x) >= 1e6 || Math.abs(x) < 1e-3)) return x.toExponential(digits - 1);
  return Number(x.toPrecision(digits)).toString();
}

function seconds(x) {
  if (x === null || x === undefined || !Number.isFinite(x)) return '—';
  if (x < 1e-3) return `${(x * 1e6).toFixed(0)} µs`;
  if (x < 1) return `${(x * 1e3).toFixed(1)} ms`;
  if (x < 120) return `${x.toFixed(2)} s`;
  return `${Math.floor(x / 60)} min ${Math.round(x % 60)} s`;
}

function bytes(x) {
  if (!Number.isFinite(x)) return '—';
  const units = ['B', 'KiB', 'MiB', 'GiB', 'TiB'];
  let u = 0;
  while (x >= 1024 && u < units.length - 1) {
    x /= 1024;
    u++;
  }
  return `${x.toFixed(u === 0 ? 0 : 1)} ${units[u]}`;
}

function integer(x) {
  return Number.isFinite(x) ? x.toLocaleString('en-US') : '—';
}

// ---------------------------------------------------------------------------------------
// The form

const fields = {
  scene: $('f-scene'),
  model: $('f-model'),
  degree: $('f-degree'),
  method: $('f-method'),
  resolution: $('f-resolution'),
  precision: $('f-precision'),
  meshType: $('f-mesh-type'),
  maxEdge: $('f-max-edge'),
  targetElements: $('f-target-elements'),
  error: $('f-error'),
  refElements: $('f-ref-elements'),
};

// A number field's value as a JSON number, the raw text when it is not a number (so the
// service, not the browser, says what is wrong with it), or undefined when empty.
function numberValue(input) {
  const raw = input.value.trim();
  if (raw === '') {
    // type=number reports '' for text it cannot parse: let the service see it.
    return input.validity && input.validity.badInput ? 'not a number' : undefined;
  }
  const x = Number(raw);
  return Number.isFinite(x) ? x : raw;
}

// A model chosen with the file input: {obj, name, mtl}, sent as the job's scene
// (docs/jobs.md, "Models"); null: the scene list's choice.
async function readModel(files) {
  const list = [...files];
  const obj = list.find((f) => /\.obj$/i.test(f.name));
  if (!obj) return null;
  const mtl = {};
  for (const f of list) if (/\.mtl$/i.test(f.name)) mtl[f.name] = await f.text();
  return { obj: await obj.text(), name: obj.name, mtl };
}

function buildJob() {
  const job = { scene: state.model ? { ...state.model } : fields.scene.value };
  const mesh = { type: fields.meshType.value };
  const maxEdge = numberValue(fields.maxEdge);
  if (maxEdge !== undefined) mesh.max_edge = maxEdge;
  const target = numberValue(fields.targetElements);
  if (target !== undefined) mesh.target_elements = target;
  job.mesh = mesh;
  job.basis = { degree: Number(fields.degree.value) };
  job.method = fields.method.value;
  const resolution = numberValue(fields.resolution);
  if (resolution !== undefined) job.hemicube = { resolution };
  if (job.method === 'galerkin') {
    const precision = numberValue(fields.precision);
    if (precision !== undefined) job.precision = precision;
  }
  if (fields.error.checked) {
    job.error = {};
    const ref = numberValue(fields.refElements);
    if (ref !== undefined) job.error.reference = { target_elements: ref };
  }
  return job;
}

// "/hemicube/resolution" → "hemicube.resolution"; the keys of data-error-for.
function pointerKey(pointer) {
  return pointer
    .split('/')
    .slice(1)
    .map((t) => t.replace(/~1/g, '/').replace(/~0/g, '~'))
    .join('.');
}

// The error element for a pointer: the field's own, else the nearest enclosing field or
// group's, else the form's.
function errorSlot(pointer) {
  if (typeof pointer === 'string' && pointer.startsWith('/')) {
    const parts = pointerKey(pointer).split('.');
    while (parts.length > 0 && parts[0] !== '') {
      const slot = form.querySelector(`[data-error-for="${CSS.escape(parts.join('.'))}"]`);
      if (slot) return slot;
      parts.pop();
    }
  }
  return $('err-form');
}

function clearErrors() {
  for (const slot of form.querySelectorAll('[data-error-for]')) {
    slot.textContent = '';
    slot.hidden = true;
  }
  for (const f of form.querySelectorAll('[aria-invalid]')) f.removeAttribute('aria-invalid');
}

function showProblem(error) {
  const problem = error instanceof ProblemError ? error.problem : { title: 'Error', detail: String(error) };
  const pointer = error instanceof ProblemError ? error.pointer : null;
  const slot = errorSlot(pointer);
  let message = problem.detail || problem.title || 'The request failed';
  // The detail repeats the pointer ("/hemicube/resolution: ..."); next to the field the
  // reason alone reads better.
  if (pointer && slot.id !== 'err-form' && message.startsWith(`${pointer}: `)) {
    message = message.slice(pointer.length + 2);
  }
  if (slot.id === 'err-form' && problem.title && problem.detail && problem.title !== problem.detail) {
    message = `${problem.title}: ${problem.detail}`;
  }
  slot.textContent = message;
  slot.hidden = false;
  slot.dataset.problemType = problem.type || '';
  const key = slot.dataset.errorFor;
  const field = form.querySelector(`[name="${CSS.escape(key)}"]`) || form.querySelector(`[data-pointer="${CSS.escape(pointer || '')}"]`);
  if (field) field.setAttribute('aria-invalid', 'true');
}

function showEstimate(response) {
  const out = $('estimate');
  out.textContent = '';
  if (!response) return;
  const e = response.estimate || {};
  out.append(
    `${integer(e.elements)} elements, ${integer(e.nodes)} nodes, ${integer(e.hemicubes)} hemicubes` +
      (Number.isFinite(e.k_bytes) ? `, K ≤ ${bytes(e.k_bytes)}` : ''),
  );
  for (const w of response.warnings || []) out.append(el('span', { class: 'warning', text: w }));
}

let validateTimer = null;
function scheduleValidate() {
  clearTimeout(validateTimer);
  validateTimer = setTimeout(validateNow, 350);
}

async function validateNow() {
  const seq = ++state.validateSeq;
  const job = buildJob();
  try {
    const response = await api.validate(job);
    if (seq !== state.validateSeq) return;
    clearErrors();
    showEstimate(response);
  } catch (e) {
    if (seq !== state.validateSeq) return;
    clearErrors();
    showEstimate(null);
    showProblem(e);
  }
}

async function submit(event) {
  event.preventDefault();
  clearTimeout(validateTimer);
  const seq = ++state.validateSeq; // results of earlier validations no longer apply
  const button = $('submit');
  button.disabled = true;
  $('form-status').textContent = 'Submitting…';
  try {
    const status = await api.submit(buildJob());
    if (seq === state.validateSeq) clearErrors();
    state.jobs.set(status.id, status);
    state.follow = status.id;
    showEstimate({ estimate: status.estimate });
    $('form-status').textContent = `Queued ${status.id.slice(0, 8)}`;
    renderJobs([...state.jobs.values()]);
    poll();
  } catch (e) {
    clearErrors();
    showEstimate(null);
    showProblem(e);
    $('form-status').textContent = 'Refused';
  } finally {
    button.disabled = false;
  }
}

function syncFormState() {
  const galerkin = fields.method.value === 'galerkin';
  fields.precision.disabled = !galerkin;
  fields.refElements.disabled = !fields.error.checked;
}

async function loadScenes() {
  try {
    const { scenes } = await api.scenes();
    const current = fields.scene.value || 'cornell';
    fields.scene.textContent = '';
    for (const s of scenes) {
      fields.scene.append(el('option', { value: s.name, text: `${s.name} (${s.surfaces} surfaces, ${s.units})` }));
    }
    fields.scene.value = scenes.some((s) => s.name === current) ? current : scenes[0]?.name;
    const describe = () => {
      const s = scenes.find((x) => x.name === fields.scene.value);
      $('scene-description').textContent = s ? s.description : '';
    };
    fields.scene.addEventListener('change', describe);
    describe();
  } catch (e) {
    showProblem(e);
  }
}

// ---------------------------------------------------------------------------------------
// The job list

const ACTIVE = new Set(['queued', 'running']);

async function jobMeta(id) {
  if (state.meta.has(id)) return;
  state.meta.set(id, 'pending');
  try {
    const job = await api.job(id);
    state.meta.set(id, {
      scene: job.scene?.name || 'inline scene',
      degree: job.basis?.degree,
      method: job.method,
      resolution: job.hemicube?.resolution,
      error: Boolean(job.error),
    });
  } catch {
    state.meta.set(id, 'gone');
  }
  const status = state.jobs.get(id);
  if (status) updateRow(status);
}

function metaText(id) {
  const m = state.meta.get(id);
  if (!m || typeof m === 'string') return '';
  return `${m.scene} · p${m.degree} ${m.method} · N ${m.resolution}${m.error ? ' · error' : ''}`;
}

function progressText(s) {
  const p = s.progress || {};
  if (s.status === 'succeeded') return 'done';
  if (s.status === 'cancelled') return 'cancelled';
  if (s.status === 'failed') {
    const e = s.error || {};
    return e.detail || e.title || 'failed';
  }
  const pct = Number.isFinite(p.fraction) ? `${(100 * p.fraction).toFixed(0)} %` : '';
  const eta = Number.isFinite(p.eta_seconds) ? ` · ETA ${seconds(p.eta_seconds)}` : '';
  const hc = p.hemicubes_total ? ` · ${integer(p.hemicubes_done)}/${integer(p.hemicubes_total)} hemicubes` : '';
  const cancel = s.cancel_requested ? ' · cancelling' : '';
  // An adaptive job's round, of at most `rounds`.
  const round = Number.isInteger(p.round) && p.rounds ? ` · round ${p.round + 1}/${p.rounds}` : '';
  return `${p.phase || s.status} ${pct}${round}${hc}${eta}${cancel}`;
}

function hasResult(s) {
  return Boolean(s.links && s.links.result);
}

function makeRow(id) {
  const row = el(
    'tr',
    { dataset: { jobId: id } },
    el('td', { class: 'job' }, el('code', { text: id.slice(0, 8), title: id }), el('div', { class: 'meta' })),
    el(
      'td',
      { class: 'progress' },
      el('span', { class: 'badge' }),
      el('div', { class: 'bar' }, el('div', { class: 'fill' })),
      el('div', { class: 'progress-text' }),
    ),
    el(
      'td',
      { class: 'actions' },
      el('button', { type: 'button', dataset: { action: 'view' }, text: 'view' }),
      el('button', { type: 'button', dataset: { action: 'cancel' }, text: 'cancel' }),
      el('button', { type: 'button', dataset: { action: 'delete' }, text: 'delete', title: 'delete the job and its files' }),
    ),
  );
  return row;
}

function updateRow(s) {
  const body = $('jobs-body');
  let row = body.querySelector(`tr[data-job-id="${s.id}"]`);
  if (!row) row = makeRow(s.id);
  row.dataset.status = s.status;
  row.classList.toggle('selected', state.shown === s.id);
  row.querySelector('.meta').textContent = metaText(s.id);
  const badge = row.querySelector('.badge');
  badge.textContent = s.status;
  badge.className = `badge status-${s.status}`;
  const fraction = s.status === 'succeeded' ? 1 : s.progress?.fraction || 0;
  row.querySelector('.fill').style.width = `${(100 * Math.min(1, Math.max(0, fraction))).toFixed(1)}%`;
  row.querySelector('.progress-text').textContent = progressText(s);
  row.querySelector('[data-action="view"]').hidden = !hasResult(s);
  row.querySelector('[data-action="cancel"]').hidden = !ACTIVE.has(s.status) || s.cancel_requested;
  row.querySelector('[data-action="delete"]').hidden = ACTIVE.has(s.status);
  return row;
}

function renderJobs(list) {
  const body = $('jobs-body');
  const sorted = [...list].sort((a, b) => (a.created < b.created ? 1 : a.created > b.created ? -1 : 0));
  const keep = new Set(sorted.map((s) => s.id));
  for (const row of [...body.children]) if (!keep.has(row.dataset.jobId)) row.remove();
  let previous = null;
  for (const s of sorted) {
    const row = updateRow(s);
    const want = previous ? previous.nextSibling : body.firstChild;
    if (row !== want) body.insertBefore(row, want);
    previous = row;
    jobMeta(s.id);
  }
  $('jobs-empty').textContent = 'No jobs yet.';
  $('jobs-empty').hidden = sorted.length > 0;
}

async function poll() {
  if (state.polling) return;
  state.polling = true;
  try {
    const { jobs } = await api.jobs(20);
    state.jobs = new Map(jobs.map((s) => [s.id, s]));
    // A job followed from the form may be older than the page shown: keep it.
    if (state.follow && !state.jobs.has(state.follow)) {
      try {
        const s = await api.status(state.follow);
        state.jobs.set(s.id, s);
      } catch {
        state.follow = null;
      }
    }
    renderJobs([...state.jobs.values()]);
    $('service-state').textContent = '';
    $('service-state').classList.remove('down');
    const followed = state.follow && state.jobs.get(state.follow);
    if (followed && !ACTIVE.has(followed.status)) {
      state.follow = null;
      if (hasResult(followed)) showJob(followed.id);
      else $('form-status').textContent = `${followed.id.slice(0, 8)} ${followed.status}`;
    }
  } catch (e) {
    $('service-state').textContent = `service: ${e.message}`;
    $('service-state').classList.add('down');
  } finally {
    state.polling = false;
  }
}

async function onJobAction(event) {
  const button = event.target.closest('button[data-action]');
  if (!button) return;
  const id = button.closest('tr').dataset.jobId;
  const action = button.dataset.action;
  try {
    if (action === 'view') await showJob(id);
    else if (action === 'cancel') {
      button.disabled = true;
      const s = await api.cancel(id);
      state.jobs.set(id, s);
      updateRow(s);
    } else if (action === 'delete') {
      if (!window.confirm(`Delete job ${id.slice(0, 8)} and its files?`)) return;
      await api.remove(id);
      state.jobs.delete(id);
      state.meta.delete(id);
      renderJobs([...state.jobs.values()]);
      if (state.shown === id) clearViewer();
    }
  } catch (e) {
    $('service-state').textContent = `${action}: ${e.message}`;
  } finally {
    button.disabled = false;
    poll();
  }
}

// ---------------------------------------------------------------------------------------
// The views

function ensureViews() {
  if (state.sceneView) return true;
  try {
    state.sceneView = new SceneView($('view-canvas'));
    state.floorView = new FloorView($('floor-canvas'));
    return true;
  } catch (e) {
    $('view-overlay').textContent = `WebGL is not available: ${e.message}`;
    $('view-overlay').hidden = false;
    return false;
  }
}

function clearViewer() {
  state.shown = null;
  state.drawn = null;
  const viewer = $('viewer');
  viewer.dataset.state = 'empty';
  delete viewer.dataset.jobId;
  $('viewer-caption').textContent = 'Select a finished job.';
  $('view-overlay').textContent = 'No job shown.';
  $('view-overlay').hidden = false;
  $('floor-panel').hidden = true;
  $('metrics-panel').hidden = true;
  if (state.sceneView) state.sceneView.setContent(null);
  if (state.floorView) state.floorView.setContent(null);
  if (location.hash) history.replaceState(null, '', location.pathname);
  for (const row of $('jobs-body').children) row.classList.remove('selected');
}

function currentToneMap() {
  return $('tonemap').value;
}

function setExposure(stops) {
  const slider = $('exposure');
  const clamped = Math.max(Number(slider.min), Math.min(Number(slider.max), stops));
  slider.value = String(Math.round(clamped * 10) / 10);
  $('exposure-value').textContent = `${Number(slider.value).toFixed(1)} stops`;
  state.sceneView?.setExposure(Number(slider.value));
  state.floorView?.setExposure(Number(slider.value));
}

async function showJob(id) {
  if (!ensureViews()) return;
  const viewer = $('viewer');
  viewer.dataset.state = 'loading';
  viewer.dataset.jobId = id;
  state.shown = id;
  for (const row of $('jobs-body').children) row.classList.toggle('selected', row.dataset.jobId === id);
  $('view-overlay').textContent = 'Loading…';
  $('view-overlay').hidden = false;
  $('viewer-caption').textContent = id;
  try {
    const [job, result, status] = await Promise.all([api.job(id), api.result(id), api.status(id)]);
    if (state.shown !== id) return;
    if (!result.elements) throw new Error('the result has no mesh');
    const wireframe = $('wireframe').checked;
    const tonemap = currentToneMap();
    // The indicator view is offered for an adaptive job only.
    const indicatorOption = $('colour-by').querySelector('option[value="indicator"]');
    indicatorOption.disabled = !result.adaptive?.indicator;
    if (indicatorOption.disabled) $('colour-by').value = 'radiosity';
    const colour = $('colour-by').value;
    const info = state.sceneView.show(job, result, { wireframe, tonemap, colour });
    state.sceneView.setToneMap(tonemap);

    // The floor height field: shown first, so that its canvas has a size.
    $('floor-panel').hidden = false;
    const floor = state.floorView.show(job, result, {
      wireframe: $('floor-wireframe').checked,
      heightFraction: Number($('height-scale').value),
    });
    $('floor-panel').hidden = !floor;
    if (floor) {
      state.floorView.setToneMap(tonemap);
      $('floor-caption').textContent =
        `height ∝ luminance Y of B̃, max ${num(floor.maxLuminance)} · ${integer(floor.elements)} elements, ${floor.k}×${floor.k} each`;
      state.floorView.resize();
    }

    state.autoExposure = { [tonemap]: info.exposure };
    setExposure(info.exposure);

    state.drawn = { id, job, result, info };
    $('viewer-caption').textContent = viewerCaption(state.drawn);
    renderMetrics(job, result, status);
    $('view-overlay').hidden = true;
    history.replaceState(null, '', `#job=${id}`);
    // Ready once the first frame with this job has been drawn.
    state.sceneView.renderNow();
    if (floor) state.floorView.renderNow();
    viewer.dataset.state = 'ready';
  } catch (e) {
    if (state.shown !== id) return;
    viewer.dataset.state = 'error';
    $('view-overlay').textContent = `Cannot show ${id.slice(0, 8)}: ${e.message}`;
    $('view-overlay').hidden = false;
  }
}

function viewerCaption({ job, result, info }) {
  const name = job.scene?.name || 'inline scene';
  const rounds = result.adaptive ? ` · adaptive, ${result.adaptive.rounds.length} rounds (${result.adaptive.stop})` : '';
  const legend = info.indicator
    ? ` · indicator η/√A: 10^${info.indicator.lo.toFixed(1)} (blue) to 10^${info.indicator.hi.toFixed(1)} (yellow)`
    : '';
  return `${name} · p = ${result.degree} ${result.method} · ${integer(info.elements)} elements, drawn ${info.k}×${info.k} each (${integer(info.triangles)} triangles)${rounds}${legend}`;
}

// Another colouring of the job in the views: its geometry recoloured in place, so that
// the camera stays where the user put it and nothing is fetched again.
function recolourJob() {
  if (!state.shown) return;
  // A job being loaded reads the colour choice once its data is in.
  if ($('viewer').dataset.state === 'loading') return;
  const drawn = state.drawn;
  const recoloured = drawn && drawn.id === state.shown ? state.sceneView.recolour($('colour-by').value) : null;
  if (!recoloured) {
    // Nothing of this job is drawn (its load failed): load it again.
    showJob(state.shown);
    return;
  }
  drawn.info = { ...drawn.info, indicator: recoloured.indicator };
  $('viewer-caption').textContent = viewerCaption(drawn);
  // Drawn before the caption is seen, as when a job is shown.
  state.sceneView.renderNow();
}

function autoFor(tonemap) {
  if (!state.autoExposure) return 0;
  if (!(tonemap in state.autoExposure)) {
    // Same samples, other target: shift by the ratio of the targets.
    const clamp = state.autoExposure.clamp ?? state.autoExposure.reinhard - Math.log2(3 / 0.85);
    state.autoExposure.clamp = clamp;
    state.autoExposure.reinhard = clamp + Math.log2(3 / 0.85);
  }
  return state.autoExposure[tonemap];
}

// ---------------------------------------------------------------------------------------
// The result panel

function table(rows) {
  return el(
    'table',
    { class: 'kv' },
    el('tbody', {}, ...rows.filter(Boolean).map(([k, v, attrs = {}]) => el('tr', attrs, el('th', { text: k }), el('td', { text: v })))),
  );
}

function section(title, ...children) {
  return el('section', { class: 'metric-group' }, el('h3', { text: title }), ...children);
}

function rgbText(v, f = num) {
  if (!Array.isArray(v)) return '—';
  return v.map((x) => f(x)).join(' / ');
}

function renderMetrics(job, result, status) {
  const box = $('metrics');
  box.textContent = '';
  const c = result.counts || {};
  const t = result.timings || {};
  const s = result.solver || {};
  const m = result.metrics;

  if (m) {
    const ref = m.reference || {};
    const unc = ref.uncertainty || {};
    const res = m.residual || {};
    const below =
      Number.isFinite(m.log10_rel_luminance) && Number.isFinite(unc.log10_rel_luminance) && m.log10_rel_luminance <= unc.log10_rel_luminance;
    box.append(
      section(
        'Error (docs/metrics.md)',
        table([
          ['log10 relative error, luminance (EQ 10)', num(m.log10_rel_luminance), { dataset: { metric: 'log10_rel_luminance' } }],
          ['log10 relative error, R / G / B', rgbText(m.log10_rel)],
          ['relative RMS error, luminance', num(m.rms_rel_luminance)],
          ['reference uncertainty, log10 relative', num(unc.log10_rel_luminance), { dataset: { metric: 'uncertainty' } }],
          below ? ['note', 'the error is below the reference uncertainty: it cannot be told from zero'] : null,
          ['residual (EQ 4), log10 relative luminance', num(res.log10_rel_luminance), { dataset: { metric: 'residual' } }],
          ['residual mean (bias), % of radiosity',
            Number.isFinite(res.mean_rel_luminance) ? `${num(100 * res.mean_rel_luminance)} ± ${num(100 * res.mean_rel_stderr)}` : '—',
            { dataset: { metric: 'residual_mean' } }],
          ['residual points × hemicube N', Number.isFinite(res.points) ? `${res.points} × ${res.resolution}` : '—'],
          ['reference', ref.mesh ? `${ref.mesh} mesh, ${integer(ref.nodes)} nodes, ${ref.solves} solves, ${ref.cache}` : '—'],
          ['reference time', seconds(ref.seconds)],
          ['samples (skipped)', m.sampling ? `${integer(m.sampling.samples)} (${integer(m.sampling.skipped)})` : '—'],
          ['measuring time', seconds(m.seconds)],
        ]),
      ),
    );
  }

  box.append(
    section(
      'Timings',
      table([
        ['mesh', seconds(t.mesh_s)],
        ['form factors', seconds(t.form_factors_s)],
        ['assembly', seconds(t.assembly_s)],
        ['solve', seconds(t.solve_s)],
        ['total', seconds(t.total_s), { dataset: { metric: 'total_s' } }],
      ]),
    ),
    section(
      'Counts',
      table([
        ['elements', integer(c.elements)],
        ['nodes', integer(c.nodes)],
        ['hemicubes', integer(c.hemicubes)],
        ['K non-zeros', integer(c.k_nonzeros)],
        ['K memory', bytes(c.k_bytes)],
        ['element edge h', num(result.elements?.max_edge)],
      ]),
    ),
    section(
      'Solver',
      table([
        ['solver', s.name || '—'],
        ['converged', s.converged === undefined ? '—' : s.converged ? 'yes' : 'no'],
        ['iterations (max over channels)', integer(s.iterations)],
        ['relative residual', num(s.residual)],
        ...(s.channels || [])
          .filter((ch) => !ch.converged)
          .map((ch, i) => [`channel ${'RGB'[i] || i}`, `${ch.solver}: ${ch.reason}`]),
        ['energy imbalance R / G / B', rgbText(result.energy?.imbalance)],
        ['job', `${job.method}, p = ${result.degree}${result.precision ? `, precision ${result.precision}` : ''}, N = ${job.hemicube?.resolution}`],
      ]),
    ),
  );

  if (result.warnings && result.warnings.length) {
    box.append(section('Warnings', el('ul', {}, ...result.warnings.map((w) => el('li', { text: w })))));
  }
  if (status && status.links && status.links['render.png']) {
    box.append(
      section(
        'Engine render (auto exposure)',
        el('img', { class: 'engine-render', src: status.links['render.png'], alt: 'the engine’s own render from the scene camera' }),
      ),
    );
  }
  $('metrics-panel').hidden = false;
}

// ---------------------------------------------------------------------------------------
// The sweep's plot: shown only when the service has it

function loadSweep() {
  const img = $('sweep-image');
  img.addEventListener('load', () => {
    $('sweep-panel').hidden = false;
  });
  img.addEventListener('error', () => {
    $('sweep-panel').hidden = true;
  });
  img.src = '/sweep/error_vs_time_fig1.png';
}

// ---------------------------------------------------------------------------------------

function init() {
  fields.model.addEventListener('change', async () => {
    state.model = await readModel(fields.model.files);
    $('model-description').textContent = state.model
      ? `${state.model.name} with ${Object.keys(state.model.mtl).length} MTL file(s)`
      : 'sent as text; the scene list is used when none is chosen';
    scheduleValidate();
  });
  fields.scene.addEventListener('change', () => {
    // Choosing from the list drops a chosen model.
    fields.model.value = '';
    state.model = null;
    $('model-description').textContent = 'sent as text; the scene list is used when none is chosen';
  });
  form.addEventListener('submit', submit);
  form.addEventListener('input', () => {
    syncFormState();
    scheduleValidate();
  });
  form.addEventListener('change', () => {
    syncFormState();
    scheduleValidate();
  });
  syncFormState();
  $('jobs-body').addEventListener('click', onJobAction);

  $('exposure').addEventListener('input', () => setExposure(Number($('exposure').value)));
  $('exposure-auto').addEventListener('click', () => setExposure(autoFor(currentToneMap())));
  $('tonemap').addEventListener('change', () => {
    const kind = currentToneMap();
    state.sceneView?.setToneMap(kind);
    state.floorView?.setToneMap(kind);
    if (state.autoExposure) setExposure(autoFor(kind));
  });
  $('wireframe').addEventListener('change', () => {
    const on = $('wireframe').checked;
    state.sceneView?.setEdgesVisible(on);
  });
  $('floor-wireframe').addEventListener('change', () => state.floorView?.setEdgesVisible($('floor-wireframe').checked));
  $('colour-by').addEventListener('change', recolourJob);
  $('reset-camera').addEventListener('click', () => {
    state.sceneView?.resetCamera();
    state.floorView?.resetCamera();
  });
  $('height-scale').addEventListener('input', () => state.floorView?.setHeight(Number($('height-scale').value)));

  loadScenes().then(scheduleValidate);
  loadSweep();
  poll();
  // Every second while the page is visible.
  setInterval(() => {
    if (!document.hidden) poll();
  }, 1000);

  const fromHash = () => {
    const m = /^#job=([0-9a-f]{32})$/.exec(location.hash);
    if (m && m[1] !== state.shown) showJob(m[1]);
  };
  window.addEventListener('hashchange', fromHash);
  fromHash();
}

// Exposed for tests and the console. cameraState('scene' or 'floor'): that view's camera
// as plain arrays (position, target, up) and numbers (zoom, fov); null without a view.
window.femrad = {
  state,
  showJob,
  cameraState: (view = 'scene') => (view === 'floor' ? state.floorView : state.sceneView)?.cameraState() ?? null,
};

init();
