// The unigesture viewer: plays a BVH with its audio in sync (the audio clock drives the
// animation), generates from an uploaded WAV through `unigesture serve`'s API, and offers the
// result for download. Draws with WebGL (three.js) and falls back to a 2-D canvas without it.
//
// `window.unigesture` holds the playback state (frame, time, playing, renderer, generations) and
// what was loaded (its up axis and the figure's extent at the first frame) for scripts and the
// browser tests.

import {
  AnimationMixer, Box3, BVHLoader, Color, CylinderGeometry, DirectionalLight, GridHelper, Group,
  HemisphereLight, Mesh, MeshStandardMaterial, OrbitControls, PerspectiveCamera, Quaternion, Scene,
  SphereGeometry, Vector3, WebGLRenderer,
} from './vendor/three-bundle.js';

const $ = (id) => document.getElementById(id);
const audio = $('audio');
const stage = $('stage');
const state = (window.unigesture = {
  ready: false, loaded: null, frame: 0, frames: 0, time: 0, duration: 0, fps: 30,
  playing: false, renderer: null, generations: 0, error: null,
  live: { on: false, frames: 0, frame: -1, latency: null, pose: null },
});

const COLORS = { left: 0x2e68b2, right: 0xde7a26, centre: 0x48484e };
const side = (name) => {
  const n = name.toLowerCase();
  if (n.startsWith('left') || n.startsWith('l_')) return 'left';
  if (n.startsWith('right') || n.startsWith('r_')) return 'right';
  return 'centre';
};

// ---- drawing -----------------------------------------------------------------------------

class GlView {
  constructor(container) {
    this.renderer = new WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
    this.renderer.setPixelRatio(window.devicePixelRatio || 1);
    container.appendChild(this.renderer.domElement);
    this.scene = new Scene();
    this.scene.background = new Color(0xf6f6f3);
    this.scene.add(new HemisphereLight(0xffffff, 0x9a9a90, 2.2));
    const sun = new DirectionalLight(0xffffff, 1.6);
    sun.position.set(150, 400, 250);
    this.scene.add(sun);
    this.grid = new GridHelper(400, 20, 0xb8b8b0, 0xdcdcd6);
    this.scene.add(this.grid);
    this.camera = new PerspectiveCamera(35, 1, 1, 5000);
    this.controls = new OrbitControls(this.camera, this.renderer.domElement);
    this.figure = new Group();
    this.scene.add(this.figure);
    this.materials = Object.fromEntries(
      Object.entries(COLORS).map(([k, c]) => [k, new MeshStandardMaterial({ color: c, roughness: 0.6 })]));
    this.cylinder = new CylinderGeometry(1, 1, 1, 10);
    this.cylinder.translate(0, 0.5, 0);
    this.sphere = new SphereGeometry(1, 16, 12);
  }

  setBones(bones, height) {
    this.figure.clear();
    const r = Math.max(height * 0.018, 0.5);
    this.limbs = bones.map((b) => {
      const mesh = new Mesh(this.cylinder, this.materials[b.side]);
      mesh.scale.set(r, 1, r);
      this.figure.add(mesh);
      return mesh;
    });
    this.joints = bones.map((b) => {
      const mesh = new Mesh(this.sphere, this.materials[b.side]);
      const size = b.head ? r * 4.2 : r * 1.15;
      mesh.scale.set(size, size, size);
      this.figure.add(mesh);
      return mesh;
    });
    this.grid.scale.setScalar(Math.max(height / 180, 0.01));
  }

  frame(centre, height) {
    this.controls.target.copy(centre);
    this.camera.position.set(centre.x + height * 0.9, centre.y + height * 0.25, centre.z + height * 2.6);
    this.camera.near = height * 0.01;
    this.camera.far = height * 50;
    this.camera.updateProjectionMatrix();
    this.controls.update();
  }

  draw(segments) {
    const up = new Vector3(0, 1, 0);
    const dir = new Vector3();
    const q = new Quaternion();
    segments.forEach(([a, b, bone], i) => {
      const limb = this.limbs[i];
      const joint = this.joints[i];
      joint.position.copy(b);
      dir.subVectors(b, a);
      const len = dir.length();
      limb.visible = len > 1e-6;
      joint.visible = bone.head || len > 1e-6;
      if (!limb.visible) return;
      q.setFromUnitVectors(up, dir.divideScalar(len));
      limb.position.copy(a);
      limb.quaternion.copy(q);
      limb.scale.y = len;
    });
    this.renderer.render(this.scene, this.camera);
  }

