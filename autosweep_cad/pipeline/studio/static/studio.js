// autosweep studio: the page. It reads the session's state from /api/state, sends each
// correction to /api/op and redraws the photo, the model outline and the 3D view.
import * as THREE from 'three';
import { GLTFLoader } from 'three/addons/loaders/GLTFLoader.js';
import { OrbitControls } from 'three/addons/controls/OrbitControls.js';

const TOKEN = document.querySelector('meta[name="studio-token"]').content;
// The cookie set with this page authorizes what follows; the token leaves the address bar.
history.replaceState(null, '', '/');

const $ = (id) => document.getElementById(id);
const photoCanvas = $('photo-canvas');
const photo = new Image();
const tint = new Image();
let state = null;
let shownVersion = null;
let boxing = false;
let drag = null; // {x0, y0, x1, y1} in photo pixels while a box is drawn
// The 3-Sweep strokes while they are given: {kind, points: [[x, y], ...], axis: [[x, y], ...] | null}.
// A cylinder's points are the two ends of its end's widest diameter and one point on
// its rim off it; a cuboid's, three consecutive corners of its end face. The axis is
// dragged from the end's centre along the part to its far end.
let sweep = null;
// The brush: whether its mode is on, the stroke while it is dragged ([[x, y], ...] in
// photo pixels) and where the pointer is (its ring is drawn there).
let brushing = false;
let brush = null;
let brushAt = null;

// ------------------------------------------------------------------ talking to the server
async function send(body) {
  setBusy(true, 'Working…');
  try {
    const r = await fetch('/api/op', {
      method: 'POST',
      headers: { 'Content-Type': 'application/json', 'X-Studio-Token': TOKEN },
      body: JSON.stringify(body),
    });
    const ct = r.headers.get('Content-Type') || '';
    if (!ct.startsWith('application/json')) {
      show(state, null, (await r.text()).trim());
      return;
    }
    const s = await r.json();
    show(s, s.message, s.error);
    return s;
  } catch (err) {
    show(state, null, `The studio did not answer (${err.message}); the last model is kept.`);
  } finally {
    setBusy(false);
  }
}

async function refresh() {
  const r = await fetch('/api/state', { headers: { 'X-Studio-Token': TOKEN } });
  const s = await r.json();
  show(s, `${s.name}: ${s.parts.length} part(s) from ${s.note}.`, null);
}

function setBusy(busy, text) {
  document.body.dataset.state = busy ? 'busy' : 'ready';
  for (const b of document.querySelectorAll('button')) {
    if (busy) b.disabled = true;
  }
  if (busy && text) {
    $('message').textContent = text;
    $('message').className = '';
  }
  if (!busy && state) updateButtons(state);
}

// ------------------------------------------------------------------ showing a state
function show(s, message, error) {
  if (!s) return;
  state = s;
  document.body.dataset.version = String(s.version);
  const m = $('message');
  m.textContent = error || message || '';
  m.className = error ? 'error' : '';
  $('model-name').textContent = `— ${s.name}`;
  $('confidence').textContent = s.confidence == null ? '' : `model confidence ${s.confidence.toFixed(2)}`;
  fillParts(s);
  fillMasks(s);
  fillBrushMasks(s);
  fillDimensionParts(s);
  fillEdit(s);
  fillWarnings(s);
  updateButtons(s);
  $('footer').textContent =
    `version ${s.version} (${s.note}; ${s.seconds.toFixed(1)} s) · ${s.size_mm.toFixed(1)} mm across · ` +
    `focal ${s.focal_px} px (${s.focal_from}) · OUT: ${s.out}` + (s.saved ? ' · saved' : ' · not saved');
  if (s.version !== shownVersion) {
    shownVersion = s.version;
    loadPictures(s.version);
    loadModel(s.version);
  }
}

