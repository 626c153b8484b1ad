// The blaze live view: decodes the server's frames (the layout is in
// host/src/view/frame.rs, whose `decode` mirrors `decodeFrame` here), draws
// spheres as ray-cast impostors and polyhedra as instanced flat-shaded
// meshes with WebGL2, mesh walls as edges and plane and box walls as
// translucent faces, picks a clicked particle from the frame and asks the
// server for its exact state, and sends steering commands as JSON.
'use strict';

const HEADER_BYTES = 104;
// Initial layers for the layer colouring: bands of ids, as the PNG
// renderer's `layer` colouring (host/src/io/render.rs) makes them.
const LAYERS = 6;
const HIDDEN_TYPE = 0xffff;
const HISTORY = 400;

// ---------- frame decoding ----------

function decodeFrame(buf) {
  const dv = new DataView(buf);
  if (buf.byteLength < HEADER_BYTES) throw new Error('short frame');
  const magic = String.fromCharCode(dv.getUint8(0), dv.getUint8(1), dv.getUint8(2), dv.getUint8(3));
  if (magic !== 'BLZ1') throw new Error('not a blaze frame');
  if (dv.getUint16(4, true) !== 2) throw new Error('frame version ' + dv.getUint16(4, true));
  const flags = dv.getUint16(6, true);
  const f3 = (at) => [dv.getFloat32(at, true), dv.getFloat32(at + 4, true), dv.getFloat32(at + 8, true)];
  const n = dv.getUint32(96, true);
  if (buf.byteLength !== HEADER_BYTES + 14 * n) throw new Error('frame length');
  const posAt = HEADER_BYTES, quatAt = posAt + 6 * n, typeAt = quatAt + 4 * n, speedAt = typeAt + 2 * n;
  return {
    step: Number(dv.getBigUint64(8, true)),
    time: dv.getFloat64(16, true),
    rate: dv.getFloat64(24, true),
    ke: dv.getFloat64(32, true),
    discharge: (flags & 1) ? { mass: dv.getFloat64(40, true), flowRate: dv.getFloat64(48, true) } : null,
    paused: (flags & 2) !== 0,
    lo: f3(56), hi: f3(68), gravity: f3(80),
    maxSpeed: dv.getFloat32(92, true),
    n,
    // Particle i is the particle of id stride * i (a decimated frame).
    stride: dv.getUint32(100, true),
    // Typed arrays read the platform's byte order: little-endian on every
    // browser that runs WebGL2.
    pos: new Uint16Array(buf, posAt, 3 * n),
    quat: new Int8Array(buf, quatAt, 4 * n),
    type: new Uint16Array(buf, typeAt, n),
    speed: new Uint16Array(buf, speedAt, n),
  };
}

// ---------- small matrix helpers (column-major, as GL wants) ----------

