// three.js views of a solved job: the scene with the reconstructed radiosity, and the
// floor's luminance as a height field.
//
// Vertex colours hold the linear radiosity B̃ = Σ N_i B_i, evaluated with the exact
// Lagrange shape functions (basis.js) at the vertices of each element's k × k
// sub-triangulation. The material is unlit (MeshBasicMaterial), and the renderer's
// tone mapping applies the exposure 2^stops and then clamp (LinearToneMapping) or
// Reinhard, and the output is sRGB: a pixel shows B̃ and nothing else.
import * as THREE from 'three';
import { OrbitControls } from 'three/addons/controls/OrbitControls.js';
import { falseColour, indicatorScale, luminance, shapeTable, subdivisionFor } from './basis.js';

// ---------------------------------------------------------------------------------------
// Reconstruction

function radiosityOf(result) {
  return result.nodes.radiosity.map((rgb) => (rgb || [0, 0, 0]).map((c) => (Number.isFinite(c) ? c : 0)));
}

// Reconstructs the elements listed in `ids` on a k-subdivision. Returns flat arrays:
// positions (3 per vertex), rgb (3 per vertex, may be negative: higher-degree bases
// overshoot), luma (1 per vertex), index (3 per triangle), and the index pairs of the
// element edges (each element's three sides, k segments each).
export function reconstruct(result, ids, k) {
  const p = result.elements.degree;
  const { bary, index, table, nodes: n } = shapeTable(p, k);
  const nv = bary.length;
  const B = radiosityOf(result);
  const verts = result.elements.vertices;
  const enodes = result.elements.nodes;
  const positions = new Float32Array(ids.length * nv * 3);
  const rgb = new Float32Array(ids.length * nv * 3);
  const luma = new Float32Array(ids.length * nv);
  const tri = new Uint32Array(ids.length * index.length);
  const side = subdivisionSides(k);
  const edges = new Uint32Array(ids.length * side.length);

  ids.forEach((e, m) => {
    const [v0, v1, v2] = verts[e];
    const local = enodes[e];
    const base = m * nv;
    for (let v = 0; v < nv; v++) {
      const [L1, L2, L3] = bary[v];
      const o = (base + v) * 3;
      for (let c = 0; c < 3; c++) positions[o + c] = L1 * v0[c] + L2 * v1[c] + L3 * v2[c];
      let r = 0, g = 0, b = 0;
      for (let i = 0; i < n; i++) {
        const w = table[v * n + i];
        const Bi = B[local[i]];
        r += w * Bi[0];
        g += w * Bi[1];
        b += w * Bi[2];
      }
      rgb[o] = r;
      rgb[o + 1] = g;
      rgb[o + 2] = b;
      luma[base + v] = luminance(r, g, b);
    }
    for (let t = 0; t < index.length; t++) tri[m * index.length + t] = base + index[t];
    for (let s = 0; s < side.length; s++) edges[m * side.length + s] = base + side[s];
  });
  return { positions, rgb, luma, index: tri, edges, vertexCount: ids.length * nv };
}

// The sub-vertex index pairs along the three sides of a k-subdivided element (the same
// vertex numbering as basis.subdivision).
function subdivisionSides(k) {
  const id = (a, b) => a * (k + 1) - (a * (a - 1)) / 2 + b;
  const out = [];
  for (let s = 0; s < k; s++) {
    out.push(id(s, 0), id(s + 1, 0)); // vertex 0 → vertex 1
    out.push(id(k - s, s), id(k - s - 1, s + 1)); // vertex 1 → vertex 2
    out.push(id(0, k - s), id(0, k - s - 1)); // vertex 2 → vertex 0
  }
  return out;
}

// Colours for display: negative overshoot is clamped to zero (light cannot be negative;
// the value itself is kept in the heights).
function displayColours(rgb) {
  const out = new Float32Array(rgb.length);
  for (let i = 0; i < rgb.length; i++) out[i] = rgb[i] > 0 ? rgb[i] : 0;
  return out;
}