function updateButtons(s) {
  $('undo').disabled = !s.can_undo;
  $('redo').disabled = !s.can_redo;
  $('save').disabled = false;
  $('revert').disabled = !s.has_saved;
  for (const b of document.querySelectorAll('#parts button, #masks button, #box-tool, #sweep-tool, #brush-tool, #dim-apply, #edit-apply')) {
    b.disabled = false;
  }
  for (const a of document.querySelectorAll('.downloads a')) {
    a.href = `/files/${a.dataset.file}?download=1&v=${s.version}`;
  }
}

function cell(row, text, cls) {
  const td = document.createElement('td');
  td.textContent = text;
  if (cls) td.className = cls;
  row.appendChild(td);
  return td;
}

function swatch(row, colour) {
  const td = cell(row, '');
  const span = document.createElement('span');
  span.className = 'swatch';
  span.style.background = colour;
  td.appendChild(span);
}

function button(row, text, onClick, data) {
  const td = cell(row, '');
  const b = document.createElement('button');
  b.textContent = text;
  Object.assign(b.dataset, data);
  b.addEventListener('click', onClick);
  td.appendChild(b);
}

function fillParts(s) {
  const body = $('parts').tBodies[0];
  body.replaceChildren();
  for (const p of s.parts) {
    const row = body.insertRow();
    row.dataset.part = p.name;
    swatch(row, p.colour);
    cell(row, p.name);
    cell(row, p.kind);
    cell(row, p.parent || '—');
    cell(row, p.box_mm.map((v) => v.toFixed(1)).join(' × '), 'num size');
    cell(row, p.profile_mm, 'num');
    cell(row, p.length_mm.toFixed(1), 'num length');
    const c = cell(row, p.confidence == null ? '—' : p.confidence.toFixed(2), 'num conf');
    if (p.confidence != null && p.confidence < 0.5) c.classList.add('low');
    button(row, 'Delete', () => send({ op: 'delete_part', part: p.name }), { deletePart: p.name });
  }
}

const CLASSES = ['cylinder_body', 'cylinder_profile', 'cuboid_body', 'cuboid_profile'];

function fillMasks(s) {
  const body = $('masks').tBodies[0];
  body.replaceChildren();
  for (const m of s.masks) {
    const row = body.insertRow();
    row.dataset.mask = m.name;
    swatch(row, m.colour);
    cell(row, m.name);
    const td = cell(row, '');
    const sel = document.createElement('select');
    sel.setAttribute('aria-label', `class of ${m.name}`);
    sel.dataset.mask = m.name;
    for (const c of CLASSES) {
      const o = new Option(c.replace('_', ' '), c, c === m.cls, c === m.cls);
      sel.add(o);
    }
    sel.addEventListener('change', () => send({ op: 'set_class', mask: m.name, cls: sel.value }));
    td.appendChild(sel);
    cell(row, m.score == null ? 'given' : m.score.toFixed(2), 'num');
    cell(row, String(m.area), 'num');
    // A profile's part is its body's: its cell says which body mask that is, and changes it.
    if (m.cls.endsWith('_profile')) {
      bodyChoice(cell(row, '', 'part'), m, s);
    } else {
      cell(row, m.part || '—', 'part');
    }
    button(row, 'Delete', () => send({ op: 'delete_mask', mask: m.name }), { deleteMask: m.name });
  }
}

// A profile's body: the labelling's choice, or one the user assigned (sent as assign_profile).
function bodyChoice(td, m, s) {
  const sel = document.createElement('select');
  sel.setAttribute('aria-label', `body of ${m.name}`);
  sel.dataset.profile = m.name;
  const auto = m.assigned ? 'auto (labelling)' : `${m.body || 'none'} (auto)`;
  sel.title = 'The body this profile belongs to: auto lets the labelling choose';
  sel.add(new Option(auto, '', !m.assigned, !m.assigned));
  for (const b of s.masks.filter((x) => x.cls.endsWith('_body'))) {
    sel.add(new Option(b.name, b.name, m.assigned === b.name, m.assigned === b.name));
  }
  sel.addEventListener('change', () => send({ op: 'assign_profile', profile: m.name, body: sel.value }));
  td.appendChild(sel);
}