function perspective(fovy, aspect, near, far) {
  const f = 1 / Math.tan(fovy / 2), nf = 1 / (near - far);
  return new Float32Array([f / aspect, 0, 0, 0, 0, f, 0, 0, 0, 0, (far + near) * nf, -1, 0, 0, 2 * far * near * nf, 0]);
}
function sub3(a, b) { return [a[0] - b[0], a[1] - b[1], a[2] - b[2]]; }
function cross3(a, b) { return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]; }
function norm3(a) { const l = Math.hypot(a[0], a[1], a[2]) || 1; return [a[0] / l, a[1] / l, a[2] / l]; }
function dot3(a, b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
function lookAt(eye, at, up) {
  const z = norm3(sub3(eye, at)), x = norm3(cross3(up, z)), y = cross3(z, x);
  return new Float32Array([x[0], y[0], z[0], 0, x[1], y[1], z[1], 0, x[2], y[2], z[2], 0,
    -dot3(x, eye), -dot3(y, eye), -dot3(z, eye), 1]);
}

// ---------- shaders ----------

const COMMON = `#version 300 es
precision highp float;
uniform mat4 uView, uProj;
uniform vec3 uLo, uHi;
uniform highp sampler2D uTypes;   // per type: radius, shape, 0, 0
uniform int uColourMode;          // 0: type, 1: speed, 2: initial layer
uniform float uCount;             // the scene's particle count
const float LAYERS = ${LAYERS}.0;
uniform vec4 uClip;               // xyz: normal, w: offset; kept where dot(n, x) <= w
uniform float uClipOn;
vec3 palette(uint t) {
  const vec3 c[8] = vec3[8](vec3(0.90, 0.55, 0.20), vec3(0.30, 0.60, 0.90), vec3(0.45, 0.80, 0.40),
    vec3(0.85, 0.35, 0.45), vec3(0.70, 0.55, 0.90), vec3(0.90, 0.85, 0.35), vec3(0.40, 0.80, 0.80), vec3(0.75, 0.75, 0.75));
  return c[t % 8u];
}
vec3 ramp(float s) {   // a short blue-green-yellow-red ramp for speed
  s = clamp(s, 0.0, 1.0);
  return clamp(vec3(1.5 * s - 0.2, sin(3.14159 * s) * 0.9 + 0.1 * s, 1.0 - 1.6 * s), 0.0, 1.0);
}
vec3 particleColour(uint t, float s, uint id) {
  if (uColourMode == 1) return ramp(s);
  if (uColourMode == 2) return palette(uint(min(floor(float(id) / max(uCount, 1.0) * LAYERS), LAYERS - 1.0)));
  return palette(t);
}
bool clipped(vec3 x) { return uClipOn > 0.5 && dot(uClip.xyz, x) > uClip.w; }
`;

const SPHERE_VS = COMMON + `
layout(location = 0) in vec2 aCorner;
layout(location = 1) in vec3 aPos;     // normalized u16
layout(location = 3) in uint aType;
layout(location = 4) in float aSpeed;  // normalized u16
layout(location = 6) in uint aId;
out vec3 vCentre; out vec3 vRay; out float vRadius; out vec3 vColour;
void main() {
  vec3 world = uLo + aPos * (uHi - uLo);
  float r = texelFetch(uTypes, ivec2(int(aType), 0), 0).x;
  if (aType == 65535u || clipped(world)) { gl_Position = vec4(2.0, 2.0, 2.0, 1.0); return; }
  vec3 c = (uView * vec4(world, 1.0)).xyz;
  // The quad sits at the sphere's front and is wide enough for its
  // silhouette under perspective.
  float d = max(length(c), 1.001 * r);
  float grow = d / sqrt(max(d * d - r * r, 1e-20));
  vec3 q = c + normalize(-c) * r + vec3(aCorner * r * grow * 1.05, 0.0);
  vCentre = c; vRay = q; vRadius = r; vColour = particleColour(aType, aSpeed, aId);
  gl_Position = uProj * vec4(q, 1.0);
}`;

const SPHERE_FS = `#version 300 es
precision highp float;
uniform mat4 uProj;
in vec3 vCentre; in vec3 vRay; in float vRadius; in vec3 vColour;
out vec4 outColour;
void main() {
  vec3 dir = normalize(vRay);
  float b = dot(dir, vCentre);
  float disc = b * b - (dot(vCentre, vCentre) - vRadius * vRadius);
  if (disc < 0.0) discard;
  float t = b - sqrt(disc);
  vec3 hit = dir * t;
  vec3 n = (hit - vCentre) / vRadius;
  float light = 0.25 + 0.75 * max(dot(n, normalize(vec3(0.3, 0.5, 1.0))), 0.0);
  outColour = vec4(vColour * light, 1.0);
  vec4 clip = uProj * vec4(hit, 1.0);
  gl_FragDepth = 0.5 * clip.z / clip.w + 0.5;
}`;

const POLY_VS = COMMON + `
layout(location = 0) in vec3 aVertex;
layout(location = 5) in vec3 aNormal;
layout(location = 1) in vec3 aPos;
layout(location = 2) in vec4 aQuat;    // normalized i8: w, x, y, z
layout(location = 3) in uint aType;
layout(location = 4) in float aSpeed;
layout(location = 6) in uint aId;
out vec3 vNormal; out vec3 vColour;
vec3 rotate(vec4 q, vec3 v) {
  vec3 u = q.yzw;
  return v + 2.0 * cross(u, cross(u, v) + q.x * v);
}
void main() {
  vec3 world = uLo + aPos * (uHi - uLo);
  if (aType == 65535u || clipped(world)) { gl_Position = vec4(2.0, 2.0, 2.0, 1.0); return; }
  vec4 q = normalize(aQuat);
  vec3 x = world + rotate(q, aVertex);
  vNormal = mat3(uView) * rotate(q, aNormal);
  vColour = particleColour(aType, aSpeed, aId);
  gl_Position = uProj * uView * vec4(x, 1.0);
}`;

const POLY_FS = `#version 300 es
precision highp float;
in vec3 vNormal; in vec3 vColour;
out vec4 outColour;
void main() {
  float light = 0.25 + 0.75 * abs(dot(normalize(vNormal), normalize(vec3(0.3, 0.5, 1.0))));
  outColour = vec4(vColour * light, 1.0);
}`;

const LINE_VS = `#version 300 es
uniform mat4 uView, uProj;
layout(location = 0) in vec3 aVertex;
layout(location = 1) in float aGate;
out float vGate;
void main() { vGate = aGate; gl_Position = uProj * uView * vec4(aVertex, 1.0); }`;

const LINE_FS = `#version 300 es
precision mediump float;
in float vGate;
out vec4 outColour;
void main() { outColour = vGate > 0.5 ? vec4(1.0, 0.6, 0.2, 1.0) : vec4(0.55, 0.6, 0.65, 1.0); }`;

// Plane and box walls: translucent faces, drawn only from the side the
// particles are on, so the near faces of a box never hide its inside.
const WALL_RGBA = [0.35, 0.55, 0.75, 0.35];
const WALL_VS = `#version 300 es
uniform mat4 uView, uProj;
uniform vec3 uEye;
layout(location = 0) in vec3 aVertex;
layout(location = 1) in vec3 aNormal;
void main() {
  if (dot(aNormal, uEye - aVertex) <= 0.0) { gl_Position = vec4(2.0, 2.0, 2.0, 1.0); return; }
  gl_Position = uProj * uView * vec4(aVertex, 1.0);
}`;

const WALL_FS = `#version 300 es
precision mediump float;
uniform vec4 uColour;
out vec4 outColour;
void main() { outColour = uColour; }`;

// ---------- GL setup ----------

const canvas = document.getElementById('gl');
const gl = canvas.getContext('webgl2', { antialias: true, preserveDrawingBuffer: true });
const statusEl = document.getElementById('status');

function say(text, isError) {
  statusEl.textContent = text;
  statusEl.className = isError ? 'error' : '';
}

function program(vs, fs) {
  const p = gl.createProgram();
  for (const [kind, src] of [[gl.VERTEX_SHADER, vs], [gl.FRAGMENT_SHADER, fs]]) {
    const s = gl.createShader(kind);
    gl.shaderSource(s, src);
    gl.compileShader(s);
    if (!gl.getShaderParameter(s, gl.COMPILE_STATUS)) throw new Error(gl.getShaderInfoLog(s));
    gl.attachShader(p, s);
  }
  gl.linkProgram(p);
  if (!gl.getProgramParameter(p, gl.LINK_STATUS)) throw new Error(gl.getProgramInfoLog(p));
  const u = {};
  const count = gl.getProgramParameter(p, gl.ACTIVE_UNIFORMS);
  for (let i = 0; i < count; i++) {
    const name = gl.getActiveUniform(p, i).name;
    u[name] = gl.getUniformLocation(p, name);
  }
  // A uniform the compiler dropped has no location; GL ignores null.
  return { p, u: new Proxy(u, { get: (o, k) => o[k] ?? null }) };
}

const state = {
  scene: null, frame: null, groups: [], typeTex: null, lines: null,
  cam: { yaw: -0.6, pitch: 0.45, dist: 1, target: [0, 0, 0] },
  colourMode: 0, framesReceived: 0, history: [], dirty: true,
  // A frame came that is not drawn yet: the server waits for 'drawn'.
  undrawn: false,
};
// For tests and the console: what the page has received and drawn.
window.blazeView = state;

let progs = null;
if (!gl) {
  say('this browser has no WebGL2', true);
} else {
  try {
    progs = {
      sphere: program(SPHERE_VS, SPHERE_FS), poly: program(POLY_VS, POLY_FS),
      line: program(LINE_VS, LINE_FS), wall: program(WALL_VS, WALL_FS),
    };
  } catch (e) {
    say('shader: ' + e.message, true);
  }
}

// One group per shape (0: spheres): a VAO with its mesh and its own
// instance buffers, refilled from every frame.
function makeGroup(shapeIndex, mesh) {
  const vao = gl.createVertexArray();
  gl.bindVertexArray(vao);
  const meshBuf = gl.createBuffer();
  gl.bindBuffer(gl.ARRAY_BUFFER, meshBuf);
  gl.bufferData(gl.ARRAY_BUFFER, mesh.data, gl.STATIC_DRAW);
  if (shapeIndex === 0) {
    gl.enableVertexAttribArray(0);
    gl.vertexAttribPointer(0, 2, gl.FLOAT, false, 0, 0);
  } else {
    gl.enableVertexAttribArray(0);
    gl.vertexAttribPointer(0, 3, gl.FLOAT, false, 24, 0);
    gl.enableVertexAttribArray(5);
    gl.vertexAttribPointer(5, 3, gl.FLOAT, false, 24, 12);
  }
  const inst = (loc, size, type, normalized, integer) => {
    const b = gl.createBuffer();
    gl.bindBuffer(gl.ARRAY_BUFFER, b);
    gl.enableVertexAttribArray(loc);
    if (integer) gl.vertexAttribIPointer(loc, size, type, 0, 0);
    else gl.vertexAttribPointer(loc, size, type, normalized, 0, 0);
    gl.vertexAttribDivisor(loc, 1);
    return b;
  };
  const g = {
    shapeIndex, vao, vertexCount: mesh.count, count: 0,
    pos: inst(1, 3, gl.UNSIGNED_SHORT, true, false),
    quat: inst(2, 4, gl.BYTE, true, false),
    type: inst(3, 1, gl.UNSIGNED_SHORT, false, true),
    speed: inst(4, 1, gl.UNSIGNED_SHORT, true, false),
    id: inst(6, 1, gl.UNSIGNED_INT, false, true),
  };
  gl.bindVertexArray(null);
  return g;
}

// A polyhedron's faces fanned into triangles, each vertex with its face's
// normal (flat shading).
function shapeMesh(shape) {
  const v = shape.vertices, out = [];
  for (const face of shape.faces) {
    const p = (k) => [v[3 * face[k]], v[3 * face[k] + 1], v[3 * face[k] + 2]];
    const n = norm3(cross3(sub3(p(1), p(0)), sub3(p(2), p(0))));
    for (let k = 1; k + 1 < face.length; k++) {
      for (const idx of [0, k, k + 1]) out.push(...p(idx), ...n);
    }
  }
  return { data: new Float32Array(out), count: out.length / 6 };
}

function setupScene(scene) {
  state.scene = scene;
  document.getElementById('title').textContent = 'blaze: ' + (scene.name || 'scene');
  const [lo, hi] = scene.domain;
  state.cam.target = [0, 1, 2].map((a) => 0.5 * (lo[a] + hi[a]));
  state.cam.dist = 1.6 * Math.hypot(hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]);
  if (!progs) return;
  // The type table as a texture: one texel per type.
  const nt = Math.max(scene.types.length, 1);
  const texels = new Float32Array(4 * nt);
  scene.types.forEach((t, i) => { texels[4 * i] = t.radius; texels[4 * i + 1] = t.shape; });
  state.typeTex = gl.createTexture();
  gl.bindTexture(gl.TEXTURE_2D, state.typeTex);
  gl.texImage2D(gl.TEXTURE_2D, 0, gl.RGBA32F, nt, 1, 0, gl.RGBA, gl.FLOAT, texels);
  gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MIN_FILTER, gl.NEAREST);
  gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MAG_FILTER, gl.NEAREST);
  const quad = { data: new Float32Array([-1, -1, 1, -1, -1, 1, 1, 1]), count: 4 };
  state.groups = [makeGroup(0, quad)].concat(scene.shapes.map((s, k) => makeGroup(k + 1, shapeMesh(s))));
  setupLines(scene.meshes, scene.planes || []);
  setupWalls(scene.planes || []);
  state.dirty = true;
}