  resize(w, h) {
    this.renderer.setSize(w, h, false);
    this.camera.aspect = w / Math.max(h, 1);
    this.camera.updateProjectionMatrix();
  }
}

class CanvasView {
  constructor(container) {
    this.canvas = document.createElement('canvas');
    container.appendChild(this.canvas);
    this.ctx = this.canvas.getContext('2d');
  }
  setBones() {}
  frame(centre, height) {
    this.centre = centre;
    this.height = height;
  }
  draw(segments) {
    const { ctx, canvas } = this;
    ctx.fillStyle = '#f6f6f3';
    ctx.fillRect(0, 0, canvas.width, canvas.height);
    if (!this.centre) return;
    const s = (0.8 * canvas.height) / this.height;
    const px = (p) => [canvas.width / 2 + s * (p.x - this.centre.x), canvas.height / 2 - s * (p.y - this.centre.y)];
    ctx.lineCap = 'round';
    ctx.lineWidth = Math.max(2, s * 3.2);
    for (const [a, b, bone] of segments) {
      ctx.strokeStyle = '#' + COLORS[bone.side].toString(16).padStart(6, '0');
      ctx.beginPath();
      ctx.moveTo(...px(a));
      ctx.lineTo(...px(b));
      ctx.stroke();
      if (bone.head) {
        ctx.beginPath();
        ctx.arc(...px(b), s * 9, 0, 2 * Math.PI);
        ctx.fillStyle = ctx.strokeStyle;
        ctx.fill();
      }
    }
  }
  resize(w, h) {
    this.canvas.width = w;
    this.canvas.height = h;
  }
}

let view;
try {
  view = new GlView(stage);
  state.renderer = 'webgl';
} catch (e) {
  console.warn('WebGL is unavailable, drawing in 2-D:', e.message);
  view = new CanvasView(stage);
  state.renderer = '2d';
}

function resize() {
  const r = stage.getBoundingClientRect();
  view.resize(Math.max(1, Math.floor(r.width)), Math.max(1, Math.floor(r.height)));
}
window.addEventListener('resize', resize);
resize();

// ---- motion ------------------------------------------------------------------------------

let motion = null; // { root, mixer, bones: [{bone, parent, side, head}], duration, fps, frames }
let clock = { start: 0, offset: 0 }; // used when there is no audio

// The rest pose's upward direction, as `unigesture bvh info` finds it: below the root's chain of
// single children (the hips), the children other than the largest are the legs, and up points
// from the mean of their ends to the hips (for a figure without legs: from the hips to the ends
// of the upper body). The bones are still in their rest pose when this runs.
function restUp(root) {
  root.updateMatrixWorld(true);
  const pos = (b) => b.getWorldPosition(new Vector3());
  const kids = (b) => b.children.filter((c) => c.isBone);
  const size = (b) => (b.name === 'ENDSITE' ? 0 : 1) + kids(b).reduce((n, c) => n + size(c), 0);
  const tips = (b) => (kids(b).length ? kids(b).flatMap(tips) : [pos(b)]);
  const mean = (ps) => ps.reduce((a, p) => a.add(p), new Vector3()).divideScalar(Math.max(ps.length, 1));
  const joints = (b) => kids(b).filter((c) => c.name !== 'ENDSITE');
  let hips = root;
  while (joints(hips).length === 1) hips = joints(hips)[0];
  const children = joints(hips);
  if (!children.length) return new Vector3(0, 1, 0);
  const upper = children.reduce((a, c) => (size(c) >= size(a) ? c : a));
  const legs = children.filter((c) => c !== upper && size(c) >= 2);
  if (!legs.length) return mean(tips(upper)).sub(pos(hips));
  return pos(hips).sub(mean(legs.map((l) => mean(tips(l)))));
}