// Newell's normal of a planar polygon, normalised; the polygon's front side.
export function polygonNormal(vertices) {
  const n = [0, 0, 0];
  for (let i = 0; i < vertices.length; i++) {
    const a = vertices[i];
    const b = vertices[(i + 1) % vertices.length];
    n[0] += (a[1] - b[1]) * (a[2] + b[2]);
    n[1] += (a[2] - b[2]) * (a[0] + b[0]);
    n[2] += (a[0] - b[0]) * (a[1] + b[1]);
  }
  const len = Math.hypot(n[0], n[1], n[2]) || 1;
  return n.map((c) => c / len);
}

// The exposure in stops that puts a bright but ordinary part of the picture (the 90th
// percentile of the luminance of surfaces that do not emit) near the top of the range.
export function autoExposure(luma, tonemap) {
  const values = Array.from(luma).filter((y) => y > 0 && Number.isFinite(y));
  if (values.length === 0) return 0;
  values.sort((a, b) => a - b);
  const y90 = values[Math.min(values.length - 1, Math.floor(0.9 * values.length))];
  const target = tonemap === 'reinhard' ? 3 : 0.85;
  return Math.log2(target / y90);
}

// ---------------------------------------------------------------------------------------
// A canvas with a renderer, a camera and orbit controls; renders only on demand.

class CanvasView {
  constructor(canvas) {
    this.canvas = canvas;
    this.renderer = new THREE.WebGLRenderer({ canvas, antialias: true, preserveDrawingBuffer: true });
    this.renderer.setPixelRatio(Math.min(window.devicePixelRatio || 1, 2));
    this.renderer.outputColorSpace = THREE.SRGBColorSpace;
    this.renderer.toneMapping = THREE.LinearToneMapping;
    this.renderer.toneMappingExposure = 1;
    this.renderer.setClearColor(0x15171a, 1);
    this.scene = new THREE.Scene();
    this.camera = new THREE.PerspectiveCamera(40, 1, 0.1, 1000);
    this.controls = new OrbitControls(this.camera, canvas);
    this.controls.addEventListener('change', () => this.requestRender());
    this.content = null;
    this.frames = 0;
    this.pending = false;
    this.home = null;
    this.resizeObserver = new ResizeObserver(() => this.resize());
    this.resizeObserver.observe(canvas.parentElement);
    this.resize();
  }

  resize() {
    const box = this.canvas.parentElement;
    const w = Math.max(1, box.clientWidth);
    const h = Math.max(1, box.clientHeight);
    this.renderer.setSize(w, h, false);
    this.camera.aspect = w / h;
    this.camera.updateProjectionMatrix();
    this.requestRender();
  }

  requestRender() {
    if (this.pending) return;
    this.pending = true;
    requestAnimationFrame(() => {
      this.pending = false;
      this.renderNow();
    });
  }

  renderNow() {
    this.renderer.render(this.scene, this.camera);
    this.frames += 1;
    this.canvas.dataset.frames = String(this.frames);
  }

  setContent(object) {
    if (this.content) {
      this.scene.remove(this.content);
      this.content.traverse((o) => {
        if (o.geometry) o.geometry.dispose();
        if (o.material) o.material.dispose();
      });
    }
    this.content = object;
    if (object) this.scene.add(object);
    this.requestRender();
  }

  setExposure(stops) {
    this.renderer.toneMappingExposure = 2 ** stops;
    this.requestRender();
  }

  setToneMap(kind) {
    this.renderer.toneMapping = kind === 'reinhard' ? THREE.ReinhardToneMapping : THREE.LinearToneMapping;
    // Tone mapping is compiled into the shaders.
    this.scene.traverse((o) => {
      if (o.material) o.material.needsUpdate = true;
    });
    this.requestRender();
  }

  setEdgesVisible(visible) {
    if (this.floor) this.floor.wireframe = visible;
    this.scene.traverse((o) => {
      if (o.userData.edges) o.visible = visible;
    });
    this.requestRender();
  }

