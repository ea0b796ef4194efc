// @ts-check
// facemap's browser player: the face of render/renderer.py in WebGL2, posed by facemap/rig.py's
// fields, on the Web Audio clock.  Plain script, no build step; data formats in
// facemap/web/bundle.py, shaders generated from shaders/*.glsl (facemap/web/shaders_es.py).
//
//   window.facemap.Face      one fitted face: pose(controls) -> node positions (the rig's formula)
//   window.facemap.Renderer  draws a Face into a canvas: mouth interior, eyes, photo layers, edge strips
//   window.facemap.Player    a control track (and its sound) on a face, the audio clock as master
//   window.facemap.Kiosk     the kiosk's page: idle face, each utterance streamed from the host
(function () {
  'use strict';
  const facemap = window.facemap = window.facemap || {};

  // ------------------------------------------------------------------ data

  const CTORS = { f32: Float32Array, f64: Float64Array, u32: Uint32Array, i32: Int32Array, u8: Uint8Array,
                  i16: Int16Array };

  function base64Bytes(b64) {
    const s = atob(b64);
    const out = new Uint8Array(s.length);
    for (let i = 0; i < s.length; ++i) out[i] = s.charCodeAt(i);
    return out;
  }

  async function inflate(bytes) {
    const stream = new Blob([bytes]).stream().pipeThrough(new DecompressionStream('deflate'));
    return new Response(stream).arrayBuffer();
  }

  async function decodeArray(d) {
    const a = new CTORS[d.dtype](await inflate(base64Bytes(d.z)));
    a.shape = d.shape;
    return a;
  }

  // Every {dtype, shape, z} in a JSON tree becomes a typed array (in place, all at once).
  async function decodeTree(obj) {
    const jobs = [];
    (function walk(o) {
      for (const k of Object.keys(o)) {
        const v = o[k];
        if (v && typeof v === 'object') {
          if (typeof v.z === 'string' && v.dtype) jobs.push(decodeArray(v).then(a => { o[k] = a; }));
          else walk(v);  // objects and arrays of them
        }
      }
    })(obj);
    await Promise.all(jobs);
    return obj;
  }

  // ------------------------------------------------------------------ track

  // facemap.speech.ControlTrack.sample: linear between samples, the ends held; float32 like the rig's input.
  class Track {
    constructor(data) {
      this.names = data.names;
      this.times = data.times;
      this.values = data.values;
      this.endMs = data.end_ms;
      this.width = this.names.length;
    }

    sample(t, out) {
      const T = this.times, V = this.values, C = this.width, F = T.length;
      out = out || new Float32Array(C);
      if (F === 1) { for (let c = 0; c < C; ++c) out[c] = V[c]; return out; }
      let lo = 0, hi = F;  // first index with T[i] > t (searchsorted right)
      while (lo < hi) { const mid = (lo + hi) >> 1; if (T[mid] > t) hi = mid; else lo = mid + 1; }
      const j = Math.min(Math.max(lo - 1, 0), F - 2);
      const w = Math.min(Math.max((t - T[j]) / (T[j + 1] - T[j]), 0), 1);
      for (let c = 0; c < C; ++c) out[c] = Math.fround((1 - w) * V[j * C + c] + w * V[(j + 1) * C + c]);
      return out;
    }
  }

  // ------------------------------------------------------------------- face

  // The posed -> rest map of a least-squares fit M (3 x 2, row-major: posed = [x y 1] @ M at rest):
  // fwd = [[M00 M10 M20] [M01 M11 M21] [0 0 1]], inverted.
  function invAffine(M) {
    const a = M[0], b = M[2], c = M[4], d = M[1], e = M[3], f = M[5];
    const det = a * e - b * d;
    return [[e / det, -b / det, (b * f - c * e) / det], [-d / det, a / det, (c * d - a * f) / det], [0, 0, 1]];
  }

  // a 3 x 3 matrix in GL's column-major order
  const colMajor3 = m => [m[0][0], m[1][0], m[2][0], m[0][1], m[1][1], m[2][1], m[0][2], m[1][2], m[2][2]];

  class Face {
    // data: a decoded bundle (decodeTree(json)); image: an ImageBitmap of the photo
    constructor(data, image) {
      this.data = data;
      this.image = image;
      this.width = data.image.width;
      this.height = data.image.height;
      const r = this.rig = data.rig;
      this.names = r.names;
      this.nControls = r.names.length;
      this.nNodes = r.rest.length / 2;
      this.index = {};
      r.names.forEach((n, i) => { this.index[n] = i; });
      this._p = new Float64Array(2 * this.nNodes);
      this._gap = new Float64Array(2 * r.pairs_up.length);
      this.neutral = Float32Array.from(r.neutral);
    }

    static async load(json) {
      const data = await decodeTree(json);
      const blob = new Blob([base64Bytes(data.image.base64)], { type: data.image.mime });
      // the photo's raw values, as OpenCV read them: no colour management, no premultiplication
      const image = await createImageBitmap(blob, { colorSpaceConversion: 'none', premultiplyAlpha: 'none' });
      if (image.width !== data.image.width || image.height !== data.image.height)
        throw new Error(`photo decoded as ${image.width}x${image.height}, ` +
                        `expected ${data.image.width}x${data.image.height}`);
      return new Face(data, image);
    }

    // Rig.pose_many for one control vector (C), resolved in Python (bundle.resolve_controls: the
    // rig's rules for combining controls stay there) -> Float32Array (2N), image pixels.
    pose(controls, out) {
      const r = this.rig, N = this.nNodes, C = this.nControls, n2 = 2 * N;
      const p = this._p, rest = r.rest, bases = r.bases;
      const c = new Float64Array(C);
      for (let k = 0; k < C; ++k) c[k] = Math.fround(Math.min(r.hi[k], Math.max(r.lo[k], controls[k])));
      for (let j = 0; j < n2; ++j) p[j] = rest[j];
      for (let k = 0; k < C; ++k) {
        const ck = c[k];
        if (ck === 0) continue;
        const off = k * n2;
        for (let j = 0; j < n2; ++j) p[j] += ck * bases[off + j];
      }
      const jaw = c[r.jaw_open];
      if (jaw !== 0) {
        const j2 = jaw * jaw, arc = r.jaw_arc;
        for (let j = 0; j < n2; ++j) p[j] += j2 * arc[j];
      }
      for (const lid of r.lid_close) {  // blinks close the lid gap the other controls left
        const b = c[lid.blink];
        if (b === 0) continue;
        const up = lid.up, lo = lid.lo, P = up.length, g = new Float64Array(2 * P), nodes = lid.nodes, psi = lid.psi;
        for (let q = 0; q < P; ++q) {
          g[2 * q] = p[2 * lo[q]] - p[2 * up[q]] - (1 - b) * lid.g0[2 * q];
          g[2 * q + 1] = p[2 * lo[q] + 1] - p[2 * up[q] + 1] - (1 - b) * lid.g0[2 * q + 1];
        }
        for (let k = 0; k < nodes.length; ++k) {
          let dx = 0, dy = 0;
          for (let q = 0; q < P; ++q) { const f = psi[k * P + q]; dx += f * g[2 * q]; dy += f * g[2 * q + 1]; }
          p[2 * nodes[k]] += b * dx;
          p[2 * nodes[k] + 1] += b * dy;
        }
      }
      const close = c[r.lip_close];
      if (close !== 0) {
        const up = r.pairs_up, lo = r.pairs_lo, seal = r.seal, P = up.length, g = this._gap, phi = r.phi;
        for (let q = 0; q < P; ++q) {
          g[2 * q] = p[2 * lo[q]] - p[2 * up[q]] + seal[2 * q];
          g[2 * q + 1] = p[2 * lo[q] + 1] - p[2 * up[q] + 1] + seal[2 * q + 1];
        }
        for (let n = 0; n < N; ++n) {
          let dx = 0, dy = 0;
          for (let q = 0; q < P; ++q) {
            const f = phi[n * P + q];
            if (f !== 0) { dx += f * g[2 * q]; dy += f * g[2 * q + 1]; }
          }
          p[2 * n] += close * dx;
          p[2 * n + 1] += close * dy;
        }
      }
      out = out || new Float32Array(n2);
      const h = r.head, w = r.head_w, tn = r.turn;
      const yaw = tn.limit * c[tn.yaw] * Math.PI / 180, pitch = tn.limit * c[tn.pitch] * Math.PI / 180;
      if (yaw !== 0 || pitch !== 0) {
        // facemap/rig/turn.py: (u, z) turned about a vertical axis, then (v, z) about a horizontal one
        const cy = Math.cos(yaw), sy = Math.sin(yaw), cp = Math.cos(pitch), sp = Math.sin(pitch);
        const ox = tn.origin[0], oy = tn.origin[1], s = h.scale, u = h.u, v = h.v, bc = tn.pivot_v;
        const [ha, hb, v0, rad, nu, nv, su, sv, nose, rk] = tn.shape;
        const plane = this._teethPlane || (this._teethPlane = new Int32Array(N).fill(-1));
        tn.teeth.forEach((t, k) => { for (const i of t.nodes) plane[i] = k; });
        for (let n = 0; n < N; ++n) {
          const qx = (p[2 * n] - ox) / s, qy = (p[2 * n + 1] - oy) / s;
          let fa = qx * u[0] + qy * u[1], fb = qx * v[0] + qy * v[1];
          if (plane[n] < 0) {  // head_clamp: beyond the head's edge a node turns as the edge does
            const ea = fa / ha, eb = (fb - v0) / hb, pull = Math.pow(1 + Math.pow(Math.hypot(ea, eb), rk), -1 / rk);
            fa *= pull;
            fb = v0 + (fb - v0) * pull;
          }
          // the head's depth where the node is posed (a plane for each row of teeth)
          let z;
          if (plane[n] >= 0) {
            const k = tn.teeth[plane[n]].plane;
            z = fa * k[0] + fb * k[1] + k[2];
          } else {
            const ea = fa / ha, eb = (fb - v0) / hb, na = (fa - nu) / su, nb = (fb - nv) / sv;
            z = rad * (1 / Math.sqrt(1 + ea * ea + eb * eb) - 1) + nose * Math.exp(-0.5 * (na * na + nb * nb));
          }
          const lever = z + tn.axis;
          const fa1 = fa * cy + lever * sy, lever1 = lever * cy - fa * sy;
          const fb1 = bc + (fb - bc) * cp + lever1 * sp;
          const da = w[n] * (fa1 - fa) * s, db = w[n] * (fb1 - fb) * s;
          p[2 * n] += da * u[0] + db * v[0];
          p[2 * n + 1] += da * u[1] + db * v[1];
        }
      }
      const tx = h.limit * h.scale * (c[h.dx] * h.u[0] + c[h.dy] * h.v[0]);
      const ty = h.limit * h.scale * (c[h.dx] * h.u[1] + c[h.dy] * h.v[1]);
      const theta = h.limit * c[h.roll] * Math.PI / 180;
      if (tx === 0 && ty === 0 && theta === 0) {
        for (let j = 0; j < n2; ++j) out[j] = p[j];
        return out;
      }
      const px = h.pivot[0], py = h.pivot[1];
      for (let n = 0; n < N; ++n) {
        const a = theta * w[n], cs = Math.cos(a), sn = Math.sin(a);
        const qx = p[2 * n] - px, qy = p[2 * n + 1] - py;
        out[2 * n] = cs * qx - sn * qy + px + w[n] * tx;
        out[2 * n + 1] = sn * qx + cs * qy + py + w[n] * ty;
      }
      return out;
    }

    // render/mesh.py MeshData.photo_mix: 1 while the inner lips keep their rest gap, 0 once parted by `fade`.
    photoMix(pos, fade) {
      const m = this.data.mesh, up = m.lip_up, lo = m.lip_lo;
      let change = 0;
      for (let k = 0; k < up.length; ++k) {
        const g = Math.hypot(pos[2 * lo[k]] - pos[2 * up[k]], pos[2 * lo[k] + 1] - pos[2 * up[k] + 1]);
        change = Math.max(change, Math.abs(g - m.rest_gap[k]));
      }
      change = up.length ? change / m.scale : 0;
      return Math.min(Math.max(1 - change / fade, 0), 1);
    }

    // render/mesh.py MeshData.lip_press: per node, how far its parted pair has closed (smoothstep), or null.
    lipPress(pos) {
      const m = this.data.mesh, up = m.lip_up, lo = m.lip_lo;
      let out = null;
      for (let k = 0; k < up.length; ++k) {
        if (!(m.rest_gap[k] >= m.press_min_gap * m.scale)) continue;
        const g = Math.hypot(pos[2 * lo[k]] - pos[2 * up[k]], pos[2 * lo[k] + 1] - pos[2 * up[k] + 1]);
        const x = Math.min(Math.max(1 - g / m.rest_gap[k], 0), 1);
        if (x <= 0) continue;
        out = out || new Float32Array(this.nNodes);
        out[up[k]] = out[lo[k]] = x * x * (3 - 2 * x);
      }
      return out;
    }

    // facemap/look/mouth.py MouthLook.frame_uniforms.
    mouthUniforms(pos) {
      const mo = this.data.mouth;
      const toRest = (idx, pinv) => {
        const K = idx.length, M = [0, 0, 0, 0, 0, 0];  // (3, 2): pinv (3, K) @ posed (K, 2)
        for (let r = 0; r < 3; ++r)
          for (let k = 0; k < K; ++k) {
            const f = pinv[r * K + k];
            M[2 * r] += f * pos[2 * idx[k]];
            M[2 * r + 1] += f * pos[2 * idx[k] + 1];
          }
        return invAffine(M);
      };
      const up = toRest(mo.upper_idx, mo.pinv_upper);
      const lo = toRest(mo.lower_idx, mo.pinv_lower);
      const ax = mo.axes, o = mo.origin, unit = mo.unit;
      const lip = (idx, wts) => {
        const K = idx.length, n = wts.length / K, out = new Float32Array(2 * n);
        for (let i = 0; i < n; ++i) {
          let x = 0, y = 0;
          for (let k = 0; k < K; ++k) {
            const f = wts[i * K + k];
            x += f * pos[2 * idx[k]];
            y += f * pos[2 * idx[k] + 1];
          }
          const rx = up[0][0] * x + up[0][1] * y + up[0][2] - o[0];
          const ry = up[1][0] * x + up[1][1] * y + up[1][2] - o[1];
          out[2 * i] = (ax[0] * rx + ax[1] * ry) / unit;
          out[2 * i + 1] = (ax[2] * rx + ax[3] * ry) / unit;
        }
        return out;
      };
      return { u_to_rest_upper: new Float32Array(colMajor3(up)), u_to_rest_lower: new Float32Array(colMajor3(lo)),
               u_lip_upper: lip(mo.lip_upper, mo.w_upper), u_lip_lower: lip(mo.lip_lower, mo.w_lower),
               u_rest_gap: mo.rest_gap };
    }

    // facemap/look/eyes.py EyeLook.frame_uniforms (both eyes: 0 image-left, 1 image-right).
    eyeUniforms(pos) {
      const ey = this.data.eyes, maps = new Float32Array(18), shift = new Float32Array(4), mix = new Float32Array(2);
      for (let k = 0; k < 2; ++k) {
        const rigid = ey.rigid[k], pinv = ey.pinv[k], rest = ey.rest, K = rigid.length, c = ey.centre[k];
        let still = true;
        for (let i = 0; i < K && still; ++i)
          still = pos[2 * rigid[i]] === rest[2 * rigid[i]] && pos[2 * rigid[i] + 1] === rest[2 * rigid[i] + 1];
        let m = [[1, 0, 0], [0, 1, 0], [0, 0, 1]];  // exactly, at rest: the photo sampled as the skin samples it
        if (!still) {
          const M = [0, 0, 0, 0, 0, 0];
          for (let r = 0; r < 3; ++r)
            for (let i = 0; i < K; ++i) {
              const f = pinv[r * K + i];
              M[2 * r] += f * pos[2 * rigid[i]];
              M[2 * r + 1] += f * pos[2 * rigid[i] + 1];
            }
          m = invAffine(M);
        }
        let sx = m[0][0] * pos[2 * c] + m[0][1] * pos[2 * c + 1] + m[0][2] - rest[2 * c];
        let sy = m[1][0] * pos[2 * c] + m[1][1] * pos[2 * c + 1] + m[1][2] - rest[2 * c + 1];
        if (ey.radius[k] <= 0) { sx = 0; sy = 0; }
        maps.set(colMajor3(m), 9 * k);
        shift[2 * k] = sx; shift[2 * k + 1] = sy;
        const x = Math.min(Math.hypot(sx, sy), 1);
        mix[k] = x * x * (3 - 2 * x);
      }
      return { u_eye_to_rest: maps, u_iris_shift: shift, u_eye_mix: mix };
    }

    // render/fringe.py Fringe.vertices: (V, 3) x, y, alpha of the edge strips; `pixel` is one output
    // pixel in photo pixels.
    fringeVertices(pos, pixel, out) {
      const fr = this.data.fringe, idx = fr.idx, prev = fr.prev, next = fr.next, m = idx.length;
      out = out || new Float32Array(2 * m * 3);
      const half = 0.5 * pixel;
      for (let i = 0; i < m; ++i) {
        const px = pos[2 * idx[i]], py = pos[2 * idx[i] + 1];
        const tx = pos[2 * next[i]] - pos[2 * prev[i]], ty = pos[2 * next[i] + 1] - pos[2 * prev[i] + 1];
        const len = Math.max(Math.hypot(tx, ty), 1e-9);
        const nx = -ty / len * half, ny = tx / len * half;
        out[3 * i] = px - nx; out[3 * i + 1] = py - ny;
        const moved = Math.hypot(px - fr.rest_at[2 * i], py - fr.rest_at[2 * i + 1]);
        out[3 * i + 2] = Math.min(Math.max(moved / half, 0), 1);
        out[3 * (m + i)] = px + nx; out[3 * (m + i) + 1] = py + ny; out[3 * (m + i) + 2] = 0;
      }
      return out;
    }
  }

  // ---------------------------------------------------------------- render

  // render/mesh.py letterbox (Python's round: halves to even).
  function roundHalfEven(x) {
    const r = Math.round(x);
    return (Math.abs(x % 1) === 0.5 && r % 2 !== 0) ? r - 1 : r;
  }

  function letterbox(iw, ih, tw, th) {
    const s = Math.min(tw / iw, th / ih);
    const w = Math.min(tw, Math.max(1, roundHalfEven(iw * s)));
    const h = Math.min(th, Math.max(1, roundHalfEven(ih * s)));
    return [Math.floor((tw - w) / 2), Math.floor((th - h) / 2), w, h];
  }

  function compile(gl, name, stage, src) {
    const sh = gl.createShader(stage === 'vertex' ? gl.VERTEX_SHADER : gl.FRAGMENT_SHADER);
    gl.shaderSource(sh, src);
    gl.compileShader(sh);
    if (!gl.getShaderParameter(sh, gl.COMPILE_STATUS))
      throw new Error(`shaders/${name}.glsl: ${stage} shader failed to compile: ${gl.getShaderInfoLog(sh)}`);
    return sh;
  }

  function program(gl, name) {
    const src = (window.FACEMAP_SHADERS || {})[name];
    if (!src) throw new Error(`no shader program ${name} (shaders.js missing?)`);
    const p = gl.createProgram();
    gl.attachShader(p, compile(gl, name, 'vertex', src.vertex));
    gl.attachShader(p, compile(gl, name, 'fragment', src.fragment));
    gl.linkProgram(p);
    if (!gl.getProgramParameter(p, gl.LINK_STATUS))
      throw new Error(`shaders/${name}.glsl: failed to link: ${gl.getProgramInfoLog(p)}`);
    const uni = {};
    const n = gl.getProgramParameter(p, gl.ACTIVE_UNIFORMS);
    for (let i = 0; i < n; ++i) {
      const info = gl.getActiveUniform(p, i);
      uni[info.name.replace(/\[0\]$/, '')] = gl.getUniformLocation(p, info.name);
    }
    return { p, uni, attr: a => gl.getAttribLocation(p, a) };
  }

  class Renderer {
    constructor(canvas, face) {
      const gl = this.gl = canvas.getContext('webgl2', { antialias: false, alpha: false, depth: false,
                                                         preserveDrawingBuffer: true, premultipliedAlpha: false });
      if (!gl) throw new Error('this browser has no WebGL2');
      this.canvas = canvas;
      this.programs = {};
      for (const name of ['mouth', 'face', 'lips', 'fringe', 'quad'].concat(face.data.eyes ? ['eye'] : []))
        this.programs[name] = program(gl, name);
      this.setFace(face);
    }

    setFace(face) {
      const gl = this.gl, d = face.data;
      this.release();
      this.face = face;
      const keep = this._objects = [];
      const buf = (target, data, usage) => {
        const b = gl.createBuffer(); keep.push(['buffer', b]);
        gl.bindBuffer(target, b); gl.bufferData(target, data, usage || gl.STATIC_DRAW);
        return b;
      };
      // the photo: sRGB, so filtering and blending happen in linear light, as on the desktop
      gl.pixelStorei(gl.UNPACK_COLORSPACE_CONVERSION_WEBGL, gl.NONE);
      gl.pixelStorei(gl.UNPACK_PREMULTIPLY_ALPHA_WEBGL, false);
      gl.pixelStorei(gl.UNPACK_FLIP_Y_WEBGL, false);
      gl.pixelStorei(gl.UNPACK_ALIGNMENT, 1);
      this.photo = gl.createTexture(); keep.push(['texture', this.photo]);
      gl.bindTexture(gl.TEXTURE_2D, this.photo);
      gl.texImage2D(gl.TEXTURE_2D, 0, gl.SRGB8_ALPHA8, gl.RGBA, gl.UNSIGNED_BYTE, face.image);
      gl.generateMipmap(gl.TEXTURE_2D);
      gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_WRAP_S, gl.CLAMP_TO_EDGE);
      gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_WRAP_T, gl.CLAMP_TO_EDGE);
      gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MAG_FILTER, gl.LINEAR);
      const mo = d.mouth, [bx, by, bw, bh] = mo.box;
      this.mask = gl.createTexture(); keep.push(['texture', this.mask]);
      gl.bindTexture(gl.TEXTURE_2D, this.mask);
      gl.texImage2D(gl.TEXTURE_2D, 0, gl.RGBA8, bw, bh, 0, gl.RGBA, gl.UNSIGNED_BYTE, mo.mask);
      for (const [k, v] of [[gl.TEXTURE_MIN_FILTER, gl.LINEAR], [gl.TEXTURE_MAG_FILTER, gl.LINEAR],
                            [gl.TEXTURE_WRAP_S, gl.CLAMP_TO_EDGE], [gl.TEXTURE_WRAP_T, gl.CLAMP_TO_EDGE]])
        gl.texParameteri(gl.TEXTURE_2D, k, v);

      const P = this.programs;
      gl.useProgram(P.mouth.p);
      const u = P.mouth.uni;
      gl.uniform1i(u.u_photo, 0); gl.uniform1i(u.u_mask, 1);
      gl.uniform4f(u.u_mask_box, bx, by, bw, bh);
      gl.uniform2f(u.u_photo_size, face.width, face.height);
      gl.uniform2f(u.u_origin, mo.origin[0], mo.origin[1]);
      gl.uniformMatrix2fv(u.u_axes, false, [mo.axes[0], mo.axes[2], mo.axes[1], mo.axes[3]]);  // column-major
      gl.uniform1f(u.u_unit, mo.unit);
      gl.uniform3fv(u.u_mid, mo.mid);
      gl.uniform3fv(u.u_lip_colour, mo.lip_colour);
      gl.uniform3fv(u.u_teeth_colour, mo.teeth_colour);
      gl.uniform1fv(u.u_rest_gap, mo.rest_gap);  // constant: MouthLook.frame_uniforms sends it each frame
      gl.uniform4f(u.u_probe, 0, 0, 0, 0);
      for (const name of ['face', 'fringe']) { gl.useProgram(P[name].p); gl.uniform1i(P[name].uni.u_photo, 0); }
      // the pressed lips' texture (render/renderer.py PRESSED_UNIT; a texel of nothing for closed lips)
      this.pressedTex = gl.createTexture(); keep.push(['texture', this.pressedTex]);
      gl.bindTexture(gl.TEXTURE_2D, this.pressedTex);
      if (mo.pressed) gl.texImage2D(gl.TEXTURE_2D, 0, gl.SRGB8_ALPHA8, bw, bh, 0, gl.RGBA, gl.UNSIGNED_BYTE, mo.pressed);
      else gl.texImage2D(gl.TEXTURE_2D, 0, gl.SRGB8_ALPHA8, 1, 1, 0, gl.RGBA, gl.UNSIGNED_BYTE, new Uint8Array(4));
      for (const [k, v] of [[gl.TEXTURE_MIN_FILTER, gl.LINEAR], [gl.TEXTURE_MAG_FILTER, gl.LINEAR],
                            [gl.TEXTURE_WRAP_S, gl.CLAMP_TO_EDGE], [gl.TEXTURE_WRAP_T, gl.CLAMP_TO_EDGE]])
        gl.texParameteri(gl.TEXTURE_2D, k, v);
      gl.useProgram(P.lips.p);
      gl.uniform1i(P.lips.uni.u_photo, 0);
      gl.uniform1i(P.lips.uni.u_pressed, 5);
      gl.uniform4f(P.lips.uni.u_pressed_box, bx, by, bw, bh);
      gl.uniform2f(P.lips.uni.u_photo_size, face.width, face.height);

      const N = face.nNodes, back = d.mesh.backdrop, nb = back.length / 2;
      // the nodes, then the backdrop's static vertices (a frame rewrites only the N nodes)
      this.posBuf = buf(gl.ARRAY_BUFFER, 8 * (N + nb), gl.DYNAMIC_DRAW);
      gl.bufferSubData(gl.ARRAY_BUFFER, 8 * N, back);
      const uv = new Float32Array(2 * (N + nb));
      uv.set(d.mesh.uv);
      uv.set(d.mesh.backdrop_uv, 2 * N);
      const uvBuf = buf(gl.ARRAY_BUFFER, uv);
      // MeshData.lip_press per node, for the lips' program (written in the frames that press parted lips)
      this.pressBuf = buf(gl.ARRAY_BUFFER, new Float32Array(N), gl.DYNAMIC_DRAW);
      const vao = (prog, attrs, indices) => {
        const v = gl.createVertexArray(); keep.push(['vao', v]);
        gl.bindVertexArray(v);
        for (const [b, name, size, stride, offset] of attrs) {
          const loc = prog.attr(name);
          if (loc < 0) continue;
          gl.bindBuffer(gl.ARRAY_BUFFER, b);
          gl.enableVertexAttribArray(loc);
          gl.vertexAttribPointer(loc, size, gl.FLOAT, false, stride, offset);
        }
        buf(gl.ELEMENT_ARRAY_BUFFER, indices);
        gl.bindVertexArray(null);
        return { vao: v, count: indices.length };
      };
      this.vMouth = vao(P.mouth, [[this.posBuf, 'in_pos', 2, 0, 0]], d.mesh.mouth_tris);
      this.vPhoto = vao(P.face, [[this.posBuf, 'in_pos', 2, 0, 0], [uvBuf, 'in_uv', 2, 0, 0]], d.mesh.photo_tris);
      this.vPhotoButLips = vao(P.face, [[this.posBuf, 'in_pos', 2, 0, 0], [uvBuf, 'in_uv', 2, 0, 0]],
                               d.mesh.photo_tris_but_lips);
      this.vLips = vao(P.lips, [[this.posBuf, 'in_pos', 2, 0, 0], [uvBuf, 'in_uv', 2, 0, 0],
                                [this.pressBuf, 'in_press', 1, 0, 0]], d.mesh.lip_tris);
      if (d.eyes) {
        const ey = d.eyes, P = this.programs.eye, [aw, ah] = ey.atlas_size;
        this.vEyes = vao(P, [[this.posBuf, 'in_pos', 2, 0, 0], [uvBuf, 'in_uv', 2, 0, 0],
                             [buf(gl.ARRAY_BUFFER, ey.in_rest), 'in_rest', 3, 0, 0]], ey.tris);
        this.eyeTex = [ey.sclera, ey.iris].map(data => {
          const t = gl.createTexture(); keep.push(['texture', t]);
          gl.bindTexture(gl.TEXTURE_2D, t);
          gl.texImage2D(gl.TEXTURE_2D, 0, gl.SRGB8_ALPHA8, aw, ah, 0, gl.RGBA, gl.UNSIGNED_BYTE, data);
          for (const [k, v] of [[gl.TEXTURE_MIN_FILTER, gl.LINEAR], [gl.TEXTURE_MAG_FILTER, gl.LINEAR],
                                [gl.TEXTURE_WRAP_S, gl.CLAMP_TO_EDGE], [gl.TEXTURE_WRAP_T, gl.CLAMP_TO_EDGE]])
            gl.texParameteri(gl.TEXTURE_2D, k, v);
          return t;
        });
        gl.useProgram(P.p);
        const u = P.uni;
        gl.uniform1i(u.u_photo, 0); gl.uniform1i(u.u_sclera, 3); gl.uniform1i(u.u_iris, 4);
        gl.uniform2f(u.u_photo_size, face.width, face.height);
        gl.uniform2f(u.u_atlas_size, aw, ah);
        gl.uniform4fv(u.u_eye_box, ey.boxes);
        gl.uniform1fv(u.u_atlas_x, ey.atlas_x);
      }
      const fr = d.fringe;
      this.fringeData = new Float32Array(fr.uv.length / 2 * 3);
      this.fringeBuf = buf(gl.ARRAY_BUFFER, this.fringeData.byteLength, gl.DYNAMIC_DRAW);
      const fuv = buf(gl.ARRAY_BUFFER, fr.uv);
      this.vFringe = vao(P.fringe, [[this.fringeBuf, 'in_pos', 2, 12, 0], [this.fringeBuf, 'in_alpha', 1, 12, 8],
                                    [fuv, 'in_uv', 2, 0, 0]], fr.tris);
      if (this.target) { gl.deleteFramebuffer(this.target.fbo); gl.deleteTexture(this.target.tex); }
      this.vQuad = vao(P.quad, [[buf(gl.ARRAY_BUFFER, new Float32Array([-1, -1, 1, -1, -1, 1, 1, 1])),
                                 'in_clip', 2, 0, 0]], new Uint32Array([0, 1, 2, 2, 1, 3]));
      this.target = null;
    }

    _target(w, h) {
      const gl = this.gl;
      if (this.target && this.target.w === w && this.target.h === h) return this.target;
      if (this.target) { gl.deleteFramebuffer(this.target.fbo); gl.deleteTexture(this.target.tex); }
      // an sRGB colour buffer, as render/offscreen.py draws into: the GL encodes, blending in linear light
      const tex = gl.createTexture();
      gl.bindTexture(gl.TEXTURE_2D, tex);
      gl.texStorage2D(gl.TEXTURE_2D, 1, gl.SRGB8_ALPHA8, w, h);
      gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MIN_FILTER, gl.NEAREST);
      gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MAG_FILTER, gl.NEAREST);
      const fbo = gl.createFramebuffer();
      gl.bindFramebuffer(gl.FRAMEBUFFER, fbo);
      gl.framebufferTexture2D(gl.FRAMEBUFFER, gl.COLOR_ATTACHMENT0, gl.TEXTURE_2D, tex, 0);
      if (gl.checkFramebufferStatus(gl.FRAMEBUFFER) !== gl.FRAMEBUFFER_COMPLETE)
        throw new Error('cannot render into an sRGB framebuffer');
      this.target = { fbo, tex, w, h };
      return this.target;
    }

    // Draw the face posed at `pos` (Float32Array 2N, photo pixels) onto the canvas.
    draw(pos) {
      const gl = this.gl, face = this.face, P = this.programs;
      const W = this.canvas.width, H = this.canvas.height;
      const t = this._target(W, H);
      const [x, yTop, w, h] = letterbox(face.width, face.height, W, H);
      gl.bindFramebuffer(gl.FRAMEBUFFER, t.fbo);
      gl.disable(gl.BLEND); gl.disable(gl.DEPTH_TEST); gl.disable(gl.CULL_FACE);
      if (w !== W || h !== H) {
        gl.viewport(0, 0, W, H);
        gl.clearColor(0, 0, 0, 1);
        gl.clear(gl.COLOR_BUFFER_BIT);
      }
      // the on-screen orientation of render/mesh.py view(): the photo's top row at the top
      gl.viewport(x, H - yTop - h, w, h);
      const view = [2 / face.width, -2 / face.height, -1, 1];
      for (const name of ['mouth', 'face', 'lips', 'fringe'].concat(this.vEyes ? ['eye'] : [])) {
        gl.useProgram(P[name].p);
        gl.uniform4fv(P[name].uni.u_view, view);
        gl.uniform1i(P[name].uni.u_encode_srgb, 0);
      }
      gl.bindBuffer(gl.ARRAY_BUFFER, this.posBuf);
      gl.bufferSubData(gl.ARRAY_BUFFER, 0, pos);
      gl.activeTexture(gl.TEXTURE0);
      gl.bindTexture(gl.TEXTURE_2D, this.photo);
      const mip = w / face.width < face.data.mesh.mipmap_below;  // render.renderer.photo_filter
      gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MIN_FILTER, mip ? gl.LINEAR_MIPMAP_LINEAR : gl.LINEAR);
      gl.activeTexture(gl.TEXTURE1);
      gl.bindTexture(gl.TEXTURE_2D, this.mask);

      gl.useProgram(P.mouth.p);
      const u = P.mouth.uni;
      const xm = 1 - face.photoMix(pos, 0.02);
      gl.uniform1f(u.u_seam_fade, xm * xm * (3 - 2 * xm));
      const mu = face.mouthUniforms(pos);
      gl.uniformMatrix3fv(u.u_to_rest_upper, false, mu.u_to_rest_upper);
      gl.uniformMatrix3fv(u.u_to_rest_lower, false, mu.u_to_rest_lower);
      gl.uniform2fv(u.u_lip_upper, mu.u_lip_upper);
      gl.uniform2fv(u.u_lip_lower, mu.u_lip_lower);
      gl.bindVertexArray(this.vMouth.vao);
      gl.drawElements(gl.TRIANGLES, this.vMouth.count, gl.UNSIGNED_INT, 0);
      if (this.vEyes) {
        const eu = face.eyeUniforms(pos), u = P.eye.uni;
        gl.useProgram(P.eye.p);
        gl.uniformMatrix3fv(u.u_eye_to_rest, false, eu.u_eye_to_rest);
        gl.uniform2fv(u.u_iris_shift, eu.u_iris_shift);
        gl.uniform1fv(u.u_eye_mix, eu.u_eye_mix);
        gl.activeTexture(gl.TEXTURE3); gl.bindTexture(gl.TEXTURE_2D, this.eyeTex[0]);
        gl.activeTexture(gl.TEXTURE4); gl.bindTexture(gl.TEXTURE_2D, this.eyeTex[1]);
        gl.bindVertexArray(this.vEyes.vao);
        gl.drawElements(gl.TRIANGLES, this.vEyes.count, gl.UNSIGNED_INT, 0);
      }
      // render/renderer.py draw: the photo in one call, or, in a frame that presses parted lips, all
      // but the lips' band and then the band with the pressed lips' texture
      const press = face.data.mouth.pressed ? face.lipPress(pos) : null;
      gl.useProgram(P.face.p);
      const photo = press ? this.vPhotoButLips : this.vPhoto;
      gl.bindVertexArray(photo.vao);
      gl.drawElements(gl.TRIANGLES, photo.count, gl.UNSIGNED_INT, 0);
      if (press) {
        gl.bindBuffer(gl.ARRAY_BUFFER, this.pressBuf);
        gl.bufferSubData(gl.ARRAY_BUFFER, 0, press);
        gl.activeTexture(gl.TEXTURE5);
        gl.bindTexture(gl.TEXTURE_2D, this.pressedTex);
        gl.useProgram(P.lips.p);
        gl.bindVertexArray(this.vLips.vao);
        gl.drawElements(gl.TRIANGLES, this.vLips.count, gl.UNSIGNED_INT, 0);
      }
      face.fringeVertices(pos, face.width / w, this.fringeData);
      if (press) {  // render/renderer.py frame_state: the seam's strips fade as the lips close
        const idx = face.data.fringe.idx;
        for (let i = 0; i < idx.length; ++i) this.fringeData[3 * i + 2] *= 1 - press[idx[i]];
      }
      gl.bindBuffer(gl.ARRAY_BUFFER, this.fringeBuf);
      gl.bufferSubData(gl.ARRAY_BUFFER, 0, this.fringeData);
      gl.enable(gl.BLEND);
      gl.blendFunc(gl.SRC_ALPHA, gl.ONE_MINUS_SRC_ALPHA);
      gl.useProgram(P.fringe.p);
      gl.bindVertexArray(this.vFringe.vao);
      gl.drawElements(gl.TRIANGLES, this.vFringe.count, gl.UNSIGNED_INT, 0);
      gl.disable(gl.BLEND);

      // show it: the sRGB frame decoded and encoded again by quad.glsl, which gives back its bytes
      gl.bindFramebuffer(gl.FRAMEBUFFER, null);
      gl.viewport(0, 0, W, H);
      gl.useProgram(P.quad.p);
      gl.uniform1i(P.quad.uni.u_encode_srgb, 1);
      gl.uniform1i(P.quad.uni.u_photo, 2);
      gl.activeTexture(gl.TEXTURE2);
      gl.bindTexture(gl.TEXTURE_2D, t.tex);
      gl.bindVertexArray(this.vQuad.vao);
      gl.drawElements(gl.TRIANGLES, 6, gl.UNSIGNED_INT, 0);
      gl.bindVertexArray(null);
      gl.activeTexture(gl.TEXTURE0);
    }

    // Mean |difference| (0-255) of the mouth box's pixels against `ref` (a previous readMouth), and the pixels.
    readMouth() {
      const gl = this.gl, face = this.face, W = this.canvas.width, H = this.canvas.height;
      const [x, yTop, w] = letterbox(face.width, face.height, W, H);
      const [bx, by, bw, bh] = face.data.mouth.box, s = w / face.width;
      const x0 = Math.max(0, Math.floor(x + bx * s)), x1 = Math.min(W, Math.ceil(x + (bx + bw) * s));
      const y0 = Math.max(0, Math.floor(yTop + by * s)), y1 = Math.min(H, Math.ceil(yTop + (by + bh) * s));
      const out = new Uint8Array(Math.max(0, (x1 - x0) * (y1 - y0) * 4));
      if (out.length) gl.readPixels(x0, H - y1, x1 - x0, y1 - y0, gl.RGBA, gl.UNSIGNED_BYTE, out);
      return out;
    }

    release() {
      const gl = this.gl;
      for (const [kind, o] of this._objects || []) {
        if (kind === 'buffer') gl.deleteBuffer(o);
        else if (kind === 'texture') gl.deleteTexture(o);
        else gl.deleteVertexArray(o);
      }
      this._objects = [];
    }
  }

  function meanAbsDiff(a, b) {
    if (!a || !b || a.length !== b.length || !a.length) return 0;
    let s = 0, n = 0;
    for (let i = 0; i < a.length; i += 4) {
      s += Math.abs(a[i] - b[i]) + Math.abs(a[i + 1] - b[i + 1]) + Math.abs(a[i + 2] - b[i + 2]);
      n += 3;
    }
    return s / n;
  }

  // ----------------------------------------------------------------- audio

  // The audio clock: the context time of the sample now reaching the speakers (what is heard),
  // in seconds; getOutputTimestamp where the browser has it, else currentTime less the output latency.
  function heardTime(ctx) {
    if (ctx.getOutputTimestamp) {
      const ts = ctx.getOutputTimestamp();
      if (ts && ts.contextTime > 0) {
        // contextTime was sampled at ts.performanceTime: carry it forward to now
        return ts.contextTime + Math.max(0, performance.now() - ts.performanceTime) / 1000;
      }
    }
    return Math.max(0, ctx.currentTime - (ctx.outputLatency || 0));
  }

  // A 16-bit PCM WAV straight into an AudioBuffer at its own rate (the source resamples as it
  // plays): no decodeAudioData round trip, which costs tens of milliseconds before the first sound.
  // Anything else goes through decodeAudioData.
  function audioBuffer(ctx, bytes) {
    const v = new DataView(bytes);
    const tag = (o) => String.fromCharCode(v.getUint8(o), v.getUint8(o + 1), v.getUint8(o + 2), v.getUint8(o + 3));
    if (bytes.byteLength >= 44 && tag(0) === 'RIFF' && tag(8) === 'WAVE') {
      let o = 12, fmt = null;
      while (o + 8 <= bytes.byteLength) {
        const id = tag(o), size = v.getUint32(o + 4, true), body = o + 8;
        if (id === 'fmt ') fmt = { format: v.getUint16(body, true), channels: v.getUint16(body + 2, true),
                                   rate: v.getUint32(body + 4, true), bits: v.getUint16(body + 14, true) };
        else if (id === 'data' && fmt && fmt.format === 1 && fmt.channels === 1 && fmt.bits === 16) {
          const n = Math.floor(Math.min(size, bytes.byteLength - body) / 2);
          const buf = ctx.createBuffer(1, Math.max(n, 1), fmt.rate), ch = buf.getChannelData(0);
          for (let i = 0; i < n; ++i) ch[i] = v.getInt16(body + 2 * i, true) / 32768;
          return Promise.resolve(buf);
        }
        o = body + size + (size & 1);
      }
    }
    return ctx.decodeAudioData(bytes);
  }

  // ---------------------------------------------------------------- player

  // A whole exported clip: its control track (all controls) and sound on one face.
  class Player {
    constructor(canvas, face, clip) {
      this.face = face;
      this.renderer = new Renderer(canvas, face);
      this.track = new Track(clip.track);
      this.durationMs = clip.duration_ms;
      this.audio = clip.audio || null;
      this.state = 'loaded';  // loaded -> playing -> ended
      this.ctx = null;
      this.frames = [];       // per drawn frame while playing: [clip ms, performance.now()]
      this._pos = new Float32Array(2 * face.nNodes);
      this._c = new Float32Array(face.nControls);
      this.listeners = [];
    }

    static async load(canvas, face, clipJson) {
      return new Player(canvas, face, await decodeTree(clipJson));
    }

    // the controls of the face at clip time t (ms): the track's columns by name, the rest neutral
    controlsAt(t) {
      const c = this._c, sampled = this.track.sample(t);
      c.set(this.face.neutral);
      this.track.names.forEach((n, i) => { const k = this.face.index[n]; if (k !== undefined) c[k] = sampled[i]; });
      return c;
    }

    renderAt(t) {
      this.face.pose(this.controlsAt(t), this._pos);
      this.renderer.draw(this._pos);
      return this._pos;
    }

    async play() {
      if (this.state === 'playing') return;
      const ctx = this.ctx = this.ctx || new AudioContext();
      if (ctx.state !== 'running') await ctx.resume();
      if (this.audio && !this._buffer) this._buffer = await ctx.decodeAudioData(base64Bytes(this.audio.base64).buffer);
      const buffer = this._buffer || null;
      // start a little ahead, so the first sample is scheduled, not late
      const start = ctx.currentTime + 0.05;
      if (buffer) {
        const src = this.source = ctx.createBufferSource();
        src.buffer = buffer;
        src.connect(ctx.destination);
        src.start(start);
      }
      this.startAt = start;
      this.state = 'playing';
      this.frames = [];
      const frame = () => {
        if (this.state !== 'playing') return;
        const t = this.clockMs();
        this.renderAt(Math.max(0, Math.min(t, this.durationMs)));
        this.frames.push([t, performance.now()]);
        if (t >= this.durationMs) { this._ended(); return; }
        requestAnimationFrame(frame);
      };
      requestAnimationFrame(frame);
    }

    clockMs() { return this.ctx ? (heardTime(this.ctx) - this.startAt) * 1000 : 0; }

    _ended() {
      this.state = 'ended';
      this.renderAt(this.durationMs);
      for (const f of this.listeners) f('ended');
      document.dispatchEvent(new CustomEvent('facemap-ended'));
    }
  }

  // ---------------------------------------------------------- frame layers

  // facemap/speech/layers.py, mirrored (tests/test_alive_browser.py runs both on the same inputs):
  // the kiosk's frame from its layers.  Float32 arithmetic as numpy's (each sum and product
  // through Math.fround), so the two agree to the bit but for Math.cos in fadeWeight.

  /**
   * ControlLayers.kiosk() for a face: which controls an utterance replaces and which it adds to.
   * @typedef {object} ControlLayers
   * @property {Float32Array} neutral  (C) rest values
   * @property {ArrayLike<number>} lo  (C) lowest values
   * @property {ArrayLike<number>} hi  (C) highest values
   * @property {Int32Array} mouth  (M) indices set as the utterance has them
   * @property {Int32Array} body  (B) indices the utterance adds its offset from neutral to
   */

  /** @returns {ControlLayers} the layers of `face` from the host's mouth and body control names */
  function controlLayers(face, mouthNames, bodyNames) {
    const idx = names => Int32Array.from(names.map(n => face.index[n]).filter(j => j !== undefined));
    return { neutral: face.neutral, lo: face.rig.lo, hi: face.rig.hi, mouth: idx(mouthNames), body: idx(bodyNames) };
  }

  // fade_weight: 1 down to 0 by a cosine over fadeMs after the utterance ended
  function fadeWeight(elapsedMs, fadeMs) {
    const x = Math.min(1, Math.max(0, elapsedMs / fadeMs));
    return 1 - (0.5 - 0.5 * Math.cos(Math.PI * x));
  }

  // fade_offsets: (B) what the utterance's controls (C) add to the idle face at its last frame
  function fadeOffsets(utterance, L) {
    const off = new Float32Array(L.body.length);
    L.body.forEach((j, b) => { off[b] = utterance[j] - L.neutral[j]; });
    return off;
  }

  // compose_controls: idle (C) -> out (C), with the utterance's (C, or null) mouth as it is and its
  // body offsets added, or else the fade's (B, or null) offsets times w; clipped then, else idle as it is.
  function composeControls(out, idle, utterance, fade, w, L) {
    out.set(idle);
    const f = Math.fround, body = L.body;
    if (utterance) {
      for (const m of L.mouth) out[m] = utterance[m];
      for (const j of body) out[j] = f(out[j] + f(utterance[j] - L.neutral[j]));
    } else if (fade && w > 0) {
      const w32 = f(w);
      body.forEach((j, b) => { out[j] = f(out[j] + f(w32 * fade[b])); });
    } else return out;
    for (let k = 0; k < out.length; ++k) out[k] = f(Math.min(L.hi[k], Math.max(L.lo[k], out[k])));
    return out;
  }

  // -------------------------------------------------------------- kiosk page

  // The kiosk's face on any screen: the host streams each utterance (Server-Sent Events) as it
  // starts saying it; idle motion and blinks come from the host's own ambient chunks, on the
  // page's clock; the mouth follows the utterance's sound on the page's audio clock.
  /**
   * One utterance as the kiosk's page follows it: the host's id and text, then what the page made of it.
   * @typedef {object} PageUtterance
   * @property {string} id
   * @property {string} text
   * @property {number} t_event  performance.now() when its event came
   * @property {string} state  'loading', 'speaking', 'done', 'stopped' or 'failed'
   * @property {string} [error]  why it failed
   * @property {Track} [track]  its controls
   * @property {AudioBufferSourceNode} [source]  its sound, playing
   * @property {number} [startAt]  when its sound starts, on the audio clock (s)
   * @property {number} [durationMs]
   * @property {number} [t_start]  performance.now() when its sound was started
   * @property {Uint8Array} [mouthRef]  the mouth box's pixels at its start (Renderer.readMouth)
   * @property {Array<Array<number>>} [frames]  [performance.now(), utterance ms] of its latest frames
   * @property {number} [t_first_move]  performance.now() of the first frame whose mouth moved
   * @property {number} [first_move_ms]  that frame's time in the utterance
   * @property {number} [first_move_diff]  how much its mouth box changed (0-255)
   */

  class Kiosk {
    constructor(canvas, face, opts) {
      this.face = face;
      this.renderer = new Renderer(canvas, face);
      this.base = (opts && opts.base) || '';
      this.ambientMs = 0;
      this.ambient = new Map();   // chunk index -> Track (or a pending promise)
      /** @type {Object<string, PageUtterance>} */
      this.utterances = {};       // id -> {t_event, t_start, t_first_move, state, ...}
      /** @type {PageUtterance | null} */
      this.current = null;
      this.frames = [];
      this.lastFrame = null;      // {session_ms, utterance, utterance_ms, perf}
      this._pos = new Float32Array(2 * face.nNodes);
      this._c = new Float32Array(face.nControls);
      this._idle = new Float32Array(face.nControls);  // this frame's idle face and utterance controls
      this._utt = new Float32Array(face.nControls);
      this.ctx = new AudioContext();
      this.t0 = null;
    }

    async start() {
      const info = await (await fetch(this.base + '/ambient')).json();
      this.ambientMs = info.chunk_ms;
      this.layerNames = [info.mouth, info.body];
      this.layers = controlLayers(this.face, info.mouth, info.body);
      this.fadeMs = info.fade_ms;
      this.fade = null;  // {t, off: (B) fadeOffsets}: the last utterance's expressions ramping out
      // without a user gesture (and no autoplay permission) this waits for a click: the page asks
      if (this.ctx.state !== 'running') this.ctx.resume().catch(() => {});
      // the idle face's first chunk before the first frame: the sway starts where it starts, no jump
      this._chunk(0);
      await this.ambient.get(0);
      this.t0 = this.ctx.currentTime;
      this.events = new EventSource(this.base + '/events');
      this.events.addEventListener('speaking', e => {
        const msg = JSON.parse(e.data);
        this._follow(msg.face).then(() => this._speaking(msg));
      });
      this.events.addEventListener('stopped', e => this._stopped(JSON.parse(e.data)));
      this.events.addEventListener('hello', e => { this.connected = true; this._follow(JSON.parse(e.data).face); });
      const frame = () => { this._frame(); requestAnimationFrame(frame); };
      requestAnimationFrame(frame);
    }

    sessionMs() { return (this.ctx.currentTime - this.t0) * 1000; }

    // The kiosk draws another face (a camera refit): fetch it and draw it from the next frame on.
    async _follow(index) {
      if (index === undefined || index === this.face.data.kiosk_face) return;
      if (!this._loading) {
        this._loading = fetch(this.base + '/face.json').then(r => r.json()).then(Face.load).then(face => {
          this.face = face;
          this.renderer.setFace(face);
          this._pos = new Float32Array(2 * face.nNodes);
          this._c = new Float32Array(face.nControls);
          this._idle = new Float32Array(face.nControls);
          this._utt = new Float32Array(face.nControls);
          if (this.layerNames) this.layers = controlLayers(face, ...this.layerNames);
        }).catch(e => { this.error = String(e); }).finally(() => { this._loading = null; });
      }
      return this._loading;
    }

    _chunk(k) {
      let c = this.ambient.get(k);
      if (c === undefined) {
        c = fetch(`${this.base}/ambient/${k}`).then(r => r.json()).then(decodeTree).then(d => {
          this.ambient.set(k, new Track(d));
        }).catch(() => { this.ambient.delete(k); });
        this.ambient.set(k, c);
        for (const old of this.ambient.keys()) if (old < k - 1) this.ambient.delete(old);
      }
      return c instanceof Track ? c : null;
    }

    async _speaking(msg) {
      const u = this.utterances[msg.id] = /** @type {PageUtterance} */ ({ id: msg.id, text: msg.text,
                                                                           t_event: performance.now(), state: 'loading' });
      const [track, audio] = await Promise.all([
        decodeTree(msg.track).then(d => new Track(d)),
        (msg.audio ? Promise.resolve(base64Bytes(msg.audio.base64).buffer)
                   : fetch(`${this.base}/utterances/${msg.id}/audio`).then(r => {
                     if (!r.ok) throw new Error(`audio ${r.status}`);
                     return r.arrayBuffer();
                   })).then(b => audioBuffer(this.ctx, b)),
      ]).catch(e => { u.state = 'failed'; u.error = String(e); return [null, null]; });
      if (!track || u.state === 'stopped') return;
      const prev = this.current;  // the host moved on (this page was late): the previous one ends here
      if (prev) {
        const src0 = prev.source;
        if (prev.state === 'speaking') prev.state = 'done';
        this._finish(prev);
        if (src0) src0.stop();
      }
      const src = this.ctx.createBufferSource();
      src.buffer = audio;
      src.connect(this.ctx.destination);
      const start = this.ctx.currentTime + 0.01;
      src.start(start);
      Object.assign(u, { track, source: src, startAt: start, durationMs: audio.duration * 1000, state: 'speaking',
                         t_start: performance.now(), mouthRef: this.renderer.readMouth(), frames: [] });
      src.onended = () => { if (u.state === 'speaking') u.state = 'done'; this._finish(u); };
      this.current = u;
    }

    _stopped(msg) {
      const u = this.utterances[msg.id];
      if (!u) return;
      if (u.source && u.state === 'speaking') u.source.stop();
      u.state = 'stopped';
      this._finish(u);
    }

    // as KioskSession._finish: what the utterance did besides the mouth ramps out from where it was
    _finish(u) {
      if (this.current !== u) return;
      this.current = null;
      if (!u.track) return;
      const off = fadeOffsets(this._controls(u.track, Math.max(0, this.utteranceMs(u)), new Float32Array(this._c.length)),
                              this.layers);
      this.fade = off.some(d => d !== 0) ? { t: this.sessionMs(), off } : null;
      // a kiosk's page runs for days: a finished utterance keeps its figures, not its sound and track,
      // and only the newest ones are remembered
      delete u.track; delete u.source; delete u.mouthRef;
      u.frames = u.frames.slice(-30);
      const ids = Object.keys(this.utterances);
      for (const id of ids.slice(0, Math.max(0, ids.length - 32))) delete this.utterances[id];
    }

    // a track's controls at t (ms) as a control vector (C): its columns by name, the rest neutral
    _controls(track, t, out) {
      const s = track.sample(t);
      out.set(this.face.neutral);
      track.names.forEach((n, i) => { const j = this.face.index[n]; if (j !== undefined) out[j] = s[i]; });
      return out;
    }

    utteranceMs(u) { return (heardTime(this.ctx) - u.startAt) * 1000; }

    _frame() {
      const now = this.sessionMs(), c = this._c;
      let idle = false;  // whether the idle chunk was there for this frame
      this._idle.set(this.face.neutral);
      if (this.ambientMs) {
        const k = Math.floor(now / this.ambientMs);
        const tr = this._chunk(k);
        idle = tr !== null;
        if (now - k * this.ambientMs > 0.8 * this.ambientMs) this._chunk(k + 1);  // ahead of time
        if (tr) this._controls(tr, now - k * this.ambientMs, this._idle);
      }
      const u = this.current;
      let ut = null, utt = null, w = 0;
      if (u && u.state === 'speaking') {
        // KioskSession.tick: the utterance's mouth, and its expressions and motion on the idle face
        this.fade = null;
        ut = this.utteranceMs(u);
        utt = this._controls(u.track, Math.max(0, ut), this._utt);
      } else if (this.fade) {
        w = fadeWeight(now - this.fade.t, this.fadeMs);
        if (w <= 0) this.fade = null;
      }
      composeControls(c, this._idle, utt, this.fade && this.fade.off, w, this.layers);
      this.face.pose(c, this._pos);
      this.renderer.draw(this._pos);
      const perf = performance.now();
      this.lastFrame = { session_ms: now, utterance: u ? u.id : null, utterance_ms: ut, perf, controls: c, idle };
      if (u && ut !== null) {
        u.frames.push([ut, perf]);
        if (u.t_first_move === undefined && ut >= 0) {
          // the mouth region on the canvas, against the frame shown when the utterance began
          const d = meanAbsDiff(this.renderer.readMouth(), u.mouthRef);
          if (d > 1.0) { u.t_first_move = perf; u.first_move_ms = ut; u.first_move_diff = d; }
        }
      }
      this.frames.push(perf);
      if (this.frames.length > 240) this.frames.splice(0, 120);
    }
  }

  Object.assign(facemap, { Face, Renderer, Player, Kiosk, Track, decodeTree, letterbox, heardTime, meanAbsDiff,
                            controlLayers, composeControls, fadeOffsets, fadeWeight });
})();
