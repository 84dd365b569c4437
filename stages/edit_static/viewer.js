// A small WebGL2 mesh viewer for dde-edit: flat-shaded triangles coloured by kind
// (scan, filled hole, extension), their edges drawn from barycentric coordinates, an
// orbit camera (drag to turn, wheel to zoom).  No dependency; written for this project.

const VERT = `#version 300 es
in vec3 pos; in vec3 nrm; in vec3 col; in vec3 bary;
uniform mat4 mvp; uniform mat4 view;
out vec3 vN; out vec3 vC; out vec3 vB;
void main() { vN = mat3(view) * nrm; vC = col; vB = bary; gl_Position = mvp * vec4(pos, 1.0); }`;

const FRAG = `#version 300 es
precision highp float;
in vec3 vN; in vec3 vC; in vec3 vB; out vec4 frag;
void main() {
  float l = 0.25 + 0.75 * abs(normalize(vN).z);          // a headlight, both sides lit
  vec3 d = fwidth(vB); vec3 a = smoothstep(vec3(0.0), 1.2 * d, vB);
  float edge = 1.0 - min(min(a.x, a.y), a.z);            // 1 on a triangle's edge
  frag = vec4(mix(vC * l, vC * l * 0.55, edge * 0.8), 1.0);
}`;

const COLOURS = [[0.72, 0.72, 0.72], [0.56, 0.82, 0.56], [0.44, 0.61, 1.0]];

function compile(gl, type, src) {
  const s = gl.createShader(type);
  gl.shaderSource(s, src); gl.compileShader(s);
  if (!gl.getShaderParameter(s, gl.COMPILE_STATUS)) throw new Error(gl.getShaderInfoLog(s));
  return s;
}

function perspective(fovy, aspect, near, far) {
  const f = 1 / Math.tan(fovy / 2), nf = 1 / (near - far);
  return [f / aspect, 0, 0, 0, 0, f, 0, 0, 0, 0, (far + near) * nf, -1, 0, 0, 2 * far * near * nf, 0];
}

function multiply(a, b) {  // column-major 4x4: a * b
  const o = new Array(16).fill(0);
  for (let c = 0; c < 4; c++) for (let r = 0; r < 4; r++)
    for (let k = 0; k < 4; k++) o[c * 4 + r] += a[k * 4 + r] * b[c * 4 + k];
  return o;
}

function lookAt(eye, target, up) {
  const sub = (p, q) => [p[0] - q[0], p[1] - q[1], p[2] - q[2]];
  const cross = (p, q) => [p[1] * q[2] - p[2] * q[1], p[2] * q[0] - p[0] * q[2], p[0] * q[1] - p[1] * q[0]];
  const norm = (p) => { const l = Math.hypot(...p) || 1; return [p[0] / l, p[1] / l, p[2] / l]; };
  const dot = (p, q) => p[0] * q[0] + p[1] * q[1] + p[2] * q[2];
  const z = norm(sub(eye, target)), x = norm(cross(up, z)), y = cross(z, x);
  return [x[0], y[0], z[0], 0, x[1], y[1], z[1], 0, x[2], y[2], z[2], 0, -dot(x, eye), -dot(y, eye), -dot(z, eye), 1];
}

export class Viewer {
  constructor(canvas) {
    this.canvas = canvas;
    const gl = canvas.getContext("webgl2", { antialias: true, preserveDrawingBuffer: true });
    if (!gl) throw new Error("this browser has no WebGL2: the 3D view is off (the editor works without it)");
    this.gl = gl;
    const p = gl.createProgram();
    gl.attachShader(p, compile(gl, gl.VERTEX_SHADER, VERT));
    gl.attachShader(p, compile(gl, gl.FRAGMENT_SHADER, FRAG));
    gl.linkProgram(p);
    if (!gl.getProgramParameter(p, gl.LINK_STATUS)) throw new Error(gl.getProgramInfoLog(p));
    this.prog = p;
    this.buffers = {};
    for (const name of ["pos", "nrm", "col", "bary"]) this.buffers[name] = gl.createBuffer();
    this.count = 0; this.yaw = 0.5; this.pitch = 0.3; this.dist = null; this.centre = [0, 0, 0]; this.radius = 1;
    this._mouse();
    new ResizeObserver(() => this.draw()).observe(canvas);
  }