function fillDimensionParts(s) {
  const sel = $('dim-part');
  const keep = sel.value;
  sel.replaceChildren(new Option('the whole model', ''));
  for (const p of s.parts) sel.add(new Option(p.name, p.name));
  if ([...sel.options].some((o) => o.value === keep)) sel.value = keep;
}

function fillEdit(s) {
  const part = $('edit-part');
  const keep = part.value;
  part.replaceChildren(...s.parts.map((p) => new Option(p.name, p.name)));
  if ([...part.options].some((o) => o.value === keep)) part.value = keep;
  const op = $('edit-op');
  if (!op.options.length) {
    for (const o of s.edit_operations) op.add(new Option(o.name, o.name));
    op.addEventListener('change', () => showUsage(state));
  }
  showUsage(s);
  $('edit-list').textContent = s.edits.length
    ? `Number edits in this version: ${s.edits.join('  ')} (a correction of the masks drops them).`
    : 'No number edits in this version.';
}

function showUsage(s) {
  const o = s.edit_operations.find((x) => x.name === $('edit-op').value);
  if (!o) return;
  const spelling = o.name === 'set' ? '--set PART.' : `--op ${o.name}:PART`;
  $('edit-usage').textContent = `${spelling}${o.args ? (o.name === 'set' ? '' : ':') + o.args : ''}`;
  $('edit-args').placeholder = o.args.split(' (')[0];
  $('edit-args').disabled = o.args === '';
}

function fillWarnings(s) {
  $('warning-count').textContent = String(s.warnings.length);
  $('warnings').replaceChildren(...s.warnings.map((w) => {
    const li = document.createElement('li');
    li.textContent = w;
    return li;
  }));
}

// ------------------------------------------------------------------ the photo and its masks
function loadPictures(v) {
  $('overlay').src = `/files/overlay.png?v=${v}`;
  tint.src = `/masks.png?v=${v}`;
  if (!photo.src) photo.src = '/photo.png';
}
photo.onload = drawPhoto;
tint.onload = drawPhoto;

function drawPhoto() {
  if (!photo.complete || !photo.naturalWidth) return;
  const c = photoCanvas;
  if (c.width !== photo.naturalWidth || c.height !== photo.naturalHeight) {
    c.width = photo.naturalWidth;
    c.height = photo.naturalHeight;
    c.style.aspectRatio = `${c.width} / ${c.height}`;
  }
  const g = c.getContext('2d');
  g.drawImage(photo, 0, 0);
  if ($('show-masks').checked && tint.complete && tint.naturalWidth) g.drawImage(tint, 0, 0);
  if ($('show-masks').checked && state) drawLabels(g);
  if (drag) {
    g.lineWidth = Math.max(2, c.width / 256);
    g.setLineDash([8, 5]);
    g.strokeStyle = '#ffffff';
    g.strokeRect(drag.x0, drag.y0, drag.x1 - drag.x0, drag.y1 - drag.y0);
    g.strokeStyle = '#1f77b4';
    g.lineDashOffset = 6;
    g.strokeRect(drag.x0, drag.y0, drag.x1 - drag.x0, drag.y1 - drag.y0);
    g.setLineDash([]);
  }
  if (sweep) drawStrokes(g);
  if (brushing) drawBrush(g);
}

function drawStrokes(g) {
  const w = Math.max(2, photoCanvas.width / 256);
  g.lineWidth = w;
  g.strokeStyle = '#ffd400';
  g.fillStyle = '#ffd400';
  const pts = sweep.points;
  if (sweep.kind === 'cylinder' && pts.length >= 2) {
    g.beginPath();
    g.moveTo(...pts[0]);
    g.lineTo(...pts[1]);
    g.stroke();
  }
  if (sweep.kind === 'cuboid' && pts.length >= 2) {
    g.beginPath();
    g.moveTo(...pts[0]);
    for (const p of pts.slice(1)) g.lineTo(...p);
    g.stroke();
  }
  for (const [x, y] of pts) {
    g.beginPath();
    g.arc(x, y, 2 * w, 0, 2 * Math.PI);
    g.fill();
  }
  if (sweep.axis && sweep.axis.length >= 2) {
    g.strokeStyle = '#ff3b30';
    g.beginPath();
    g.moveTo(...sweep.axis[0]);
    for (const p of sweep.axis.slice(1)) g.lineTo(...p);
    g.stroke();
  }
}

