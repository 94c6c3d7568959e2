// Entry point. A page written by `gestyle view` carries its motions in
// <script type="application/json" id="gestyle-motions">
//   {"motions": [{"name": "...", "bvh": "HIERARCHY...",
//                 "role": "content" | "result" | "style" (optional),
//                 "style": "..." (a result's style clip), "file": "...",
//                 "rig": {"profile": "...", "units": "cm" | "m", "up": "y" | "z"},
//                 "joints": {"Hips": 1, "Hand_L": 9, ...}},
//                ...]}
// where "joints" gives, for each of the model's 21 joints, the index of the
// BVH joint (ROOT/JOINT in file order) that plays it, -1 for one the rig
// lacks. The hands and shoulders are found by it; an entry without it
// (a rig gestyle could not describe, or a file opened with the picker)
// has them found by name patterns.
// </script>
// Without that element the page offers a file picker for local BVH files.
//
// window.gestyleViewer is a read-only handle for scripts and tests.
import { Motion } from './motion.js';
import { ROLES, Viewer } from './viewer.js';

let viewer = null;
let described = Object.freeze([]);
let status = { ready: false, error: null };

function describe(m) {
  return Object.freeze({
    name: m.name,
    role: m.role,
    // The role as the page says it ("stylized result"), and the whole label.
    caption: m.role ? ROLES[m.role] : null,
    label: m.fullName,
    style: m.style,
    file: m.file,
    joints: m.joints.length,
    frames: m.frames,
    fps: m.fps,
    hands: Object.freeze(m.hands.map((b) => b.name)),
    // Model joint -> the joint name playing it, as the page's mapping says;
    // null when the joints were found by name patterns.
    modelJoints: m.model
      ? Object.freeze(Object.fromEntries(Object.entries(m.model).map(([k, b]) => [k, b.name])))
      : null,
    // A root that only projects the body onto the floor, drawn without a
    // bone to its child; null when the root is part of the body.
    groundRoot: m.groundRoot ? m.groundRoot.name : null,
    // The bones drawn, as [parent, child] joint names (end sites ENDSITE).
    bones: Object.freeze(m.links.map(([child, parent]) => Object.freeze([parent.name, child.name]))),
  });
}

const api = {
  get ready() { return status.ready; },
  get error() { return status.error; },
  get motions() { return described; },
  // Timeline frame (0-based) at the highest frame rate among the motions.
  get frame() { return viewer ? viewer.frame : 0; },
  get frameCount() { return viewer ? viewer.frameCount : 0; },
  get fps() { return viewer ? viewer.fps : 0; },
  get time() { return viewer ? viewer.time : 0; },
  get isPlaying() { return viewer ? viewer.playing : false; },
  // What each motion's hand trails are drawn with, read from their materials.
  trails() { return viewer ? viewer.trailStyles() : []; },
  // Each motion's own frame index at the current time.
  motionFrames() { return viewer ? viewer.motions.map((m) => viewer.motionFrame(m)) : []; },
  // What is drawn now, with the clock it was drawn for: per motion, each
  // joint's sphere as [name, [x, y, z]] in the BVH's joint order, each
  // bone's ends ({parent, child, from, to}; end sites ENDSITE), all in world
  // space, and `placement`, the column-major 4x4 that puts the motion's own
  // coordinates in the scene.
  jointWorldPositions() {
    return viewer
      ? { time: viewer.time, playing: viewer.playing, motions: viewer.drawnPose() }
      : null;
  },
  // Per motion: the foot joints that get trails and contact marks, whether
  // those are shown, each joint's contact (0/1) per frame, the end of each
  // trail in world space (null while empty) and the joints marked now.
  feet() { return viewer ? viewer.footState() : []; },
  play() { if (viewer) viewer.play(); },
  pause() { if (viewer) viewer.pause(); },
  seek(frame) { if (viewer) viewer.seekFrame(Number(frame)); },
};
Object.defineProperty(window, 'gestyleViewer', { value: Object.freeze(api), enumerable: true });

function showMessage(app, text) {
  const box = document.createElement('div');
  box.className = 'gv-message';
  box.textContent = text;
  app.append(box);
  return box;
}

function start(app, entries) {
  if (viewer) { viewer.dispose(); viewer = null; }
  described = Object.freeze([]);
  status = { ready: false, error: null };
  try {
    if (entries.length === 0) throw new Error('no motions to show');
    const motions = entries.map((e) => {
      const m = new Motion(String(e.name), String(e.bvh), e.joints);
      m.role = Object.prototype.hasOwnProperty.call(ROLES, e.role) ? e.role : null;
      m.style = m.role === 'result' && e.style != null ? String(e.style) : null;
      m.file = e.file != null ? String(e.file) : null;
      m.fullName = m.role ? `${ROLES[m.role]}: ${m.name}` : m.name;
      return m;
    });
    viewer = new Viewer(app, motions);
    described = Object.freeze(motions.map(describe));
    document.title = `gestyle view: ${motions.map((m) => m.fullName).join(' | ')}`;
    status = { ready: true, error: null };
  } catch (err) {
    const text = err && err.message ? err.message : String(err);
    const webgl = /WebGL/i.test(text);
    status = { ready: false, error: text };
    showMessage(app, webgl
      ? `This browser could not start WebGL, which the viewer needs:\n${text}`
      : `Could not show the motions:\n${text}`);
  }
}

function filePicker(app) {
  const input = document.createElement('input');
  input.type = 'file';
  input.multiple = true;
  input.accept = '.bvh';
  const open = document.createElement('div');
  open.className = 'gv-open';
  const p = document.createElement('p');
  p.textContent = 'Choose two or more BVH files to play them side by side.';
  open.append(p, input);
  app.append(open);
  input.addEventListener('change', async () => {
    const files = [...input.files];
    const entries = await Promise.all(files.map(async (f) => ({
      name: f.name.replace(/\.bvh$/i, ''), bvh: await f.text(),
    })));
    open.classList.remove('gv-open');
    open.classList.add('gv-open-again');
    p.remove();
    app.querySelectorAll('.gv-message').forEach((n) => n.remove());
    start(app, entries);
  });
}

function main() {
  const app = document.getElementById('gestyle-app') || document.body;
  const data = document.getElementById('gestyle-motions');
  if (!data) {
    filePicker(app);
    return;
  }
  let entries;
  try {
    const parsed = JSON.parse(data.textContent);
    entries = Array.isArray(parsed.motions) ? parsed.motions : [];
  } catch (err) {
    status = { ready: false, error: `embedded motions are not valid JSON: ${err.message}` };
    showMessage(app, status.error);
    return;
  }
  start(app, entries);
}

if (document.readyState === 'loading') {
  document.addEventListener('DOMContentLoaded', main);
} else {
  main();
}
