// The live page: one session's skeletons drawn with three.js as the server
// sends them over the session's WebSocket (/v1/sessions/{id}/live).
// World frame as everywhere in voxcap: metres, Z up, floor at z = 0.
import * as THREE from 'three';
import { OrbitControls } from 'three/addons/controls/OrbitControls.js';

// The joints' parents (-1 = root), from the session (Session.joint_parents):
// set by connect() before the first figure is made.
let PARENTS = [];
const COLORS = [0xff6b6b, 0x4dabf7, 0x69db7c, 0xffd43b, 0xda77f2, 0xff922b, 0x3bc9db, 0xf783ac];

const params = new URLSearchParams(location.search);
const hud = {
  title: document.getElementById('title'), state: document.getElementById('state'),
  stats: document.getElementById('stats'), people: document.getElementById('people'),
};

// preserveDrawingBuffer: the browser test reads the drawn pixels back.
const renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
renderer.setPixelRatio(window.devicePixelRatio);
document.getElementById('view').appendChild(renderer.domElement);
const scene = new THREE.Scene();
scene.background = new THREE.Color(0x15181c);
const camera = new THREE.PerspectiveCamera(50, 1, 0.05, 100);
camera.up.set(0, 0, 1);
camera.position.set(3.4, -4.4, 2.7);
const controls = new OrbitControls(camera, renderer.domElement);
controls.target.set(0, 0, 0.9);
controls.update();
scene.add(new THREE.HemisphereLight(0xffffff, 0x303030, 2.2));
const grid = new THREE.GridHelper(10, 20, 0x3a424c, 0x262c33);
grid.rotation.x = Math.PI / 2;  // GridHelper lies in XZ; our floor is XY
scene.add(grid);
scene.add(new THREE.AxesHelper(0.5));

function resize() {
  renderer.setSize(window.innerWidth, window.innerHeight);
  camera.aspect = window.innerWidth / window.innerHeight;
  camera.updateProjectionMatrix();
}
window.addEventListener('resize', resize);
resize();

// One figure per track id: bones as line segments, joints as small spheres.
const figures = new Map();
const jointGeometry = new THREE.SphereGeometry(0.035, 12, 8);
function figure(id) {
  let f = figures.get(id);
  if (f) return f;
  const color = COLORS[(id - 1) % COLORS.length];
  const group = new THREE.Group();
  const positions = new Float32Array((PARENTS.length - 1) * 2 * 3);
  const geometry = new THREE.BufferGeometry();
  geometry.setAttribute('position', new THREE.BufferAttribute(positions, 3));
  const bones = new THREE.LineSegments(geometry, new THREE.LineBasicMaterial({ color, linewidth: 2 }));
  bones.frustumCulled = false;
  group.add(bones);
  const material = new THREE.MeshStandardMaterial({ color, roughness: 0.6 });
  const joints = PARENTS.map(() => { const m = new THREE.Mesh(jointGeometry, material); group.add(m); return m; });
  const marker = new THREE.Mesh(new THREE.RingGeometry(0.18, 0.22, 32),
                                new THREE.MeshBasicMaterial({ color, side: THREE.DoubleSide }));
  group.add(marker);
  scene.add(group);
  f = { group, bones, joints, marker, color, seen: 0 };
  figures.set(id, f);
  return f;
}

function show(result) {
  const present = new Set();
  for (const p of result.people) {
    const id = Number(p.id);
    present.add(id);
    const f = figure(id);
    f.group.visible = true;
    f.seen = performance.now();
    const c = p.centroid || [0, 0, 0];
    f.marker.position.set(c[0], c[1], 0.005);
    const j = p.joints || [];
    const hasSkeleton = j.length === PARENTS.length * 3;
    f.bones.visible = hasSkeleton;
    f.joints.forEach((m, k) => {
      m.visible = hasSkeleton;
      if (hasSkeleton) m.position.set(j[3 * k], j[3 * k + 1], j[3 * k + 2]);
    });
    if (hasSkeleton) {
      const pos = f.bones.geometry.attributes.position.array;
      let o = 0;
      for (let k = 1; k < PARENTS.length; ++k) {
        const a = PARENTS[k];
        pos.set([j[3 * a], j[3 * a + 1], j[3 * a + 2], j[3 * k], j[3 * k + 1], j[3 * k + 2]], o);
        o += 6;
      }
      f.bones.geometry.attributes.position.needsUpdate = true;
    }
  }
  for (const [id, f] of figures) if (!present.has(id)) f.group.visible = false;
}