// Plane and box walls' faces, fanned into triangles, each vertex with its
// wall's inner normal.
function setupWalls(planes) {
  const out = [];
  for (const w of planes) {
    const c = w.polygon, corner = (k) => [c[3 * k], c[3 * k + 1], c[3 * k + 2]];
    for (let k = 1; k + 1 < c.length / 3; k++) {
      for (const idx of [0, k, k + 1]) out.push(...corner(idx), ...w.normal);
    }
  }
  const vao = gl.createVertexArray();
  gl.bindVertexArray(vao);
  gl.bindBuffer(gl.ARRAY_BUFFER, gl.createBuffer());
  gl.bufferData(gl.ARRAY_BUFFER, new Float32Array(out), gl.STATIC_DRAW);
  gl.enableVertexAttribArray(0);
  gl.vertexAttribPointer(0, 3, gl.FLOAT, false, 24, 0);
  gl.enableVertexAttribArray(1);
  gl.vertexAttribPointer(1, 3, gl.FLOAT, false, 24, 12);
  gl.bindVertexArray(null);
  state.walls = { vao, count: out.length / 6 };
}

// Mesh walls as their triangles' edges, gates in orange; plane and box
// walls as their polygons' outlines.
function setupLines(meshes, planes) {
  const pts = [];
  for (const w of planes) {
    const c = w.polygon, m = c.length / 3;
    for (let k = 0; k < m; k++) {
      const j = (k + 1) % m;
      pts.push(c[3 * k], c[3 * k + 1], c[3 * k + 2], 0, c[3 * j], c[3 * j + 1], c[3 * j + 2], 0);
    }
  }
  for (const m of meshes) {
    const t = m.triangles, g = m.gate ? 1 : 0;
    for (let i = 0; i + 8 < t.length; i += 9) {
      for (const [a, b] of [[0, 3], [3, 6], [6, 0]]) {
        pts.push(t[i + a], t[i + a + 1], t[i + a + 2], g, t[i + b], t[i + b + 1], t[i + b + 2], g);
      }
    }
  }
  const vao = gl.createVertexArray();
  gl.bindVertexArray(vao);
  const b = gl.createBuffer();
  gl.bindBuffer(gl.ARRAY_BUFFER, b);
  gl.bufferData(gl.ARRAY_BUFFER, new Float32Array(pts), gl.STATIC_DRAW);
  gl.enableVertexAttribArray(0);
  gl.vertexAttribPointer(0, 3, gl.FLOAT, false, 16, 0);
  gl.enableVertexAttribArray(1);
  gl.vertexAttribPointer(1, 1, gl.FLOAT, false, 16, 12);
  gl.bindVertexArray(null);
  state.lines = { vao, count: pts.length / 4 };
}