function loadBvh(text, name, audioUrl) {
  const result = new BVHLoader().parse(text);
  const root = result.skeleton.bones[0];
  const holder = new Group();
  holder.add(root);
  // Files written z up (Blender's exporter) are turned to the viewer's y up.
  const up = restUp(root);
  const zUp = Math.abs(up.z) > Math.abs(up.y) && Math.abs(up.z) > Math.abs(up.x) && up.z > 0;
  if (zUp) holder.rotation.x = -Math.PI / 2;
  holder.updateMatrixWorld(true);
  const mixer = new AnimationMixer(root);
  mixer.clipAction(result.clip).play();
  const bones = result.skeleton.bones
    .filter((b) => b.parent && b.parent.isBone)
    .map((b) => {
      const named = b.name === 'ENDSITE' ? b.parent.name : b.name;
      return { bone: b, parent: b.parent, side: side(named), head: b.parent.name.toLowerCase() === 'head' && b.name === 'ENDSITE' };
    });
  const times = result.clip.tracks[0]?.times ?? [0];
  const fps = times.length > 1 ? 1 / (times[1] - times[0]) : 30;
  motion = { root, holder, mixer, bones, duration: result.clip.duration, fps, frames: times.length };
  // Frame the whole figure at the first frame.
  mixer.setTime(0);
  holder.updateMatrixWorld(true);
  const box = new Box3();
  for (const b of result.skeleton.bones) box.expandByPoint(b.getWorldPosition(new Vector3()));
  const size = box.getSize(new Vector3());
  const height = Math.max(size.y, size.x, 1);
  view.setBones(bones, height);
  view.frame(box.getCenter(new Vector3()), height);
  Object.assign(state, {
    loaded: name, frames: motion.frames, fps, duration: motion.duration, frame: 0, time: 0,
    up: zUp ? 'z' : 'y', extent: [size.x, size.y, size.z],
  });
  $('scrub').max = String(motion.duration);
  if (audioUrl) {
    audio.src = audioUrl;
  } else {
    audio.removeAttribute('src');
    audio.load();
  }
  clock = { start: performance.now(), offset: 0 };
  state.playing = false;
  render(0);
}

function render(t) {
  if (!motion) return;
  const time = Math.min(Math.max(t, 0), motion.duration);
  motion.mixer.setTime(time);
  motion.holder.updateMatrixWorld(true);
  const segments = motion.bones.map((b) => [
    b.parent.getWorldPosition(new Vector3()), b.bone.getWorldPosition(new Vector3()), b,
  ]);
  view.draw(segments);
  state.time = time;
  state.frame = Math.min(Math.floor(time * motion.fps + 1e-6), motion.frames - 1);
  $('clock').textContent = `frame ${state.frame + 1}/${motion.frames} · ${time.toFixed(2)} s`;
  if (document.activeElement !== $('scrub')) $('scrub').value = String(time);
}

// The src attribute, not currentSrc: currentSrc is only set once the browser has picked the source.
const hasAudio = () => audio.hasAttribute('src');

function currentTime() {
  if (hasAudio()) return audio.currentTime;
  if (!state.playing) return clock.offset;
  return clock.offset + (performance.now() - clock.start) / 1000;
}

async function play() {
  if (!motion) return;
  if (hasAudio()) {
    if (audio.ended || audio.currentTime >= motion.duration) audio.currentTime = 0;
    try {
      await audio.play();
    } catch (e) {
      setStatus('Press ▶ to play (the browser blocked autoplay).');
      return;
    }
  } else {
    if (clock.offset >= motion.duration) clock.offset = 0;
    clock.start = performance.now();
  }
  state.playing = true;
  $('play').textContent = '❚❚';
}

function pause() {
  if (hasAudio()) audio.pause();
  else clock.offset = currentTime();
  state.playing = false;
  $('play').textContent = '▶';
}

audio.addEventListener('ended', () => { state.playing = false; $('play').textContent = '▶'; });
audio.addEventListener('pause', () => { state.playing = false; $('play').textContent = '▶'; });

function tick() {
  if (live) {
    drawLive();
  } else if (motion) {
    let t = currentTime();
    if (!hasAudio() && state.playing && t >= motion.duration) {
      clock.offset = motion.duration;
      pause();
      t = motion.duration;
    }
    render(t);
  }
  requestAnimationFrame(tick);
}
requestAnimationFrame(tick);

$('play').addEventListener('click', () => (state.playing ? pause() : play()));
window.addEventListener('keydown', (e) => {
  if (e.code === 'Space' && e.target === document.body) {
    e.preventDefault();
    state.playing ? pause() : play();
  }
});
$('scrub').addEventListener('input', (e) => {
  const t = Number(e.target.value);
  if (hasAudio()) audio.currentTime = t;
  else {
    clock.offset = t;
    clock.start = performance.now();
  }
});

// ---- server ------------------------------------------------------------------------------

function setStatus(text, error = false) {
  $('status').textContent = text;
  $('status').classList.toggle('error', error);
  if (error) state.error = text;
}

function fill(select, values, chosen) {
  select.replaceChildren(...values.map((v) => new Option(String(v), String(v), false, String(v) === String(chosen))));
}

let info = null;