  // Puts the camera at `position` looking at `target`, with `up`, and remembers it for
  // resetCamera. Near and far planes follow the scene's size.
  placeCamera({ position, target, up, fov, size }) {
    this.camera.fov = fov;
    this.camera.up.set(up[0], up[1], up[2]);
    this.camera.position.set(position[0], position[1], position[2]);
    const distance = Math.hypot(position[0] - target[0], position[1] - target[1], position[2] - target[2]);
    this.camera.near = Math.min(size * 1e-3, distance * 0.1) || 1e-3;
    this.camera.far = distance + 4 * size;
    this.camera.updateProjectionMatrix();
    // OrbitControls orbits about its target with the camera's up as the pole.
    this.controls.dispose();
    this.controls = new OrbitControls(this.camera, this.canvas);
    this.controls.addEventListener('change', () => this.requestRender());
    this.controls.target.set(target[0], target[1], target[2]);
    this.controls.update();
    this.home = { position: [...position], target: [...target], up: [...up], fov, size };
    this.requestRender();
  }

  resetCamera() {
    if (this.home) this.placeCamera(this.home);
  }

  // Where the camera is now (after any orbit, pan or zoom), as plain arrays: a copy, so
  // that reading it cannot move the camera.
  cameraState() {
    return {
      position: this.camera.position.toArray(),
      target: this.controls.target.toArray(),
      up: this.camera.up.toArray(),
      zoom: this.camera.zoom,
      fov: this.camera.fov,
    };
  }

  dispose() {
    this.resizeObserver.disconnect();
    this.controls.dispose();
    this.setContent(null);
    this.renderer.dispose();
  }
}

// Every vertex of element m (nv sub-vertices each) in the false colour of its element's
// indicator (indicatorScale).
function indicatorColours(scale, ids, nv) {
  const out = new Float32Array(ids.length * nv * 3);
  ids.forEach((e, m) => {
    const c = falseColour(scale.value[e]);
    for (let v = 0; v < nv; v++) out.set(c, (m * nv + v) * 3);
  });
  return out;
}

function meshObject(rec, colours, toneMapped = true) {
  const geometry = new THREE.BufferGeometry();
  geometry.setAttribute('position', new THREE.BufferAttribute(rec.positions, 3));
  geometry.setAttribute('color', new THREE.BufferAttribute(colours, 3));
  geometry.setIndex(new THREE.BufferAttribute(rec.index, 1));
  geometry.computeBoundingSphere();
  const material = new THREE.MeshBasicMaterial({
    vertexColors: true,
    side: THREE.FrontSide,
    // Pushes the faces back a little so that the edges drawn on them stay visible.
    polygonOffset: true,
    polygonOffsetFactor: 1,
    polygonOffsetUnits: 1,
    // False colours are shown as they are, not exposed.
    toneMapped,
  });
  return new THREE.Mesh(geometry, material);
}

function edgesObject(rec, visible) {
  const geometry = new THREE.BufferGeometry();
  geometry.setAttribute('position', new THREE.BufferAttribute(rec.positions, 3));
  geometry.setIndex(new THREE.BufferAttribute(rec.edges, 1));
  const material = new THREE.LineBasicMaterial({
    color: 0x000000,
    transparent: true,
    opacity: 0.55,
    toneMapped: false,
  });
  const lines = new THREE.LineSegments(geometry, material);
  lines.userData.edges = true;
  lines.visible = visible;
  return lines;
}

function boundsOf(positions) {
  const box = new THREE.Box3();
  const v = new THREE.Vector3();
  for (let i = 0; i < positions.length; i += 3) box.expandByPoint(v.set(positions[i], positions[i + 1], positions[i + 2]));
  return box;
}

// ---------------------------------------------------------------------------------------
// The scene view