// What each step of the strokes asks for, by kind and by the points given so far.
const SWEEP_STEPS = {
  cylinder: [
    'Click one end of the part\'s end as seen (an end of its widest diameter).',
    'Click the other end of that diameter.',
    'Click a point on the end\'s rim off that diameter (it gives the end\'s width as seen).',
  ],
  cuboid: [
    'Click a corner of the part\'s visible end face.',
    'Click the next corner of that face.',
    'Click the corner after it.',
  ],
};
const SWEEP_AXIS = 'Drag from the end\'s centre along the part to the centre of its far end.';

function sweepMessage() {
  $('message').textContent = sweep.points.length < 3 ? SWEEP_STEPS[sweep.kind][sweep.points.length] : SWEEP_AXIS;
  $('message').className = '';
}

function stopSweep() {
  sweep = null;
  $('sweep-tool').setAttribute('aria-pressed', 'false');
  photoCanvas.classList.remove('sweeping');
  drawPhoto();
}

function sendSweep() {
  const round = (p) => [Math.round(p[0] * 10) / 10, Math.round(p[1] * 10) / 10];
  const body = { op: 'strokes', kind: sweep.kind, axis: sweep.axis.map(round) };
  if (sweep.kind === 'cylinder') {
    body.across = sweep.points.slice(0, 2).map(round);
    body.width = [round(sweep.points[2])];
  } else {
    body.corners = sweep.points.map(round);
  }
  stopSweep();
  send(body);
}

function drawLabels(g) {
  const size = Math.max(11, Math.round(photoCanvas.width / 40));
  g.font = `600 ${size}px system-ui, "DejaVu Sans", sans-serif`;
  g.textBaseline = 'middle';
  const parts = Object.fromEntries(state.parts.map((p) => [p.name, p]));
  for (const m of state.masks) {
    if (!m.centre || (m.part && parts[m.part] && parts[m.part].masks[0] !== m.name)) continue;
    const p = m.part ? parts[m.part] : null;
    const text = p ? `${p.name} ${p.confidence == null ? '' : p.confidence.toFixed(2)}` : `${m.name} (no part)`;
    const w = g.measureText(text).width;
    const [x, y] = m.centre;
    g.fillStyle = 'rgba(0, 0, 0, 0.6)';
    g.fillRect(x - w / 2 - 4, y - size * 0.7, w + 8, size * 1.4);
    g.fillStyle = '#ffffff';
    g.fillText(text, x - w / 2, y);
  }
}

function photoPoint(e) {
  const r = photoCanvas.getBoundingClientRect();
  const x = ((e.clientX - r.left) * photoCanvas.width) / r.width;
  const y = ((e.clientY - r.top) * photoCanvas.height) / r.height;
  return [Math.max(0, Math.min(photoCanvas.width, x)), Math.max(0, Math.min(photoCanvas.height, y))];
}