async function init() {
  try {
    info = await (await fetch('/api/info')).json();
  } catch (e) {
    setStatus(`Cannot reach the server: ${e.message}`, true);
    return;
  }
  $('model').textContent = `model: ${info.model}`;
  fill($('skeleton'), info.skeletons, info.skeletons[0]);
  fill($('style'), info.styles, info.defaults.style);
  $('style-to').append(...info.styles.map((s) => new Option(s, s)));
  fill($('steps'), info.steps, info.defaults.steps);
  $('seed').value = info.defaults.seed;
  if (info.initial) {
    const text = await (await fetch(info.initial.bvh)).text();
    loadBvh(text, info.initial.name, info.initial.audio);
    setStatus(`Opened ${info.initial.name}.`);
  } else {
    setStatus('Choose a WAV file and press Generate, or open a BVH.');
  }
  state.ready = true;
}

$('style-to').addEventListener('change', () => { $('gamma').disabled = !$('style-to').value; });
$('gamma').addEventListener('input', () => { $('gamma-value').textContent = Number($('gamma').value).toFixed(2); });

$('generate').addEventListener('click', async () => {
  const file = $('wav').files[0];
  if (!file) return setStatus('Choose a WAV file first.', true);
  if (info && file.size > info.max_upload_bytes) {
    return setStatus(`${file.name} is ${(file.size / 1e6).toFixed(1)} MB; the server takes up to ${(info.max_upload_bytes / 1e6).toFixed(1)} MB.`, true);
  }
  const q = new URLSearchParams({
    skeleton: $('skeleton').value, style: $('style').value, seed: $('seed').value, steps: $('steps').value,
    ik: $('ik').checked ? '1' : '0',
  });
  if ($('style-to').value) {
    q.set('style_to', $('style-to').value);
    q.set('gamma', $('gamma').value);
  }
  $('generate').disabled = true;
  setStatus(`Generating from ${file.name}…`);
  try {
    const response = await fetch(`/api/generate?${q}`, { method: 'POST', body: file, headers: { 'Content-Type': 'audio/wav' } });
    const result = await response.json();
    if (!response.ok) throw new Error(result.error || response.statusText);
    const text = await (await fetch(result.bvh)).text();
    pause();
    loadBvh(text, result.name, URL.createObjectURL(file));
    const link = $('download');
    link.href = `${result.bvh}?download=1`;
    link.download = result.name;
    link.textContent = `Download ${result.name}`;
    link.hidden = false;
    state.generations += 1;
    let line = `${result.frames} frames (${result.seconds.toFixed(2)} s of speech) in ${result.elapsed.toFixed(2)} s.`;
    if (result.foot_skating) line += `\nFoot skating ${result.foot_skating[0].toFixed(2)} → ${result.foot_skating[1].toFixed(2)} cm/s.`;
    setStatus(line);
    await play();
  } catch (e) {
    setStatus(`Generation failed: ${e.message}`, true);
  } finally {
    $('generate').disabled = false;
  }
});

$('bvh-file').addEventListener('change', async () => {
  const file = $('bvh-file').files[0];
  if (!file) return;
  try {
    const audioFile = $('audio-file').files[0];
    pause();
    loadBvh(await file.text(), file.name, audioFile ? URL.createObjectURL(audioFile) : null);
    $('download').hidden = true;
    setStatus(`Opened ${file.name}${audioFile ? ` with ${audioFile.name}` : ''}.`);
  } catch (e) {
    setStatus(`${file.name}: ${e.message}`, true);
  }
});

$('audio-file').addEventListener('change', () => {
  const f = $('audio-file').files[0];
  if (f && motion) {
    pause();
    audio.src = URL.createObjectURL(f);
  }
});

// ---- live mode ---------------------------------------------------------------------------
//
// The microphone's samples go to the server over a WebSocket (`/api/live`) as 32-bit floats at
// the audio context's rate; the server streams frames back as it makes them. The figure shows
// the newest frame; the latency is the time from sending the speech of a frame's instant to
// receiving that frame (median of the last 30 frames).

let live = null; // { ws, context, source, processor, stream, bones, sent: [[samples, ms]], latencies, positions }

function drawLive() {
  const p = live.positions;
  if (!p || !live.bones) return;
  const v = (i) => new Vector3(p[i][0], p[i][1], p[i][2]);
  view.draw(live.bones.map((b) => [v(b.parent), v(b.joint), b]));
}

function liveSkeleton(message) {
  const joints = message.joints;
  live.bones = joints
    .map((j, i) => ({ joint: i, parent: j.parent, side: side(j.name), head: j.name.toLowerCase() === 'head' }))
    .filter((b) => b.parent >= 0);
}