// Sorts a frame's particles into the shape groups and uploads them.
function uploadFrame(f) {
  const types = state.scene.types, groups = state.groups;
  const shapeOf = (t) => (t < types.length ? types[t].shape : 0);
  if (groups.length === 1) {
    fill(groups[0], f.pos, f.quat, f.type, f.speed, frameIds(f), f.n);
    return;
  }
  const counts = new Uint32Array(groups.length);
  for (let i = 0; i < f.n; i++) if (f.type[i] !== HIDDEN_TYPE) counts[shapeOf(f.type[i])]++;
  const arrays = groups.map((_, k) => ({
    pos: new Uint16Array(3 * counts[k]), quat: new Int8Array(4 * counts[k]),
    type: new Uint16Array(counts[k]), speed: new Uint16Array(counts[k]), id: new Uint32Array(counts[k]), n: 0,
  }));
  for (let i = 0; i < f.n; i++) {
    const t = f.type[i];
    if (t === HIDDEN_TYPE) continue;
    const a = arrays[shapeOf(t)], j = a.n++;
    a.pos[3 * j] = f.pos[3 * i]; a.pos[3 * j + 1] = f.pos[3 * i + 1]; a.pos[3 * j + 2] = f.pos[3 * i + 2];
    for (let c = 0; c < 4; c++) a.quat[4 * j + c] = f.quat[4 * i + c];
    a.type[j] = t; a.speed[j] = f.speed[i]; a.id[j] = i * f.stride;
  }
  groups.forEach((g, k) => fill(g, arrays[k].pos, arrays[k].quat, arrays[k].type, arrays[k].speed, arrays[k].id, arrays[k].n));
}