$('sweep-tool').addEventListener('click', () => {
  if (sweep) {
    stopSweep();
    $('message').textContent = '';
    return;
  }
  boxing = false;
  $('box-tool').setAttribute('aria-pressed', 'false');
  photoCanvas.classList.remove('boxing');
  stopBrush();
  sweep = { kind: $('sweep-kind').value, points: [], axis: null };
  $('sweep-tool').setAttribute('aria-pressed', 'true');
  photoCanvas.classList.add('sweeping');
  sweepMessage();
});
photoCanvas.addEventListener('pointerdown', (e) => {
  if (!sweep) return;
  const p = photoPoint(e);
  if (sweep.points.length < 3) {
    sweep.points.push(p);
    sweepMessage();
  } else {
    sweep.axis = [p];
    photoCanvas.setPointerCapture(e.pointerId);
  }
  drawPhoto();
});
photoCanvas.addEventListener('pointermove', (e) => {
  if (!sweep || !sweep.axis) return;
  const p = photoPoint(e);
  const last = sweep.axis[sweep.axis.length - 1];
  if (Math.hypot(p[0] - last[0], p[1] - last[1]) >= 8 && sweep.axis.length < 200) sweep.axis.push(p);
  drawPhoto();
});
photoCanvas.addEventListener('pointerup', (e) => {
  if (!sweep || !sweep.axis) return;
  const p = photoPoint(e);
  const last = sweep.axis[sweep.axis.length - 1];
  if (Math.hypot(p[0] - last[0], p[1] - last[1]) >= 1 && sweep.axis.length < 200) sweep.axis.push(p);
  if (sweep.axis.length < 2) {
    sweep.axis = null;
    $('message').textContent = `The axis needs a drag, not a click. ${SWEEP_AXIS}`;
    drawPhoto();
    return;
  }
  sendSweep();
});

$('box-tool').addEventListener('click', () => {
  if (sweep) stopSweep();
  stopBrush();
  boxing = !boxing;
  $('box-tool').setAttribute('aria-pressed', String(boxing));
  photoCanvas.classList.toggle('boxing', boxing);
  $('message').textContent = boxing ? 'Drag a box around the missed part on the photo.' : '';
  $('message').className = '';
});
photoCanvas.addEventListener('pointerdown', (e) => {
  if (!boxing) return;
  const [x, y] = photoPoint(e);
  drag = { x0: x, y0: y, x1: x, y1: y, sx: x, sy: y };
  photoCanvas.setPointerCapture(e.pointerId);
});
photoCanvas.addEventListener('pointermove', (e) => {
  if (!drag) return;
  const [x, y] = photoPoint(e);
  Object.assign(drag, { x0: Math.min(drag.sx, x), y0: Math.min(drag.sy, y), x1: Math.max(drag.sx, x), y1: Math.max(drag.sy, y) });
  drawPhoto();
});
photoCanvas.addEventListener('pointerup', () => {
  if (!drag) return;
  const box = [Math.floor(drag.x0), Math.floor(drag.y0), Math.ceil(drag.x1), Math.ceil(drag.y1)];
  drag = null;
  boxing = false;
  $('box-tool').setAttribute('aria-pressed', 'false');
  photoCanvas.classList.remove('boxing');
  drawPhoto();
  send({ op: 'box', box, cls: $('box-class').value });
});
$('show-masks').addEventListener('change', drawPhoto);

// ------------------------------------------------------------------ the brush
// Paint (or erase) a round brush along a dragged stroke into the mask chosen, or into a
// new mask of a class; the stroke is sent when the button is released (op paint).
const BRUSH_MOST_POINTS = 5000;

function fillBrushMasks(s) {
  const sel = $('brush-mask');
  const keep = sel.value;
  sel.replaceChildren(
    ...s.masks.map((m) => new Option(m.name, m.name)),
    ...CLASSES.map((c) => new Option(`new ${c.replace('_', ' ')} mask`, `new:${c}`)),
  );
  if ([...sel.options].some((o) => o.value === keep)) sel.value = keep;
}

function brushChoice() {
  const v = $('brush-mask').value;
  return v.startsWith('new:') ? { mask: null, cls: v.slice(4) } : { mask: v, cls: null };
}

function brushRadius() {
  const r = Number($('brush-radius').value);
  return Number.isFinite(r) ? Math.round(r) : 0;
}

