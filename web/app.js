// app.js - clnerf view: the page. Cameras are 4x4 row-major camera-to-world matrices in
// the dataset's world (OpenGL axes: the camera looks down -z, y up), as the server's
// /api/info gives them and as a camera path (clnerf render --path) stores them.
'use strict';
(function () {
  const $ = (id) => document.getElementById(id);
  const params = new URLSearchParams(location.search);
  const token = params.get('token');
  const client = (Math.random().toString(36).slice(2, 10) + Date.now().toString(36)).replace(/[^a-z0-9]/g, '').slice(0, 32);

  function url(path, q) {
    const u = new URLSearchParams(q || {});
    if (token) u.set('token', token);
    const s = u.toString();
    return s ? path + '?' + s : path;
  }

  // --- small vector helpers ----------------------------------------------------
  const sub = (a, b) => [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
  const add = (a, b) => [a[0] + b[0], a[1] + b[1], a[2] + b[2]];
  const mul = (a, s) => [a[0] * s, a[1] * s, a[2] * s];
  const dot = (a, b) => a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
  const cross = (a, b) => [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
  const norm = (a) => { const l = Math.hypot(a[0], a[1], a[2]) || 1; return [a[0] / l, a[1] / l, a[2] / l]; };
  const col = (m, k) => [m[k], m[4 + k], m[8 + k]];
  function setCol(m, k, v) { m[k] = v[0]; m[4 + k] = v[1]; m[8 + k] = v[2]; }
  function rotate(v, axis, ang) { // Rodrigues
    const c = Math.cos(ang), s = Math.sin(ang), k = norm(axis);
    return add(add(mul(v, c), mul(cross(k, v), s)), mul(k, dot(k, v) * (1 - c)));
  }
  function orthonormalise(m) { // keeps rounding from drifting the rotation
    const z = norm(col(m, 2)), x = norm(cross(col(m, 1), z)), y = cross(z, x);
    setCol(m, 0, x); setCol(m, 1, y); setCol(m, 2, z);
    m[12] = 0; m[13] = 0; m[14] = 0; m[15] = 1;
  }

  // --- state ------------------------------------------------------------------
  const st = {
    info: null,
    c2w: null,          // the view camera
    pivot: [0, 0, 0],   // what orbit and zoom turn around
    intr: null,         // {w, h, fl_x, fl_y, cx, cy} at full size (x1)
    res: 1,
    mode: 'rgb',
    version: 0,         // bumped by every change of what should be shown
    shownVersion: -1, shownKind: null, shownStep: -1, lastPreview: null,
    inflight: null, seq: 0,
    selected: -1,
    keys: [],
    moveT0: null,       // when the camera left rest (for the first-frame latency)
    restT0: null,       // when it came to rest (for the refine latency)
    lastFull: 0, refresh: false,
    step: 0, training: false,
  };
  // what tests read (tests/view_browser.py)
  const pub = window.clnerfView = {
    ready: false, frames: 0, previews: 0, fulls: 0, errors: 0, last: null,
    firstFrameMs: [], refineMs: [], previewRenderMs: [], fullRenderMs: [], previewSizes: [],
    selected: -1, gtShown: -1,
  };

  function camW() { return Math.max(1, Math.round(st.intr.w * st.res)); }
  function camH() { return Math.max(1, Math.round(st.intr.h * st.res)); }
  function viewCam() {
    const s = camW() / st.intr.w, t = camH() / st.intr.h;
    return { w: camW(), h: camH(), fl_x: st.intr.fl_x * s, fl_y: st.intr.fl_y * t, cx: st.intr.cx * s, cy: st.intr.cy * t };
  }

  function changed(moved) {
    if (moved && st.moveT0 === null && st.shownVersion === st.version) { st.moveT0 = performance.now(); st.moveVersion = st.version + 1; }
    st.version++;
    st.restT0 = null;
    drawOverlay();
    schedule();
  }

  // --- frames -----------------------------------------------------------------
  // Levels: 'preview' (scale 0: the server picks a size it renders in ~60 ms), then at
  // rest 'mid' (a divisor for ~0.4 s, when the full frame would take much longer), 'full'.
  function midScale() {
    const p = st.lastPreview;
    if (!p || p.w < 1) return 1;
    const fullMs = p.ms / (p.w * p.h) * camW() * camH(), div = camW() / p.w;
    if (fullMs < 800) return 1;
    const d = Math.min(32, Math.max(2, Math.ceil(Math.sqrt(fullMs / 400))));
    return d < div ? d : 1;
  }
  function schedule() {
    if (!st.c2w) return;
    const f = st.inflight;
    if (f) {
      // a refine for a camera the page has left: ask for a quick frame now (the server drops the old one)
      if (f.kind !== 'preview' && f.version !== st.version) request('preview');
      return;
    }
    if (st.shownVersion !== st.version) request('preview');
    else if (st.shownKind === 'preview' && midScale() > 1) request('mid');
    else if (st.shownKind !== 'full') request('full');
    else if (st.refresh && performance.now() - st.lastFull > 1500) { st.refresh = false; request('full'); }
  }

  async function request(kind) {
    const vc = viewCam(), version = st.version, seq = ++st.seq;
    const q = { c2w: st.c2w.map((x) => +x.toPrecision(15)).join(','), w: vc.w, h: vc.h, fl_x: vc.fl_x, fl_y: vc.fl_y,
      cx: vc.cx, cy: vc.cy, mode: st.mode, scale: kind === 'preview' ? 0 : kind === 'mid' ? midScale() : 1, client: client, seq: seq };
    const me = { kind: kind, version: version, seq: seq, t0: performance.now() };
    st.inflight = me;
    if (kind !== 'preview' && st.restT0 === null) st.restT0 = me.t0;
    try {
      const r = await fetch(url('/api/frame', q));
      if (r.status === 409) { /* superseded: a newer request of this page is on its way */ }
      else if (!r.ok) {
        pub.errors++;
        let msg = r.status + '';
        try { msg += ': ' + (await r.json()).error; } catch (e) { /* not JSON */ }
        status('frame: ' + msg, true);
        if (r.status === 503) await new Promise((ok) => setTimeout(ok, 500));
      } else {
        const buf = new Uint8Array(await r.arrayBuffer());
        const fw = +r.headers.get('X-Frame-W'), fh = +r.headers.get('X-Frame-H');
        if (buf.length !== fw * fh * 3) throw new Error('frame of ' + buf.length + ' bytes for ' + fw + 'x' + fh);
        const now = performance.now();
        draw(buf, fw, fh);
        const step = +r.headers.get('X-Step'), rms = +r.headers.get('X-Render-Ms');
        pub.frames++;
        if (kind === 'preview') {
          pub.previews++; pub.previewRenderMs.push(rms); pub.previewSizes.push(fw + 'x' + fh);
          st.lastPreview = { w: fw, h: fh, ms: rms };
        } else if (kind === 'mid') { pub.mids = (pub.mids || 0) + 1; }
        else { pub.fulls++; pub.fullRenderMs.push(rms); }
        // the first frame of a moved camera (not necessarily the latest) since the camera left rest
        if (st.moveT0 !== null && version >= st.moveVersion) { pub.firstFrameMs.push(now - st.moveT0); st.moveT0 = null; }
        if (version === st.version) {
          if (kind === 'full' && st.restT0 !== null) { pub.refineMs.push(now - st.restT0); st.restT0 = null; }
          st.shownVersion = version;
          st.shownKind = kind;
          st.shownStep = step;
          if (kind === 'full') st.lastFull = now;
        }
        let cam = null;
        try { cam = JSON.parse(r.headers.get('X-Camera')); } catch (e) { /* absent */ }
        pub.last = { seq: seq, kind: kind, version: version, current: version === st.version, w: fw, h: fh, step: step,
          render_ms: rms, latency_ms: now - me.t0, mode: q.mode, camera: cam };
        if (st.mode === 'depth') {
          $('dnear').textContent = (+r.headers.get('X-Depth-Near')).toFixed(2);
          $('dfar').textContent = (+r.headers.get('X-Depth-Far')).toFixed(2);
        }
        $('depthbar').hidden = q.mode !== 'depth';
        status(fw + 'x' + fh + (kind === 'full' ? '' : ' (' + (kind === 'preview' ? 'quick' : 'refining') + ')') + ' \u00b7 ' + rms.toFixed(0) + ' ms render \u00b7 ' +
          (now - me.t0).toFixed(0) + ' ms in all \u00b7 step ' + step, false);
      }
    } catch (e) {
      pub.errors++;
      status('frame: ' + e.message, true);
      await new Promise((ok) => setTimeout(ok, 500));
    }
    if (st.inflight === me) st.inflight = null;
    schedule();
  }

  function draw(rgb, w, h) {
    const cv = $('render');
    if (cv.width !== w || cv.height !== h) { cv.width = w; cv.height = h; }
    const ctx = cv.getContext('2d');
    const im = ctx.createImageData(w, h);
    for (let i = 0, j = 0; i < w * h; i++, j += 3) {
      im.data[4 * i] = rgb[j]; im.data[4 * i + 1] = rgb[j + 1]; im.data[4 * i + 2] = rgb[j + 2]; im.data[4 * i + 3] = 255;
    }
    ctx.putImageData(im, 0, 0);
  }

  function status(text, err) {
    const s = $('status');
    s.textContent = text;
    s.className = err ? 'error' : '';
  }

  // --- layout: the frame fitted in the view box; the overlay on top of it -----------
  let box = { x: 0, y: 0, w: 1, h: 1 };
  function layout() {
    const vb = $('viewbox'), W = vb.clientWidth, H = vb.clientHeight;
    if (!st.intr) return;
    const a = st.intr.w / st.intr.h;
    let w = W, h = W / a;
    if (h > H) { h = H; w = H * a; }
    box = { x: (W - w) / 2, y: (H - h) / 2, w: w, h: h };
    for (const id of ['render', 'overlay']) {
      const c = $(id);
      c.style.left = box.x + 'px'; c.style.top = box.y + 'px';
      c.style.width = box.w + 'px'; c.style.height = box.h + 'px';
    }
    const ov = $('overlay'), dpr = window.devicePixelRatio || 1;
    ov.width = Math.max(1, Math.round(box.w * dpr));
    ov.height = Math.max(1, Math.round(box.h * dpr));
    drawOverlay();
  }

  // --- camera frustums --------------------------------------------------------------
  // A world point through the view camera to overlay pixels (null when behind it).
  function project(p) {
    const d = sub(p, col(st.c2w, 3));
    const x = dot(d, col(st.c2w, 0)), y = dot(d, col(st.c2w, 1)), z = dot(d, col(st.c2w, 2));
    if (z > -1e-3) return null;
    const s = st.intr, off = st.info.pixel_offset ? 0.5 : 0;
    const u = s.fl_x * x / -z + s.cx + 0.5 - off, v = -s.fl_y * y / -z + s.cy + 0.5 - off;
    const ov = $('overlay');
    return [u / s.w * ov.width, v / s.h * ov.height];
  }

  let projected = []; // per camera: [apex, far-face centre] in overlay pixels
  function drawOverlay() {
    const ov = $('overlay'), ctx = ov.getContext('2d');
    ctx.clearRect(0, 0, ov.width, ov.height);
    projected = [];
    if (!st.info || !st.c2w || !$('showcams').checked) return;
    const size = 0.1 * st.info.radius, dpr = window.devicePixelRatio || 1;
    const colours = { train: '#4aa3ff', val: '#ffb74a', test: '#5fd068' };
    st.info.cameras.forEach((c, i) => {
      const m = c.c2w, o = col(m, 3);
      const corner = (u, v) => add(o, add(add(mul(col(m, 0), (u - c.cx) / c.fl_x * size), mul(col(m, 1), -(v - c.cy) / c.fl_y * size)), mul(col(m, 2), -size)));
      const pts = [o, corner(0, 0), corner(c.w, 0), corner(c.w, c.h), corner(0, c.h)].map(project);
      if (pts.some((p) => p === null)) return;
      const sel = i === st.selected;
      ctx.strokeStyle = sel ? '#ff5252' : colours[c.split] || '#ccc';
      ctx.lineWidth = (sel ? 2.5 : 1) * dpr;
      ctx.beginPath();
      for (let k = 1; k <= 4; k++) { ctx.moveTo(pts[0][0], pts[0][1]); ctx.lineTo(pts[k][0], pts[k][1]); }
      ctx.moveTo(pts[1][0], pts[1][1]);
      for (let k = 2; k <= 4; k++) ctx.lineTo(pts[k][0], pts[k][1]);
      ctx.closePath();
      ctx.stroke();
      const fc = [(pts[1][0] + pts[3][0]) / 2, (pts[1][1] + pts[3][1]) / 2];
      projected.push({ i: i, pts: [pts[0], fc] });
    });
  }

  function pick(px, py) { // overlay pixels -> the nearest camera within 14 css px, or -1
    const dpr = window.devicePixelRatio || 1;
    let best = -1, bd = 14 * dpr;
    for (const p of projected)
      for (const q of p.pts) {
        const d = Math.hypot(q[0] - px, q[1] - py);
        if (d < bd) { bd = d; best = p.i; }
      }
    return best;
  }

  function setPose(m) { // the view at pose m, turning about the point of its axis nearest the scene centre
    st.c2w = m.slice();
    orthonormalise(st.c2w);
    const eye = col(st.c2w, 3), back = col(st.c2w, 2);
    const d = Math.max(0.05 * st.info.radius, dot(sub(eye, st.info.center), back));
    st.pivot = sub(eye, mul(back, d));
  }

  function jumpTo(i) {
    const c = st.info.cameras[i];
    st.selected = i;
    pub.selected = i;
    st.intr = { w: c.w, h: c.h, fl_x: c.fl_x, fl_y: c.fl_y, cx: c.cx, cy: c.cy };
    setPose(c.c2w);
    layout();
    changed(true);
    $('gtname').textContent = c.name + ' (' + c.split + ')';
    showGt(i);
  }

  async function showGt(i) {
    const c = st.info.cameras[i], cv = $('gt');
    if (!c.gt) { $('gthint').textContent = c.name + ': no image here (poses only)'; return; }
    try {
      const r = await fetch(url('/api/gt', { cam: i }));
      if (!r.ok) throw new Error(r.status + '');
      const buf = new Uint8Array(await r.arrayBuffer());
      const w = +r.headers.get('X-Frame-W'), h = +r.headers.get('X-Frame-H');
      cv.width = w; cv.height = h;
      const ctx = cv.getContext('2d'), im = ctx.createImageData(w, h);
      for (let k = 0; k < w * h; k++) {
        im.data[4 * k] = buf[3 * k]; im.data[4 * k + 1] = buf[3 * k + 1]; im.data[4 * k + 2] = buf[3 * k + 2]; im.data[4 * k + 3] = 255;
      }
      ctx.putImageData(im, 0, 0);
      $('gthint').textContent = c.w + 'x' + c.h;
      pub.gtShown = i;
    } catch (e) { $('gthint').textContent = 'ground truth: ' + e.message; }
  }

  // --- orbit, pan, zoom (mouse, pen and touch through pointer events) ---------------
  function orbit(dx, dy) {
    const up = st.info.up, piv = st.pivot;
    const turn = (ang, axis) => {
      for (let k = 0; k < 3; k++) setCol(st.c2w, k, rotate(col(st.c2w, k), axis, ang));
      setCol(st.c2w, 3, add(piv, rotate(sub(col(st.c2w, 3), piv), axis, ang)));
    };
    turn(-dx * 0.008, up);
    const before = st.c2w.slice();
    turn(-dy * 0.008, col(st.c2w, 0));
    if (Math.abs(dot(col(st.c2w, 2), up)) > 0.995) st.c2w = before; // not over the pole
    orthonormalise(st.c2w);
    changed(true);
  }
  function pan(dx, dy) {
    const dist = Math.hypot(...sub(col(st.c2w, 3), st.pivot));
    const k = dist / st.intr.fl_x * st.intr.w / box.w;
    const mv = add(mul(col(st.c2w, 0), -dx * k), mul(col(st.c2w, 1), dy * k));
    setCol(st.c2w, 3, add(col(st.c2w, 3), mv));
    st.pivot = add(st.pivot, mv);
    changed(true);
  }
  function zoom(f) {
    const back = col(st.c2w, 2), eye = col(st.c2w, 3);
    const dist = Math.max(1e-3, Math.hypot(...sub(eye, st.pivot)) * f);
    setCol(st.c2w, 3, add(st.pivot, mul(back, dist)));
    changed(true);
  }
  pub.orbit = (dx, dy) => orbit(dx, dy);
  pub.zoom = (f) => zoom(f);

  const ptrs = new Map();
  let dragMode = null, downAt = null, moved = false, pinch = null;
  function setupInput() {
    const ov = $('overlay');
    ov.addEventListener('contextmenu', (e) => e.preventDefault());
    ov.addEventListener('pointerdown', (e) => {
      ov.setPointerCapture(e.pointerId);
      ptrs.set(e.pointerId, [e.clientX, e.clientY]);
      ov.classList.add('dragging');
      if (ptrs.size === 1) {
        dragMode = e.button === 2 || e.shiftKey || e.button === 1 ? 'pan' : 'orbit';
        downAt = [e.clientX, e.clientY];
        moved = false;
      } else if (ptrs.size === 2) {
        const [a, b] = [...ptrs.values()];
        pinch = { d: Math.hypot(a[0] - b[0], a[1] - b[1]), m: [(a[0] + b[0]) / 2, (a[1] + b[1]) / 2] };
        moved = true;
      }
    });
    ov.addEventListener('pointermove', (e) => {
      if (!ptrs.has(e.pointerId)) return;
      const prev = ptrs.get(e.pointerId);
      ptrs.set(e.pointerId, [e.clientX, e.clientY]);
      if (ptrs.size === 2 && pinch) {
        const [a, b] = [...ptrs.values()];
        const d = Math.hypot(a[0] - b[0], a[1] - b[1]), m = [(a[0] + b[0]) / 2, (a[1] + b[1]) / 2];
        if (d > 0 && pinch.d > 0) zoom(pinch.d / d);
        pan(m[0] - pinch.m[0], m[1] - pinch.m[1]);
        pinch = { d: d, m: m };
        return;
      }
      const dx = e.clientX - prev[0], dy = e.clientY - prev[1];
      if (!moved && Math.hypot(e.clientX - downAt[0], e.clientY - downAt[1]) < 4) return;
      moved = true;
      if (dragMode === 'pan') pan(dx, dy); else orbit(dx, dy);
    });
    const up = (e) => {
      if (!ptrs.has(e.pointerId)) return;
      ptrs.delete(e.pointerId);
      if (ptrs.size < 2) pinch = null;
      if (ptrs.size === 0) {
        ov.classList.remove('dragging');
        if (!moved && e.type === 'pointerup') {
          const r = ov.getBoundingClientRect(), dpr = window.devicePixelRatio || 1;
          const i = pick((e.clientX - r.left) * dpr, (e.clientY - r.top) * dpr);
          if (i >= 0) jumpTo(i);
        }
        dragMode = null;
      }
    };
    ov.addEventListener('pointerup', up);
    ov.addEventListener('pointercancel', up);
    ov.addEventListener('wheel', (e) => { e.preventDefault(); zoom(Math.exp(e.deltaY * 0.001)); }, { passive: false });
    window.addEventListener('resize', layout);
    $('mode').addEventListener('change', (e) => { st.mode = e.target.value; changed(false); });
    $('res').addEventListener('change', (e) => { st.res = +e.target.value; changed(false); });
    $('showcams').addEventListener('change', drawOverlay);
    $('reset').addEventListener('click', () => jumpTo(st.info.default_camera));
    $('snap').addEventListener('click', snapshot);
    $('addkey').addEventListener('click', addKey);
    $('clearkeys').addEventListener('click', () => { st.keys = []; showKeys(); });
    $('savepath').addEventListener('click', savePath);
    $('dlpath').addEventListener('click', () => {
      if (!st.keys.length) return;
      download(new Blob([JSON.stringify(pathJson(), null, 1)], { type: 'application/json' }), ($('pathname').value || 'path') + '.json');
    });
  }

  // --- snapshot, keyframes -----------------------------------------------------------
  function download(blob, name) {
    const a = document.createElement('a');
    a.href = URL.createObjectURL(blob);
    a.download = name;
    document.body.appendChild(a);
    a.click();
    setTimeout(() => { URL.revokeObjectURL(a.href); a.remove(); }, 1000);
  }
  function snapshot() {
    $('render').toBlob((b) => download(b, 'clnerf_' + st.info.run + '_step' + st.shownStep + '_' + st.mode + '.png'), 'image/png');
  }
  function frameOf() {
    const vc = viewCam(), m = st.c2w;
    return { c2w: [0, 1, 2, 3].map((r) => [m[4 * r], m[4 * r + 1], m[4 * r + 2], m[4 * r + 3]]), w: vc.w, h: vc.h,
      fl_x: vc.fl_x, fl_y: vc.fl_y, cx: vc.cx, cy: vc.cy };
  }
  function pathJson() { return { format: 'clnerf-camera-path', version: 1, keyframes: true, frames: st.keys }; }
  function addKey() { st.keys.push(frameOf()); showKeys(); }
  function showKeys() { $('nkeys').textContent = st.keys.length + ' keyframe' + (st.keys.length === 1 ? '' : 's'); }
  async function savePath() {
    if (!st.keys.length) { $('pathmsg').textContent = 'add a keyframe first'; return; }
    const name = $('pathname').value;
    try {
      const r = await fetch(url('/api/path', { name: name }), { method: 'POST', headers: { 'X-Clnerf': '1', 'Content-Type': 'application/json' },
        body: JSON.stringify(pathJson()) });
      const j = await r.json();
      $('pathmsg').textContent = r.ok ? 'saved ' + j.saved + '; render it with: ' + j.render : 'not saved: ' + j.error;
    } catch (e) { $('pathmsg').textContent = 'not saved: ' + e.message; }
  }
  pub.addKey = addKey;
  pub.keys = () => st.keys;
  pub.frame = frameOf;
  pub.savePath = savePath;
  pub.setPose = (m) => { setPose(m); changed(true); };
  pub.pixels = () => { // the shown frame as base64 RGB, with its size
    const cv = $('render'), d = cv.getContext('2d').getImageData(0, 0, cv.width, cv.height).data;
    let s = '';
    for (let i = 0; i < d.length; i += 4) s += String.fromCharCode(d[i], d[i + 1], d[i + 2]);
    return { w: cv.width, h: cv.height, b64: btoa(s) };
  };
  pub.cameraOnScreen = () => { // a camera other than the selected one whose frustum apex is on screen (css px)
    const ov = $('overlay'), dpr = window.devicePixelRatio || 1;
    for (const p of projected) {
      const q = p.pts[0];
      if (p.i !== st.selected && q[0] > 20 && q[1] > 20 && q[0] < ov.width - 20 && q[1] < ov.height - 20 && pick(q[0], q[1]) === p.i)
        return { i: p.i, name: st.info.cameras[p.i].name, x: q[0] / dpr, y: q[1] / dpr };
    }
    return null;
  };
  pub.idle = () => !st.inflight && st.shownVersion === st.version && st.shownKind === 'full';

  // --- curves ------------------------------------------------------------------------
  function plot(id, series, logy) {
    const cv = $(id), dpr = window.devicePixelRatio || 1;
    const W = cv.clientWidth * dpr || cv.width, H = cv.clientHeight * dpr || cv.height;
    if (cv.width !== W || cv.height !== H) { cv.width = W; cv.height = H; }
    const ctx = cv.getContext('2d');
    ctx.clearRect(0, 0, W, H);
    let x0 = Infinity, x1 = -Infinity, y0 = Infinity, y1 = -Infinity;
    const f = (y) => (logy ? Math.log10(Math.max(y, 1e-12)) : y);
    for (const s of series) for (const p of s.pts) {
      if (p[1] === null || !isFinite(p[1])) continue;
      x0 = Math.min(x0, p[0]); x1 = Math.max(x1, p[0]); y0 = Math.min(y0, f(p[1])); y1 = Math.max(y1, f(p[1]));
    }
    if (!(x1 >= x0)) return;
    if (x1 === x0) x1 = x0 + 1;
    if (y1 === y0) { y0 -= 0.5; y1 += 0.5; }
    const L = 38 * dpr, B = 14 * dpr, X = (x) => L + (x - x0) / (x1 - x0) * (W - L - 4 * dpr), Y = (y) => (H - B) - (f(y) - y0) / (y1 - y0) * (H - B - 6 * dpr);
    ctx.fillStyle = '#8d939c';
    ctx.font = 10 * dpr + 'px sans-serif';
    const lab = (v) => (logy ? Math.pow(10, v).toExponential(1) : v.toFixed(1));
    ctx.fillText(lab(y1), 2, 12 * dpr);
    ctx.fillText(lab(y0), 2, H - B);
    ctx.fillText('step ' + x1, W - 60 * dpr, H - 2);
    for (const s of series) {
      ctx.strokeStyle = s.colour; ctx.fillStyle = s.colour; ctx.lineWidth = dpr;
      ctx.beginPath();
      let first = true;
      for (const p of s.pts) {
        if (p[1] === null || !isFinite(p[1])) continue;
        if (s.dots) { ctx.fillRect(X(p[0]) - 2 * dpr, Y(p[1]) - 2 * dpr, 4 * dpr, 4 * dpr); continue; }
        if (first) ctx.moveTo(X(p[0]), Y(p[1])); else ctx.lineTo(X(p[0]), Y(p[1]));
        first = false;
      }
      if (!s.dots) ctx.stroke();
    }
  }

  let statsFailures = 0;
  async function pollStats() {
    try {
      const r = await fetch(url('/api/stats'));
      if (!r.ok) throw new Error(r.status + '');
      const s = await r.json();
      statsFailures = 0;
      const tr = s.train.map((p) => [p[0], p[1]]), ps = s.train.map((p) => [p[0], p[2]]), te = s.test.map((p) => [p[0], p[1]]);
      plot('losscurve', [{ pts: tr, colour: '#ffb74a' }], true);
      plot('psnrcurve', [{ pts: ps, colour: '#4aa3ff' }, { pts: te, colour: '#5fd068', dots: true }], false);
      const lastp = s.train.length ? s.train[s.train.length - 1] : null;
      $('lossval').textContent = lastp && lastp[1] !== null ? lastp[1].toExponential(3) : '';
      $('psnrval').textContent = (lastp && lastp[2] !== null ? 'train ' + lastp[2].toFixed(2) : '') +
        (te.length ? ' \u00b7 test ' + te[te.length - 1][1].toFixed(2) : '');
      st.training = s.training;
      if (s.step !== st.step) {
        st.step = s.step;
        $('runinfo').textContent = st.info.run + ' \u00b7 ' + st.info.model + ' \u00b7 step ' + s.step + (s.training ? ' (training)' : '');
      }
      if (s.training && st.shownStep >= 0 && s.step > st.shownStep) { st.refresh = true; schedule(); }
      pub.stats = { step: s.step, training: s.training, points: s.train.length };
    } catch (e) { statsFailures++; }
    setTimeout(pollStats, st.training ? 2000 : 5000);
  }

  // --- start ---------------------------------------------------------------------------
  async function start() {
    for (let tries = 0; ; tries++) {
      try {
        const r = await fetch(url('/api/info'));
        if (r.ok) { st.info = await r.json(); break; }
        status('waiting for the model (' + r.status + ')', r.status !== 503);
      } catch (e) { status('cannot reach the viewer: ' + e.message, true); }
      await new Promise((ok) => setTimeout(ok, Math.min(2000, 200 * (tries + 1))));
    }
    st.training = st.info.training;
    $('runinfo').textContent = st.info.run + ' \u00b7 ' + st.info.model + (st.info.training ? ' (training)' : '');
    setupInput();
    jumpTo(st.info.default_camera);
    pub.info = { cameras: st.info.cameras.length, run: st.info.run, model: st.info.model, format: st.info.format };
    pub.ready = true;
    pollStats();
  }
  start();
})();