  _mouse() {
    let last = null;
    this.canvas.addEventListener("pointerdown", (e) => { last = [e.clientX, e.clientY]; this.canvas.setPointerCapture(e.pointerId); });
    this.canvas.addEventListener("pointerup", () => { last = null; });
    this.canvas.addEventListener("pointermove", (e) => {
      if (!last) return;
      this.yaw -= (e.clientX - last[0]) * 0.01;
      this.pitch = Math.max(-1.55, Math.min(1.55, this.pitch + (e.clientY - last[1]) * 0.01));
      last = [e.clientX, e.clientY]; this.draw();
    });
    this.canvas.addEventListener("wheel", (e) => {
      e.preventDefault(); this.dist *= Math.exp(e.deltaY * 0.001); this.draw();
    }, { passive: false });
  }

  // V: Float32Array (3n), F: Uint32Array (3m), kind: Uint8Array (m) 0 scan | 1 filled | 2 extension
  setMesh(V, F, kind) {
    const m = F.length / 3, gl = this.gl;
    const pos = new Float32Array(9 * m), nrm = new Float32Array(9 * m), col = new Float32Array(9 * m);
    const bary = new Float32Array(9 * m);
    for (let f = 0; f < m; f++) {  // unindexed: one flat normal and colour per face
      const a = 3 * F[3 * f], b = 3 * F[3 * f + 1], c = 3 * F[3 * f + 2];
      const e1 = [V[b] - V[a], V[b + 1] - V[a + 1], V[b + 2] - V[a + 2]];
      const e2 = [V[c] - V[a], V[c + 1] - V[a + 1], V[c + 2] - V[a + 2]];
      let n = [e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2], e1[0] * e2[1] - e1[1] * e2[0]];
      const l = Math.hypot(...n) || 1; n = n.map((x) => x / l);
      const k = COLOURS[kind[f]] || COLOURS[0];
      [a, b, c].forEach((v, j) => {
        const o = 9 * f + 3 * j;
        pos.set([V[v], V[v + 1], V[v + 2]], o); nrm.set(n, o); col.set(k, o); bary[o + j] = 1;
      });
    }
    for (const [name, data] of [["pos", pos], ["nrm", nrm], ["col", col], ["bary", bary]]) {
      gl.bindBuffer(gl.ARRAY_BUFFER, this.buffers[name]);
      gl.bufferData(gl.ARRAY_BUFFER, data, gl.STATIC_DRAW);
    }
    this.count = 3 * m;
    if (this.dist === null) {  // frame the first mesh; later ones keep the camera
      const lo = [Infinity, Infinity, Infinity], hi = [-Infinity, -Infinity, -Infinity];
      for (let i = 0; i < V.length; i += 3) for (let d = 0; d < 3; d++) {
        lo[d] = Math.min(lo[d], V[i + d]); hi[d] = Math.max(hi[d], V[i + d]);
      }
      this.centre = lo.map((x, d) => 0.5 * (x + hi[d]));
      this.radius = 0.5 * Math.hypot(hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]) || 1;
      this.dist = 2.6 * this.radius;
    }
    this.draw();
  }

  draw() {
    const gl = this.gl, cv = this.canvas;
    const w = Math.max(1, Math.round(cv.clientWidth * devicePixelRatio));
    const h = Math.max(1, Math.round(cv.clientHeight * devicePixelRatio));
    if (cv.width !== w || cv.height !== h) { cv.width = w; cv.height = h; }
    gl.viewport(0, 0, w, h);
    gl.clearColor(1, 1, 1, 1); gl.clear(gl.COLOR_BUFFER_BIT | gl.DEPTH_BUFFER_BIT);
    if (!this.count) return;
    gl.enable(gl.DEPTH_TEST);
    const c = this.centre, d = this.dist;
    const eye = [c[0] + d * Math.cos(this.pitch) * Math.sin(this.yaw), c[1] + d * Math.sin(this.pitch),
                 c[2] + d * Math.cos(this.pitch) * Math.cos(this.yaw)];
    const view = lookAt(eye, c, [0, 1, 0]);
    const proj = perspective(0.7, w / h, Math.max(d - 3 * this.radius, d * 0.01), d + 3 * this.radius);
    gl.useProgram(this.prog);
    gl.uniformMatrix4fv(gl.getUniformLocation(this.prog, "mvp"), false, multiply(proj, view));
    gl.uniformMatrix4fv(gl.getUniformLocation(this.prog, "view"), false, view);
    for (const name of ["pos", "nrm", "col", "bary"]) {
      const loc = gl.getAttribLocation(this.prog, name);
      gl.bindBuffer(gl.ARRAY_BUFFER, this.buffers[name]);
      gl.enableVertexAttribArray(loc);
      gl.vertexAttribPointer(loc, 3, gl.FLOAT, false, 0, 0);
    }
    gl.drawArrays(gl.TRIANGLES, 0, this.count);
  }
}