// Frame rate over the last results, and the server's own latency.
const arrivals = [];
let frames = 0;
function updateHud(result) {
  const now = performance.now();
  arrivals.push(now);
  while (arrivals.length > 30) arrivals.shift();
  const fps = arrivals.length > 1 ? (arrivals.length - 1) * 1000 / (now - arrivals[0]) : 0;
  const t = result.timings || {};
  hud.stats.textContent = `frame ${result.frame}  ·  ${fps.toFixed(1)} fps  ·  server ${Number(t.total_ms || 0).toFixed(0)} ms` +
    (Number(result.dropped_frames) ? `  ·  dropped ${result.dropped_frames}` : '');
  hud.people.replaceChildren();
  for (const p of result.people) {
    const s = document.createElement('span');
    const dot = document.createElement('i');
    dot.style.background = '#' + COLORS[(Number(p.id) - 1) % COLORS.length].toString(16).padStart(6, '0');
    s.append(dot, `person ${p.id}`);
    hud.people.appendChild(s);
  }
  document.body.dataset.frames = String(++frames);
  document.body.dataset.people = String(result.people.filter((p) => (p.joints || []).length).length);
}

async function pickSession() {
  if (params.get('session')) return params.get('session');
  // No session named: wait for the newest open one.
  for (;;) {
    try {
      const r = await fetch('/v1/sessions');
      const j = await r.json();
      const open = (j.sessions || []).filter((s) => s.state === 'SESSION_OPEN');
      if (open.length) return open[open.length - 1].id;
      hud.state.textContent = 'waiting for a session…';
    } catch (e) {
      hud.state.textContent = `server unreachable: ${e.message}`;
    }
    await new Promise((r) => setTimeout(r, 1000));
  }
}

// The session's skeleton tree; null when the server does not answer.
async function fetchParents(id, token) {
  try {
    const r = await fetch(`/v1/sessions/${id}` + (token ? `?token=${encodeURIComponent(token)}` : ''));
    if (!r.ok) return null;
    const s = await r.json();
    return Array.isArray(s.joint_parents) && s.joint_parents.length ? s.joint_parents : null;
  } catch (e) {
    return null;
  }
}

async function connect() {
  const id = await pickSession();
  hud.title.textContent = `session ${id}`;
  const parents = await fetchParents(id, params.get('token'));
  if (!parents) {
    hud.state.textContent = `session ${id}: no skeleton description; retrying…`;
    setTimeout(connect, 2000);
    return;
  }
  if (parents.length !== PARENTS.length) {
    // A new tree: figures made for the old one are dropped.
    for (const f of figures.values()) scene.remove(f.group);
    figures.clear();
  }
  PARENTS = parents;
  const proto = location.protocol === 'https:' ? 'wss' : 'ws';
  const token = params.get('token');
  const url = `${proto}://${location.host}/v1/sessions/${id}/live` + (token ? `?token=${encodeURIComponent(token)}` : '');
  const ws = new WebSocket(url, ['voxcap']);
  ws.onopen = () => { hud.state.textContent = 'live'; };
  ws.onmessage = (e) => {
    const result = JSON.parse(e.data);
    if (result.error && result.error.code) {
      hud.state.textContent = `frame ${result.frame}: ${result.error.message}`;
      return;
    }
    hud.state.textContent = 'live';
    show(result);
    updateHud(result);
  };
  ws.onclose = (e) => {
    // A session named in the address ends with it; otherwise follow the
    // next session that opens (the demo streams one after another).
    const closed = e.code === 1000;
    hud.state.textContent = closed ? 'session closed' : `disconnected (${e.code}); retrying…`;
    if (!closed || !params.get('session')) setTimeout(connect, closed ? 500 : 2000);
  };
}

function animate() {
  controls.update();
  renderer.render(scene, camera);
  requestAnimationFrame(animate);
}
animate();
connect();