// The ids of a frame's particles, kept while the count and stride stay.
let idCache = new Uint32Array(0), idStride = 0;
function frameIds(f) {
  if (idCache.length !== f.n || idStride !== f.stride) {
    idCache = new Uint32Array(f.n);
    for (let i = 0; i < f.n; i++) idCache[i] = i * f.stride;
    idStride = f.stride;
  }
  return idCache;
}

function fill(g, pos, quat, type, speed, id, n) {
  for (const [buf, data] of [[g.pos, pos], [g.quat, quat], [g.type, type], [g.speed, speed], [g.id, id]]) {
    gl.bindBuffer(gl.ARRAY_BUFFER, buf);
    gl.bufferData(gl.ARRAY_BUFFER, data, gl.DYNAMIC_DRAW);
  }
  g.count = n;
}

// ---------- drawing ----------

function camera() {
  const c = state.cam, cp = Math.cos(c.pitch);
  const eye = [c.target[0] + c.dist * cp * Math.cos(c.yaw), c.target[1] + c.dist * cp * Math.sin(c.yaw), c.target[2] + c.dist * Math.sin(c.pitch)];
  const aspect = canvas.width / Math.max(canvas.height, 1);
  return { view: lookAt(eye, c.target, [0, 0, 1]), proj: perspective(0.8, aspect, c.dist * 0.01, c.dist * 10), eye };
}

function clipPlane() {
  const axis = +document.getElementById('clipaxis').value, s = +document.getElementById('clippos').value;
  const [lo, hi] = state.scene.domain, n = [0, 0, 0];
  n[axis] = 1;
  return [n[0], n[1], n[2], lo[axis] + s * (hi[axis] - lo[axis])];
}

