// Lagrange triangle elements of degree 0..3, in femrad's local node order
// (docs/mesh.md, engine/src/basis.cpp): the three vertices, the edge nodes, the
// interior node. Each node is a barycentric multi-index (i, j, l); its shape function is
//
//   N_(i,j,l)(L) = P_i(L1) · P_j(L2) · P_l(L3),   P_m(t) = Π_{a<m} (p t − a) / (a + 1),
//
// which is 1 at the node (i, j, l)/p and 0 at every other lattice node. Degree 0 has one
// node, the centroid, and N = 1. This module has no dependencies, so Node can import it.

export const MAX_DEGREE = 3;

export const LATTICE = [
  [[0, 0, 0]],
  [[1, 0, 0], [0, 1, 0], [0, 0, 1]],
  [[2, 0, 0], [0, 2, 0], [0, 0, 2], [1, 1, 0], [1, 0, 1], [0, 1, 1]],
  [
    [3, 0, 0], [0, 3, 0], [0, 0, 3],
    [2, 1, 0], [2, 0, 1], [1, 2, 0], [1, 0, 2], [0, 2, 1], [0, 1, 2],
    [1, 1, 1],
  ],
];

export function nodesPerElement(p) {
  return ((p + 1) * (p + 2)) / 2;
}

function checkDegree(p) {
  if (!Number.isInteger(p) || p < 0 || p > MAX_DEGREE) {
    throw new RangeError(`degree ${p} is not in [0, ${MAX_DEGREE}]`);
  }
}

// P_0(t) .. P_p(t) into out[0..p].
function univariate(p, t, out) {
  out[0] = 1;
  for (let m = 1; m <= p; m++) out[m] = (out[m - 1] * (p * t - (m - 1))) / m;
}

// The barycentric coordinates of local node k of a degree-p element.
export function nodeBarycentric(p, k) {
  checkDegree(p);
  if (p === 0) return [1 / 3, 1 / 3, 1 / 3];
  const [i, j, l] = LATTICE[p][k];
  return [i / p, j / p, l / p];
}

// Shape functions of degree p at barycentric (L1, L2, L3), written into out (length
// nodesPerElement(p)); returns out. L1 belongs to vertex 0, L2 to vertex 1, L3 to 2.
export function shapeFunctions(p, L1, L2, L3, out = new Float64Array(nodesPerElement(p))) {
  checkDegree(p);
  const P1 = [0, 0, 0, 0];
  const P2 = [0, 0, 0, 0];
  const P3 = [0, 0, 0, 0];
  univariate(p, L1, P1);
  univariate(p, L2, P2);
  univariate(p, L3, P3);
  const nodes = LATTICE[p];
  for (let k = 0; k < nodes.length; k++) {
    const [i, j, l] = nodes[k];
    out[k] = P1[i] * P2[j] * P3[l];
  }
  return out;
}

// The sub-triangulation of the reference triangle into k × k congruent triangles.
// Sub-vertex (a, b), 0 ≤ a + b ≤ k, has barycentric (1 − a/k − b/k, a/k, b/k): a runs
// from vertex 0 towards vertex 1, b towards vertex 2. Triangles keep the element's
// counter-clockwise orientation.
export function subdivision(k) {
  if (!Number.isInteger(k) || k < 1) throw new RangeError(`subdivision ${k} is not ≥ 1`);
  const bary = [];
  const index = [];
  const id = (a, b) => {
    // Row a holds k + 1 − a vertices; rows before it hold Σ (k + 1 − r).
    return a * (k + 1) - (a * (a - 1)) / 2 + b;
  };
  for (let a = 0; a <= k; a++) {
    for (let b = 0; a + b <= k; b++) bary.push([1 - (a + b) / k, a / k, b / k]);
  }
  for (let a = 0; a < k; a++) {
    for (let b = 0; a + b < k; b++) {
      index.push(id(a, b), id(a + 1, b), id(a, b + 1));
      if (a + b < k - 1) index.push(id(a + 1, b), id(a + 1, b + 1), id(a, b + 1));
    }
  }
  return { bary, index };
}

// The shape-function table of a degree-p element at the sub-vertices of a k-subdivision:
// row v holds N_0..N_{n−1} at sub-vertex v. Reconstruction at sub-vertex v is then
// B̃ = Σ_i table[v][i] B_{nodes[i]}.
export function shapeTable(p, k) {
  const { bary, index } = subdivision(k);
  const n = nodesPerElement(p);
  const table = new Float64Array(bary.length * n);
  const row = new Float64Array(n);
  bary.forEach(([L1, L2, L3], v) => {
    shapeFunctions(p, L1, L2, L3, row);
    table.set(row, v * n);
  });
  return { bary, index, table, nodes: n };
}

// Subdivision used to draw a degree-p element: k = 2p (at least 2, 1 for constants),
// lowered when the mesh is large so that the drawing stays below maxTriangles.
export function subdivisionFor(p, elements, maxTriangles = 2_000_000) {
  if (p === 0) return 1;
  let k = Math.max(2, 2 * p);
  while (k > 1 && elements * k * k > maxTriangles) k--;
  return k;
}

// Rec. 709 / sRGB luminance of a linear RGB triple.
export function luminance(r, g, b) {
  return 0.2126 * r + 0.7152 * g + 0.0722 * b;
}

// An adaptive job's indicator per element (result.adaptive.indicator, η_T = the residual's
// √∫_T r² dA) as a density η_T / √area_T, so that a small element and a large one with the
// same residual look the same, and its log10 scaled to [0, 1] over the range of the
// elements' values from the 5th percentile to the largest (elements below it show 0).
// Returns null when the result has no indicator for every element.
export function indicatorScale(result) {
  const eta = result.adaptive?.indicator;
  const verts = result.elements?.vertices;
  if (!eta || !verts || eta.length !== verts.length || eta.length === 0) return null;
  const density = eta.map((x, e) => {
    const [a, b, c] = verts[e];
    const u = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
    const v = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
    const area =
      0.5 * Math.hypot(u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]);
    return Number.isFinite(x) && x > 0 && area > 0 ? Math.log10(x / Math.sqrt(area)) : -Infinity;
  });
  const finite = density.filter(Number.isFinite).sort((x, y) => x - y);
  if (finite.length === 0) return null;
  const lo = finite[Math.floor(0.05 * (finite.length - 1))];
  const hi = finite[finite.length - 1];
  const span = hi > lo ? hi - lo : 1;
  return {
    lo,
    hi,
    value: density.map((d) => (Number.isFinite(d) ? Math.min(1, Math.max(0, (d - lo) / span)) : 0)),
  };
}

// A false-colour ramp for t in [0, 1]: dark blue, through teal and green, to yellow
// (linear RGB, monotone in luminance so that it reads in grey too).
export function falseColour(t) {
  const stops = [
    [0.0, [0.02, 0.02, 0.2]],
    [0.35, [0.0, 0.25, 0.45]],
    [0.65, [0.1, 0.6, 0.25]],
    [1.0, [1.0, 0.9, 0.1]],
  ];
  const x = Math.min(1, Math.max(0, Number.isFinite(t) ? t : 0));
  for (let i = 1; i < stops.length; i++) {
    const [t1, c1] = stops[i];
    const [t0, c0] = stops[i - 1];
    if (x <= t1) {
      const w = (x - t0) / (t1 - t0);
      return c0.map((c, k) => c + w * (c1[k] - c));
    }
  }
  return stops[stops.length - 1][1];
}