function brushMessage() {
  const { mask, cls } = brushChoice();
  const what = mask ? `mask ${mask}` : `a new ${cls.replace('_', ' ')} mask`;
  const doing = $('brush-erase').checked ? `erase from ${mask || 'a mask (choose one)'}` : `paint ${what}`;
  $('message').textContent = `Drag on the photo to ${doing} (radius ${brushRadius()} px); Brush again ends it.`;
  $('message').className = '';
}

// The stroke's colour: the mask's own (a new mask's: yellow), dark when it erases.
function brushColour() {
  if ($('brush-erase').checked) return '#202020';
  const { mask } = brushChoice();
  const m = mask && state ? state.masks.find((x) => x.name === mask) : null;
  return m ? m.colour : '#ffd400';
}

function strokePath(g, points, width) {
  g.lineWidth = width;
  g.beginPath();
  g.moveTo(...points[0]);
  for (const p of points.slice(1)) g.lineTo(...p);
  if (points.length === 1) g.lineTo(...points[0]); // a click: a round dot
  g.stroke();
}

function drawBrush(g) {
  const r = Math.max(1, brushRadius());
  g.save();
  if (brush) {
    // The stroke as the server draws it (corrections.brush_stroke: 2 r wide, round
    // ends), in a white outline so that it shows over its own mask's tint.
    g.lineCap = 'round';
    g.lineJoin = 'round';
    g.strokeStyle = '#ffffff';
    strokePath(g, brush, 2 * r + 2 * Math.max(1, photoCanvas.width / 400));
    g.globalAlpha = 0.75;
    g.strokeStyle = brushColour();
    strokePath(g, brush, 2 * r);
  }
  const at = brush ? brush[brush.length - 1] : brushAt;
  if (at) {
    g.globalAlpha = 1;
    g.lineWidth = Math.max(1, photoCanvas.width / 400);
    g.strokeStyle = '#ffffff';
    g.beginPath();
    g.arc(...at, r, 0, 2 * Math.PI);
    g.stroke();
  }
  g.restore();
}

function stopBrush() {
  brushing = false;
  brush = null;
  brushAt = null;
  $('brush-tool').setAttribute('aria-pressed', 'false');
  photoCanvas.classList.remove('brushing');
  drawPhoto();
}

async function sendBrush(points) {
  const choice = brushChoice();
  const before = new Set(state.masks.map((m) => m.name));
  const round = (p) => [Math.round(p[0] * 10) / 10, Math.round(p[1] * 10) / 10];
  const s = await send({
    op: 'paint',
    ...choice,
    points: points.map(round),
    radius: brushRadius(),
    erase: $('brush-erase').checked,
  });
  if (s && !s.error && choice.mask === null) {
    // The next strokes go on painting the mask this one made.
    const made = s.masks.find((m) => !before.has(m.name) && m.cls === choice.cls);
    if (made) $('brush-mask').value = made.name;
  }
}

$('brush-tool').addEventListener('click', () => {
  if (brushing) {
    stopBrush();
    $('message').textContent = '';
    return;
  }
  if (sweep) stopSweep();
  boxing = false;
  $('box-tool').setAttribute('aria-pressed', 'false');
  photoCanvas.classList.remove('boxing');
  brushing = true;
  $('brush-tool').setAttribute('aria-pressed', 'true');
  photoCanvas.classList.add('brushing');
  brushMessage();
});
for (const id of ['brush-mask', 'brush-erase', 'brush-radius']) {
  $(id).addEventListener('change', () => {
    if (brushing) brushMessage();
  });
}
photoCanvas.addEventListener('pointerdown', (e) => {
  if (!brushing || document.body.dataset.state === 'busy') return;
  brush = [photoPoint(e)];
  photoCanvas.setPointerCapture(e.pointerId);
  drawPhoto();
});
photoCanvas.addEventListener('pointermove', (e) => {
  if (!brushing) return;
  const p = photoPoint(e);
  brushAt = p;
  if (brush) {
    const last = brush[brush.length - 1];
    if (Math.hypot(p[0] - last[0], p[1] - last[1]) >= 1 && brush.length < BRUSH_MOST_POINTS) brush.push(p);
  }
  drawPhoto();
});
photoCanvas.addEventListener('pointerup', (e) => {
  if (!brush) return;
  const p = photoPoint(e);
  const last = brush[brush.length - 1];
  if (Math.hypot(p[0] - last[0], p[1] - last[1]) >= 0.5 && brush.length < BRUSH_MOST_POINTS) brush.push(p);
  const points = brush;
  brush = null;
  drawPhoto();
  sendBrush(points);
});
photoCanvas.addEventListener('pointerleave', () => {
  if (!brushing || brush) return;
  brushAt = null;
  drawPhoto();
});