function draw() {
  const dpr = window.devicePixelRatio || 1;
  const w = Math.round(canvas.clientWidth * dpr), h = Math.round(canvas.clientHeight * dpr);
  if (canvas.width !== w || canvas.height !== h) { canvas.width = w; canvas.height = h; }
  gl.viewport(0, 0, w, h);
  gl.clearColor(0.08, 0.09, 0.11, 1);
  gl.clear(gl.COLOR_BUFFER_BIT | gl.DEPTH_BUFFER_BIT);
  if (!state.scene || !progs) return;
  gl.enable(gl.DEPTH_TEST);
  const cam = camera(), f = state.frame;
  const clipOn = document.getElementById('clip').checked ? 1 : 0, plane = clipPlane();
  if (state.lines && state.lines.count) {
    const pr = progs.line;
    gl.useProgram(pr.p);
    gl.uniformMatrix4fv(pr.u.uView, false, cam.view);
    gl.uniformMatrix4fv(pr.u.uProj, false, cam.proj);
    gl.bindVertexArray(state.lines.vao);
    gl.drawArrays(gl.LINES, 0, state.lines.count);
  }
  if (!f) { drawWalls(cam); return; }
  for (const g of state.groups) {
    if (!g.count) continue;
    const pr = g.shapeIndex === 0 ? progs.sphere : progs.poly;
    gl.useProgram(pr.p);
    gl.uniformMatrix4fv(pr.u.uView, false, cam.view);
    gl.uniformMatrix4fv(pr.u.uProj, false, cam.proj);
    gl.uniform3fv(pr.u.uLo, f.lo);
    gl.uniform3fv(pr.u.uHi, f.hi);
    gl.uniform1i(pr.u.uColourMode, state.colourMode);
    gl.uniform1f(pr.u.uCount, state.scene.n_particles);
    gl.uniform4fv(pr.u.uClip, plane);
    gl.uniform1f(pr.u.uClipOn, clipOn);
    gl.activeTexture(gl.TEXTURE0);
    gl.bindTexture(gl.TEXTURE_2D, state.typeTex);
    gl.uniform1i(pr.u.uTypes, 0);
    gl.bindVertexArray(g.vao);
    if (g.shapeIndex === 0) gl.drawArraysInstanced(gl.TRIANGLE_STRIP, 0, 4, g.count);
    else gl.drawArraysInstanced(gl.TRIANGLES, 0, g.vertexCount, g.count);
  }
  drawWalls(cam);
  gl.bindVertexArray(null);
}

// Last, blended over what is behind them, writing no depth.
function drawWalls(cam) {
  if (!state.walls || !state.walls.count) return;
  const pr = progs.wall;
  gl.useProgram(pr.p);
  gl.uniformMatrix4fv(pr.u.uView, false, cam.view);
  gl.uniformMatrix4fv(pr.u.uProj, false, cam.proj);
  gl.uniform3fv(pr.u.uEye, cam.eye);
  gl.uniform4fv(pr.u.uColour, WALL_RGBA);
  gl.enable(gl.BLEND);
  // The canvas stays opaque: the page would show through a lower alpha.
  gl.blendFuncSeparate(gl.SRC_ALPHA, gl.ONE_MINUS_SRC_ALPHA, gl.ZERO, gl.ONE);
  gl.depthMask(false);
  gl.bindVertexArray(state.walls.vao);
  gl.drawArrays(gl.TRIANGLES, 0, state.walls.count);
  gl.depthMask(true);
  gl.disable(gl.BLEND);
}

function loop() {
  if (state.dirty) {
    try { draw(); } finally {
      state.dirty = false;
      // The server sends the next frame once this one is drawn.
      if (state.undrawn) { state.undrawn = false; send({ type: 'drawn', step: state.frame.step }); }
    }
  }
  requestAnimationFrame(loop);
}

// ---------- readout and chart ----------

function fmt(x) {
  if (!isFinite(x)) return String(x);
  const a = Math.abs(x);
  return a !== 0 && (a < 1e-3 || a >= 1e5) ? x.toExponential(3) : x.toPrecision(4);
}

function showReadout(f) {
  const shown = f.n - f.type.filter((t) => t === HIDDEN_TYPE).length;
  const lines = [
    'step   ' + f.step + (f.paused ? '  (paused)' : ''),
    'time   ' + fmt(f.time) + ' s',
    'rate   ' + fmt(f.rate) + ' particle-steps/s',
    'KE     ' + fmt(f.ke) + ' J',
    'shown  ' + shown + ' of ' + f.n + (f.stride > 1 ? ' (every ' + f.stride + 'th: link behind)' : ''),
    'g      ' + f.gravity.map(fmt).join(', '),
  ];
  if (f.discharge) lines.push('out    ' + fmt(f.discharge.mass) + ' kg, ' + fmt(f.discharge.flowRate) + ' kg/s');
  document.getElementById('readout').textContent = lines.join('\n');
}