export class SceneView extends CanvasView {
  // Shows `result` (a result document with its mesh) of `job` (the normalised job, with
  // the scene inline), and frames it with the scene's camera. Returns what the page
  // reports: subdivision, counts, the auto exposure.
  // colour: 'radiosity', or 'indicator' for an adaptive job's indicator per element.
  show(job, result, { wireframe = false, tonemap = 'clamp', colour = 'radiosity' } = {}) {
    const p = result.elements.degree;
    const count = result.elements.nodes.length;
    const k = subdivisionFor(p, count);
    const ids = Array.from({ length: count }, (_, e) => e);
    const rec = reconstruct(result, ids, k);

    const group = new THREE.Group();
    const colouring = { result, ids, rec, nv: rec.vertexCount / Math.max(1, count), mesh: null };
    const { colours, toneMapped, scale } = coloursFor(colouring, colour);
    colouring.mesh = meshObject(rec, colours, toneMapped);
    group.add(colouring.mesh);
    group.add(edgesObject(rec, wireframe));
    this.setContent(group);
    this.colouring = colouring;

    // Auto exposure over the surfaces that do not emit.
    const surfaces = job.scene.surfaces;
    const emits = surfaces.map((s) => (s.emission || [0, 0, 0]).some((c) => c > 0));
    const lit = [];
    const nv = rec.vertexCount / Math.max(1, count);
    ids.forEach((e, m) => {
      if (emits[result.elements.surface[e]]) return;
      for (let v = 0; v < nv; v++) lit.push(rec.luma[m * nv + v]);
    });
    const exposure = autoExposure(lit.length ? lit : rec.luma, tonemap);

    const box = boundsOf(rec.positions);
    const size = box.getSize(new THREE.Vector3()).length() || 1;
    const cam = job.scene.camera;
    if (cam && cam.position && cam.look_at) {
      this.placeCamera({
        position: cam.position,
        target: cam.look_at,
        up: cam.up || [0, 1, 0],
        fov: cam.fov_y || 40,
        size,
      });
    } else {
      this.placeCamera(fitCamera(box, 40));
    }
    return { k, elements: count, triangles: rec.index.length / 3, exposure, indicator: scale && { lo: scale.lo, hi: scale.hi } };
  }

  // Colours the job already shown by `colour` (as in show) in place: the same geometry
  // with new vertex colours, and the camera left where the user put it. Returns the
  // indicator's range as show does ({indicator}), or null when nothing is shown.
  recolour(colour) {
    const c = this.colouring;
    if (!c) return null;
    const { colours, toneMapped, scale } = coloursFor(c, colour);
    const attribute = c.mesh.geometry.getAttribute('color');
    attribute.array.set(colours);
    attribute.needsUpdate = true;
    if (c.mesh.material.toneMapped !== toneMapped) {
      c.mesh.material.toneMapped = toneMapped;
      // Tone mapping is compiled into the shaders.
      c.mesh.material.needsUpdate = true;
    }
    this.requestRender();
    return { indicator: scale && { lo: scale.lo, hi: scale.hi } };
  }

  setContent(object) {
    // What recolour works on belongs to the content being replaced.
    this.colouring = null;
    super.setContent(object);
  }
}

// The vertex colours of a shown job for `colour`: the indicator's false colours (not
// exposed) when asked for and the result has one for every element, else the clamped
// radiosity.
function coloursFor({ result, ids, rec, nv }, colour) {
  const scale = colour === 'indicator' ? indicatorScale(result) : null;
  if (scale) return { colours: indicatorColours(scale, ids, nv), toneMapped: false, scale };
  return { colours: displayColours(rec.rgb), toneMapped: true, scale: null };
}

// A camera that sees the whole box, from the front-right and a little above.
function fitCamera(box, fov) {
  const centre = box.getCenter(new THREE.Vector3());
  const size = box.getSize(new THREE.Vector3()).length() || 1;
  const radius = size / 2;
  const distance = radius / Math.sin(THREE.MathUtils.degToRad(fov / 2)) * 1.05;
  const dir = new THREE.Vector3(0.55, 0.45, 1).normalize();
  const position = centre.clone().addScaledVector(dir, distance);
  return { position: position.toArray(), target: centre.toArray(), up: [0, 1, 0], fov, size };
}