function liveFrames(frames) {
  const now = performance.now();
  for (const f of frames) {
    // When the speech of this frame's instant was sent.
    const sample = f.time * live.rate;
    while (live.sent.length > 1 && live.sent[1][0] <= sample) live.sent.shift();
    const mark = live.sent.find(([n]) => n > sample);
    if (mark) live.latencies.push(now - mark[1]);
  }
  live.latencies = live.latencies.slice(-30);
  const last = frames[frames.length - 1];
  if (!live.framed) {
    // Frame the camera on the first pose.
    const box = new Box3();
    for (const q of last.positions) box.expandByPoint(new Vector3(q[0], q[1], q[2]));
    const size = box.getSize(new Vector3());
    const height = Math.max(size.y, size.x, 1);
    view.setBones(live.bones, height);
    view.frame(box.getCenter(new Vector3()), height);
    live.framed = true;
  }
  live.positions = last.positions;
  const sorted = [...live.latencies].sort((a, b) => a - b);
  const median = sorted.length ? sorted[Math.floor(sorted.length / 2)] : null;
  state.live = { on: true, frames: state.live.frames + frames.length, frame: last.frame, latency: median, pose: last.positions };
  if (median !== null) $('latency').textContent = `${Math.round(median)} ms`;
  $('clock').textContent = `live · frame ${last.frame + 1} · ${last.time.toFixed(2)} s`;
}

async function startLive() {
  let stream;
  try {
    stream = await navigator.mediaDevices.getUserMedia({ audio: { echoCancellation: false, noiseSuppression: false, autoGainControl: false } });
  } catch (e) {
    return setStatus(`No microphone: ${e.message}`, true);
  }
  pause();
  const context = new AudioContext();
  const q = new URLSearchParams({ skeleton: $('skeleton').value, style: $('style').value, seed: $('seed').value, rate: String(context.sampleRate) });
  const ws = new WebSocket(`${location.protocol === 'https:' ? 'wss' : 'ws'}://${location.host}/api/live?${q}`);
  ws.binaryType = 'arraybuffer';
  live = { ws, context, stream, rate: context.sampleRate, sent: [], latencies: [], total: 0, bones: null, positions: null, framed: false };
  // Events of this session that arrive after it stopped (queued audio, late frames) are dropped.
  const session = live;
  state.live = { on: true, frames: 0, frame: -1, latency: null, pose: null };
  ws.onmessage = (e) => {
    const m = JSON.parse(e.data);
    if (m.type === 'skeleton' && live === session) liveSkeleton(m);
    else if (m.type === 'frames' && live === session) liveFrames(m.frames);
    else if (m.type === 'error') setStatus(`Live mode stopped: ${m.error}`, true);
    else if (m.type === 'end') setStatus(`Live session ended: ${m.frames} frames (${m.seconds.toFixed(1)} s of speech).`);
  };
  ws.onerror = () => setStatus('Live mode: the connection failed.', true);
  ws.onclose = () => { if (live && live.ws === ws) stopLive(false); };
  await new Promise((resolve, reject) => { ws.onopen = resolve; setTimeout(() => reject(new Error('timeout')), 10000); })
    .catch((e) => setStatus(`Live mode: cannot connect (${e.message}).`, true));
  if (ws.readyState !== WebSocket.OPEN) return stopLive(false);
  const source = context.createMediaStreamSource(stream);
  const processor = context.createScriptProcessor(1024, 1, 1);
  processor.onaudioprocess = (e) => {
    if (live !== session || ws.readyState !== WebSocket.OPEN) return;
    const samples = e.inputBuffer.getChannelData(0);
    ws.send(new Float32Array(samples).buffer);
    session.total += samples.length;
    session.sent.push([session.total, performance.now()]);
  };
  source.connect(processor);
  processor.connect(context.destination);
  Object.assign(live, { source, processor });
  $('live').textContent = 'Stop Live';
  setStatus('Live: speak, and the figure follows.');
}

function stopLive(tell = true) {
  if (!live) return;
  const { ws, context, stream, processor, source } = live;
  if (tell && ws.readyState === WebSocket.OPEN) ws.send('end');
  if (processor) processor.onaudioprocess = null;
  processor?.disconnect();
  source?.disconnect();
  stream.getTracks().forEach((t) => t.stop());
  context.close();
  live = null;
  state.live = { ...state.live, on: false };
  $('live').textContent = 'Start Live';
  if (motion) render(currentTime());
}

$('live').addEventListener('click', () => (live ? stopLive() : startLive()));

init();