function drawChart() {
  const c = document.getElementById('chart'), x = c.getContext('2d'), h = state.history;
  x.clearRect(0, 0, c.width, c.height);
  x.fillStyle = '#aab';
  x.font = '11px sans-serif';
  x.fillText('kinetic energy' + (h.some((p) => p.mass !== null) ? ' / discharged mass' : ''), 8, 14);
  if (h.length < 2) return;
  const t0 = h[0].time, t1 = h[h.length - 1].time || t0 + 1;
  const series = [['ke', '#f0a040'], ['mass', '#60b0f0']];
  for (const [key, colour] of series) {
    const vals = h.map((p) => p[key]).filter((v) => v !== null);
    if (vals.length < 2) continue;
    const max = Math.max(...vals) || 1;
    x.strokeStyle = colour;
    x.beginPath();
    h.forEach((p, i) => {
      if (p[key] === null) return;
      const px = 8 + (c.width - 16) * ((p.time - t0) / ((t1 - t0) || 1));
      const py = c.height - 8 - (c.height - 30) * (p[key] / max);
      if (i === 0) x.moveTo(px, py); else x.lineTo(px, py);
    });
    x.stroke();
    x.fillStyle = colour;
    x.fillText('max ' + fmt(max), c.width - 80, key === 'ke' ? 14 : 26);
  }
}

function onFrame(buf) {
  let f;
  try { f = decodeFrame(buf); } catch (e) { say('frame: ' + e.message, true); return; }
  state.frame = f;
  state.framesReceived++;
  // The tilt inputs start at the run's own gravity.
  if (state.framesReceived === 1) ['gx', 'gy', 'gz'].forEach((id, k) => { document.getElementById(id).value = String(+f.gravity[k].toFixed(4)); });
  document.body.dataset.frames = String(state.framesReceived);
  document.body.dataset.step = String(f.step);
  if (state.scene && progs) uploadFrame(f);
  const last = state.history[state.history.length - 1];
  if (!last || f.step !== last.step) {
    state.history.push({ step: f.step, time: f.time, ke: f.ke, mass: f.discharge ? f.discharge.mass : null });
    if (state.history.length > HISTORY) state.history.shift();
  }
  showReadout(f);
  drawChart();
  state.dirty = true;
  state.undrawn = true;
}

// ---------- the stream ----------

const token = new URLSearchParams(location.search).get('token');
let ws = null;

function connect() {
  const url = (location.protocol === 'https:' ? 'wss://' : 'ws://') + location.host + '/stream' + (token ? '?token=' + encodeURIComponent(token) : '');
  ws = new WebSocket(url);
  ws.binaryType = 'arraybuffer';
  ws.onopen = () => say('connected');
  ws.onclose = () => { say('disconnected; retrying', true); setTimeout(connect, 2000); };
  ws.onmessage = (ev) => {
    if (typeof ev.data !== 'string') { onFrame(ev.data); return; }
    const m = JSON.parse(ev.data);
    if (m.type === 'hello') setupScene(m.scene);
    else if (m.type === 'particle') showParticle(m);
    else if (m.type === 'ack') { if (m.command.type !== 'inspect') say('done: ' + m.command.type); }
    else if (m.type === 'error') say(m.message, true);
  };
}

function send(cmd) {
  if (ws && ws.readyState === WebSocket.OPEN) ws.send(JSON.stringify(cmd));
  else say('not connected', true);
}

// ---------- controls ----------

const on = (id, ev, fn) => document.getElementById(id).addEventListener(ev, fn);
on('pause', 'click', () => send({ type: 'pause' }));
on('resume', 'click', () => send({ type: 'resume' }));
on('step', 'click', () => send({ type: 'step', steps: 1 }));
on('setmax', 'click', () => send({ type: 'max_steps_per_frame', steps: Math.max(0, Math.round(+document.getElementById('maxsteps').value)) }));
on('gate', 'click', () => send({ type: 'open_gate' }));
on('snapshot', 'click', () => send({ type: 'save_snapshot' }));
on('tilt', 'click', () => send({ type: 'gravity', g: ['gx', 'gy', 'gz'].map((id) => +document.getElementById(id).value) }));
on('png', 'click', () => {
  send({ type: 'save_png' });
  const a = document.createElement('a');
  a.download = 'blaze-view-' + (state.frame ? state.frame.step : 0) + '.png';
  a.href = canvas.toDataURL('image/png');
  a.click();
});
on('colour', 'change', (e) => { state.colourMode = +e.target.value; state.dirty = true; });
for (const id of ['clip', 'clipaxis', 'clippos']) on(id, 'input', () => { state.dirty = true; });