// ------------------------------------------------------------------ the 3D view
const view = $('view3d');
let renderer = null;
const scene = new THREE.Scene();
scene.background = new THREE.Color(0xe9ecef);
scene.add(new THREE.HemisphereLight(0xffffff, 0x555555, 2.2));
const sun = new THREE.DirectionalLight(0xffffff, 1.8);
scene.add(sun);
const camera = new THREE.PerspectiveCamera(35, 1, 0.1, 1e5);
camera.up.set(0, 0, 1); // the part graph's world: Z up, mm
let controls = null;
let model = null;
try {
  renderer = new THREE.WebGLRenderer({ canvas: view, antialias: true, preserveDrawingBuffer: true });
  controls = new OrbitControls(camera, view);
  controls.addEventListener('change', render);
  new ResizeObserver(resize).observe(view);
} catch (err) {
  view.replaceWith(Object.assign(document.createElement('p'), { textContent: `The 3D view needs WebGL (${err.message}).` }));
}

function resize() {
  const w = view.clientWidth;
  const h = view.clientHeight;
  if (!renderer || !w || !h) return;
  renderer.setSize(w, h, false);
  camera.aspect = w / h;
  camera.updateProjectionMatrix();
  render();
}

function render() {
  if (renderer) renderer.render(scene, camera);
}

function loadModel(v) {
  if (!renderer) return;
  new GLTFLoader().load(
    `/files/model.glb?v=${v}`,
    (gltf) => {
      if (v !== shownVersion) return;
      const first = model === null;
      if (model) scene.remove(model);
      model = gltf.scene;
      scene.add(model);
      if (first) frame(model);
      render();
      view.dataset.loaded = String(v);
    },
    undefined,
    (err) => show(state, null, `The 3D view could not read model.glb (${err.message || err}).`),
  );
}

function frame(object) {
  const box = new THREE.Box3().setFromObject(object);
  const centre = box.getCenter(new THREE.Vector3());
  const size = box.getSize(new THREE.Vector3()).length();
  const dir = new THREE.Vector3(1.0, -1.6, 0.9).normalize();
  camera.position.copy(centre).addScaledVector(dir, size * 1.6);
  camera.near = size / 100;
  camera.far = size * 100;
  camera.updateProjectionMatrix();
  sun.position.copy(camera.position).add(new THREE.Vector3(0, 0, size));
  controls.target.copy(centre);
  controls.update();
}

// ------------------------------------------------------------------ the buttons
$('undo').addEventListener('click', () => send({ op: 'undo' }));
$('redo').addEventListener('click', () => send({ op: 'redo' }));
$('save').addEventListener('click', () => send({ op: 'save' }));
$('revert').addEventListener('click', () => send({ op: 'revert' }));
$('dimension').addEventListener('submit', (e) => {
  e.preventDefault();
  const text = $('dim-mm').value.trim();
  const mm = text === '' ? null : Number(text);
  send({ op: 'dimension', part: $('dim-part').value, measure: $('dim-measure').value, mm: Number.isFinite(mm) ? mm : null });
});

$('edit').addEventListener('submit', (e) => {
  e.preventDefault();
  send({ op: 'edit', part: $('edit-part').value, operation: $('edit-op').value, args: $('edit-args').value });
});

refresh().then(() => setBusy(false), (err) => show(state, null, `The studio did not answer (${err.message}).`));