// ---------------------------------------------------------------------------------------
// The floor as a height field (the paper's Figure 1, right)

export class FloorView extends CanvasView {
  // Draws the reconstructed luminance of the surfaces named "floor" as heights above
  // the floor plane, coloured like the scene view. heightFraction is the highest point
  // as a fraction of the floor's diagonal. Returns null when the scene has no floor.
  show(job, result, { wireframe = false, heightFraction = 0.35 } = {}) {
    const surfaces = job.scene.surfaces;
    const floors = new Set();
    surfaces.forEach((s, i) => {
      if (s.name === 'floor') floors.add(i);
    });
    const ids = [];
    result.elements.surface.forEach((s, e) => {
      if (floors.has(s)) ids.push(e);
    });
    if (ids.length === 0) {
      this.setContent(null);
      this.floor = null;
      return null;
    }
    const p = result.elements.degree;
    const k = subdivisionFor(p, ids.length, 400_000);
    const rec = reconstruct(result, ids, k);
    const first = surfaces[[...floors][0]];
    const normal = polygonNormal(first.vertices);
    const flat = rec.positions.slice();
    const box = boundsOf(flat);
    const size = box.getSize(new THREE.Vector3()).length() || 1;
    let maxY = 0;
    for (const y of rec.luma) maxY = Math.max(maxY, y);
    this.floor = { rec, flat, normal, size, maxY, wireframe, outline: [...floors].map((i) => surfaces[i].vertices) };
    this.setHeight(heightFraction);

    const centre = box.getCenter(new THREE.Vector3());
    const n = new THREE.Vector3(...normal);
    // Look from above one corner, down onto the field.
    const across = new THREE.Vector3(1, 0, 0);
    if (Math.abs(across.dot(n)) > 0.9) across.set(0, 1, 0);
    across.addScaledVector(n, -across.dot(n)).normalize();
    const side = new THREE.Vector3().crossVectors(n, across);
    const position = centre
      .clone()
      .addScaledVector(n, 0.95 * size)
      .addScaledVector(across, -0.8 * size)
      .addScaledVector(side, -0.8 * size);
    const target = centre.clone().addScaledVector(n, 0.1 * heightFraction * size);
    this.placeCamera({ position: position.toArray(), target: target.toArray(), up: normal, fov: 40, size });
    return { k, elements: ids.length, maxLuminance: maxY };
  }

  // Rebuilds the heights: luminance / max luminance × fraction × floor diagonal.
  setHeight(fraction) {
    const f = this.floor;
    if (!f) return;
    const { rec, flat, normal, size, maxY } = f;
    const scale = maxY > 0 ? (fraction * size) / maxY : 0;
    const lifted = new Float32Array(flat.length);
    for (let v = 0; v < rec.vertexCount; v++) {
      const h = rec.luma[v] * scale;
      for (let c = 0; c < 3; c++) lifted[v * 3 + c] = flat[v * 3 + c] + normal[c] * h;
    }
    const field = { ...rec, positions: lifted };
    const group = new THREE.Group();
    group.add(meshObject(field, displayColours(rec.rgb)));
    // Double-sided here: the field is looked at from above, and its dips from below.
    group.children[0].material.side = THREE.DoubleSide;
    group.add(edgesObject(field, f.wireframe));
    // The floor's outline at height 0, for scale.
    for (const poly of f.outline) {
      const pts = poly.map((v) => new THREE.Vector3(v[0], v[1], v[2]));
      const outline = new THREE.LineLoop(
        new THREE.BufferGeometry().setFromPoints(pts),
        new THREE.LineBasicMaterial({ color: 0x8a9099, toneMapped: false }),
      );
      group.add(outline);
    }
    this.setContent(group);
  }
}