// ---------- picking ----------

// The particle under a pixel: the nearest whose bounding sphere the
// pixel's ray meets, among those drawn (not hidden, not clipped); its id,
// or -1. The frame's positions are quantized, so the state shown comes
// from the server, not from here.
function pickAt(clientX, clientY) {
  const f = state.frame, scene = state.scene;
  if (!f || !scene) return -1;
  const cam = camera(), v = cam.view, rect = canvas.getBoundingClientRect();
  const nx = 2 * (clientX - rect.left) / rect.width - 1, ny = 1 - 2 * (clientY - rect.top) / rect.height;
  const t = Math.tan(0.4), aspect = rect.width / Math.max(rect.height, 1);
  const dir = norm3([0, 1, 2].map((a) => nx * t * aspect * v[4 * a] + ny * t * v[4 * a + 1] - v[4 * a + 2]));
  const clipOn = document.getElementById('clip').checked, plane = clipPlane();
  let best = Infinity, bestId = -1;
  for (let i = 0; i < f.n; i++) {
    const ty = f.type[i];
    if (ty === HIDDEN_TYPE || ty >= scene.types.length) continue;
    const x = [0, 1, 2].map((a) => f.lo[a] + f.pos[3 * i + a] / 65535 * (f.hi[a] - f.lo[a]));
    if (clipOn && dot3(plane, x) > plane[3]) continue;
    const r = scene.types[ty].radius, oc = sub3(x, cam.eye);
    const b = dot3(oc, dir), disc = b * b - (dot3(oc, oc) - r * r);
    if (disc < 0) continue;
    const hit = b - Math.sqrt(disc);
    if (hit > 0 && hit < best) { best = hit; bestId = i * f.stride; }
  }
  return bestId;
}

function fmt6(x) { return Number.isFinite(x) ? x.toPrecision(6) : String(x); }

function showParticle(m) {
  const el = document.getElementById('inspect'), ty = state.scene && state.scene.types[m.ptype];
  const vec = (a) => a.map(fmt6).join(' ');
  el.textContent = [
    'particle ' + m.id + '  ' + (ty ? ty.name : '?') + ' (type ' + m.ptype + ')' + (m.removed ? ' removed' : ''),
    'step    ' + m.step,
    'pos     ' + vec(m.pos) + ' m',
    'vel     ' + vec(m.vel) + ' m/s',
    'speed   ' + fmt6(m.speed) + ' m/s',
    'angvel  ' + vec(m.angvel) + ' rad/s',
  ].join('\n');
  el.dataset.id = String(m.id);
  el.style.display = 'block';
}

// Orbit with the left button, pan with the right one or shift, zoom with the wheel.
let drag = null;
canvas.addEventListener('contextmenu', (e) => e.preventDefault());
let downAt = null;
canvas.addEventListener('mousedown', (e) => {
  drag = { x: e.clientX, y: e.clientY, pan: e.button === 2 || e.shiftKey };
  downAt = [e.clientX, e.clientY];
});
// A click that did not orbit picks a particle.
canvas.addEventListener('click', (e) => {
  if (!downAt || Math.hypot(e.clientX - downAt[0], e.clientY - downAt[1]) > 4) return;
  const id = pickAt(e.clientX, e.clientY);
  if (id >= 0) send({ type: 'inspect', id });
});
window.addEventListener('mouseup', () => { drag = null; });
window.addEventListener('mousemove', (e) => {
  if (!drag) return;
  const dx = e.clientX - drag.x, dy = e.clientY - drag.y, c = state.cam;
  drag.x = e.clientX; drag.y = e.clientY;
  if (drag.pan) {
    const cam = camera(), v = cam.view, k = c.dist / canvas.clientHeight;
    const right = [v[0], v[4], v[8]], up = [v[1], v[5], v[9]];
    for (let a = 0; a < 3; a++) c.target[a] += (-dx * right[a] + dy * up[a]) * k;
  } else {
    c.yaw -= dx * 0.008;
    c.pitch = Math.max(-1.55, Math.min(1.55, c.pitch + dy * 0.008));
  }
  state.dirty = true;
});
canvas.addEventListener('wheel', (e) => { e.preventDefault(); state.cam.dist *= Math.exp(e.deltaY * 0.001); state.dirty = true; }, { passive: false });
window.addEventListener('resize', () => { state.dirty = true; });

connect();
requestAnimationFrame(loop);
