// Browser test of what the viewer draws while a clip plays: every joint
// sphere and bone end, read from the page, must sit where the clip's own
// forward kinematics puts it: at a time between two frames while playing
// (each joint's rotation slerped between them), at an exact frame, and
// paused between frames. The expected positions come from this file's own
// BVH reader and FK, not from three.js. Also checks the foot trails and
// contact marks against the same FK.
//
// The pages are the built viewer with the motions filled in as `gestyle
// view` does it, so the test needs no C++ build: a bundled Bandai clip (six
// channels a joint, positions replacing OFFSETs, with the page's joint
// mapping) and a Mixamo-style clip written here (rotations only, so the
// rest pose is a T-pose, ':' in the joint names, no mapping).
//
// Environment (set by tests/CMakeLists.txt):
//   GESTYLE_SOURCE_DIR  the source tree (bundled data, viewer/node_modules)
//   GESTYLE_VIEWER_DIR  the built viewer (gestyle-viewer.html)
//   GESTYLE_TEST_OUT    where pages and screenshots are written
import assert from 'node:assert/strict';
import fs from 'node:fs';
import { createRequire } from 'node:module';
import os from 'node:os';
import path from 'node:path';
import { after, before, test } from 'node:test';
import { fileURLToPath, pathToFileURL } from 'node:url';

const here = path.dirname(fileURLToPath(import.meta.url));
const SOURCE = process.env.GESTYLE_SOURCE_DIR || path.resolve(here, '../..');
const VIEWER_DIR = process.env.GESTYLE_VIEWER_DIR || path.join(SOURCE, 'build/viewer');
const OUT = process.env.GESTYLE_TEST_OUT || fs.mkdtempSync(path.join(os.tmpdir(), 'gestyle-viewer-'));
const CHROMIUM = '/usr/bin/chromium';
const MARKER = '<!--gestyle:motions-->';
// Drawn joints may differ from the FK by this fraction of the figure's
// height (float32 buffers; three.js lerps very small rotations).
const TOLERANCE = 1e-3;
// The contact rule the viewer documents (viewer/src/motion.js contactsOf):
// height within the joint's 5th percentile + 0.018 h, horizontal speed
// below 0.15 h per second. Frames this close to either threshold (as a
// fraction of it) are not compared, so float32 rounding cannot flip them.
const CONTACT = { height: 0.018, speed: 0.15, margin: 0.02 };
const MODEL_JOINTS = [
  'Hips', 'Spine', 'Chest', 'Neck', 'Head',
  'Shoulder_L', 'UpperArm_L', 'LowerArm_L', 'Hand_L',
  'Shoulder_R', 'UpperArm_R', 'LowerArm_R', 'Hand_R',
  'UpperLeg_L', 'LowerLeg_L', 'Foot_L', 'Toes_L',
  'UpperLeg_R', 'LowerLeg_R', 'Foot_R', 'Toes_R',
];

const { chromium } = createRequire(path.join(SOURCE, 'viewer/package.json'))('playwright-core');

// ---- BVH and forward kinematics, independent of the viewer and three.js.

// {joints: [{name, parent, offset, channels, endSite}], frames, frameTime,
//  values: per frame, the channel values}. Parents come before children.
function parseBvh(text) {
  const tokens = text.split(/\s+/).filter((t) => t.length > 0);
  let at = 0;
  const next = () => tokens[at++];
  const joints = [];
  const readJoint = (parent) => {
    const name = next();
    assert.equal(next(), '{');
    const joint = { name, parent, offset: null, channels: [], endSite: null };
    const index = joints.push(joint) - 1;
    for (;;) {
      const t = next();
      if (t === 'OFFSET') {
        joint.offset = [Number(next()), Number(next()), Number(next())];
      } else if (t === 'CHANNELS') {
        const n = Number(next());
        for (let k = 0; k < n; ++k) joint.channels.push(next());
      } else if (t === 'JOINT') {
        readJoint(index);
      } else if (t === 'End') {
        assert.equal(next(), 'Site');
        assert.equal(next(), '{');
        assert.equal(next(), 'OFFSET');
        joint.endSite = [Number(next()), Number(next()), Number(next())];
        assert.equal(next(), '}');
      } else if (t === '}') {
        return;
      } else {
        throw new Error(`unexpected BVH token ${t}`);
      }
    }
  };
  assert.equal(next(), 'HIERARCHY');
  assert.equal(next(), 'ROOT');
  readJoint(-1);
  assert.equal(next(), 'MOTION');
  assert.equal(next(), 'Frames:');
  const frames = Number(next());
  assert.equal(`${next()} ${next()}`, 'Frame Time:');
  const frameTime = Number(next());
  const width = joints.reduce((n, j) => n + j.channels.length, 0);
  const values = [];
  for (let f = 0; f < frames; ++f) {
    values.push(tokens.slice(at, at + width).map(Number));
    at += width;
  }
  assert.equal(values.at(-1).length, width, 'complete last frame');
  return { joints, frames, frameTime, values };
}

// Quaternions as [w, x, y, z].
function qmul(a, b) {
  return [
    a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
    a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
    a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
    a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0],
  ];
}

function qrotate(q, v) {
  const r = qmul(qmul(q, [0, ...v]), [q[0], -q[1], -q[2], -q[3]]);
  return [r[1], r[2], r[3]];
}

function qaxis(axis, degrees) {
  const h = (degrees * Math.PI) / 360;
  const q = [Math.cos(h), 0, 0, 0];
  q[1 + axis] = Math.sin(h);
  return q;
}

function slerp(a, b, t) {
  let dot = a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3];
  if (dot < 0) { b = b.map((x) => -x); dot = -dot; }
  if (dot > 1 - 1e-12) return a;
  const theta = Math.acos(Math.min(1, dot));
  const s = Math.sin((1 - t) * theta) / Math.sin(theta);
  const u = Math.sin(t * theta) / Math.sin(theta);
  return a.map((x, k) => s * x + u * b[k]);
}

// Per joint at integer frame f: the local rotation (channels composed in
// their order, as BVH defines) and translation (position channels replace
// the OFFSET, as gestyle reads them).
function localPose(bvh, f) {
  let c = 0;
  return bvh.joints.map((j) => {
    let q = [1, 0, 0, 0];
    const p = [...j.offset];
    let positions = false;
    for (const ch of j.channels) {
      const value = bvh.values[f][c++];
      const axis = 'XYZ'.indexOf(ch[0].toUpperCase());
      if (/position$/i.test(ch)) {
        if (!positions) { p.fill(0); positions = true; }
        p[axis] = value;
      } else {
        q = qmul(q, qaxis(axis, value));
      }
    }
    return { q, p };
  });
}

// World positions of every joint (by index) and end site (by its joint's
// index) at fractional frame f: translation lerped and rotation slerped
// between the frames either side, composed down the hierarchy.
// `rotate` false leaves every joint unrotated (what a bone with an identity
// quaternion shows).
function forwardKinematics(bvh, f, rotate = true) {
  const clamped = Math.min(Math.max(f, 0), bvh.frames - 1);
  const i0 = Math.floor(clamped);
  const i1 = Math.min(i0 + 1, bvh.frames - 1);
  const a = clamped - i0;
  const l0 = localPose(bvh, i0);
  const l1 = localPose(bvh, i1);
  const rot = [];
  const joints = [];
  const ends = new Map();
  bvh.joints.forEach((j, k) => {
    const q = rotate ? slerp(l0[k].q, l1[k].q, a) : [1, 0, 0, 0];
    const p = l0[k].p.map((x, d) => x + a * (l1[k].p[d] - x));
    if (j.parent < 0) {
      rot.push(q);
      joints.push(p);
    } else {
      const r = rot[j.parent];
      rot.push(qmul(r, q));
      joints.push(qrotate(r, p).map((x, d) => x + joints[j.parent][d]));
    }
    if (j.endSite) {
      ends.set(k, qrotate(rot[k], j.endSite).map((x, d) => x + joints[k][d]));
    }
  });
  return { joints, ends };
}

function transform(m, p) {
  return [0, 1, 2].map((r) => m[r] * p[0] + m[4 + r] * p[1] + m[8 + r] * p[2] + m[12 + r]);
}

const distance = (a, b) => Math.hypot(a[0] - b[0], a[1] - b[1], a[2] - b[2]);

// The vertical extent of every joint and end site over the clip.
function heightOf(bvh) {
  let lo = Infinity, hi = -Infinity;
  for (let f = 0; f < bvh.frames; ++f) {
    const { joints, ends } = forwardKinematics(bvh, f);
    for (const p of [...joints, ...ends.values()]) { lo = Math.min(lo, p[1]); hi = Math.max(hi, p[1]); }
  }
  return hi - lo;
}

// ---- The clips.

// A Mixamo-style rig (cm, Y up) stepping in place: rotations only below
// the hips, the arms out in a T at rest, limbs turning by up to ~20 degrees
// a frame so that interpolation shows.
function mixamoBvh(frames) {
  const P = 'mixamorig:';
  const joints = [
    { name: 'Hips', parent: null, offset: [0, 100, 0] },
    { name: 'Spine', parent: 'Hips', offset: [0, 10, 0] },
    { name: 'Spine1', parent: 'Spine', offset: [0, 12, 0] },
    { name: 'Neck', parent: 'Spine1', offset: [0, 15, 0] },
    { name: 'Head', parent: 'Neck', offset: [0, 10, 0], end: [0, 18, 0] },
  ];
  for (const [side, x] of [['Left', 1], ['Right', -1]]) {
    joints.push(
      { name: `${side}Shoulder`, parent: 'Spine1', offset: [6 * x, 12, 0] },
      { name: `${side}Arm`, parent: `${side}Shoulder`, offset: [12 * x, 0, 0] },
      { name: `${side}ForeArm`, parent: `${side}Arm`, offset: [26 * x, 0, 0] },
      { name: `${side}Hand`, parent: `${side}ForeArm`, offset: [25 * x, 0, 0], end: [8 * x, 0, 0] },
      { name: `${side}UpLeg`, parent: 'Hips', offset: [9 * x, -6, 0] },
      { name: `${side}Leg`, parent: `${side}UpLeg`, offset: [0, -42, 0] },
      { name: `${side}Foot`, parent: `${side}Leg`, offset: [0, -42, 0] },
      { name: `${side}ToeBase`, parent: `${side}Foot`, offset: [0, -7, 12], end: [0, 0, 6] });
  }
  // Channel orders differ between joints, as they do between exporters.
  const orders = ['Zrotation Xrotation Yrotation', 'Xrotation Yrotation Zrotation',
    'Yrotation Zrotation Xrotation'];
  const lines = ['HIERARCHY'];
  const order = [];  // the joints in file order, which the frames follow
  const write = (j, depth) => {
    order.push(j);
    const pad = '  '.repeat(depth);
    const root = j.parent === null;
    lines.push(`${pad}${root ? 'ROOT' : 'JOINT'} ${P}${j.name}`, `${pad}{`,
      `${pad}  OFFSET ${j.offset.join(' ')}`,
      `${pad}  CHANNELS ${root ? '6 Xposition Yposition Zposition' : 3} ${orders[joints.indexOf(j) % 3]}`);
    if (j.end) lines.push(`${pad}  End Site`, `${pad}  {`, `${pad}    OFFSET ${j.end.join(' ')}`, `${pad}  }`);
    for (const k of joints.filter((c) => c.parent === j.name)) write(k, depth + 1);
    lines.push(`${pad}}`);
  };
  write(joints[0], 0);
  lines.push('MOTION', `Frames: ${frames}`, 'Frame Time: 0.04');
  for (let f = 0; f < frames; ++f) {
    const phase = (2 * Math.PI * f) / 16;
    const lift = (s) => Math.max(0, Math.sin(phase + (s === 'Left' ? 0 : Math.PI)));
    const angles = (name) => {  // degrees about [x, y, z]
      const side = name.startsWith('Left') ? 'Left' : 'Right';
      const sign = side === 'Left' ? 1 : -1;
      // Turning slowly enough that a planted foot stays put.
      if (name === 'Hips') return [0, 10 * Math.sin(phase / 4), 0];
      if (name === 'Spine1') return [10 * Math.sin(phase), 20 * Math.sin(phase), 0];
      if (name === 'Head') return [15 * Math.cos(phase), 30 * Math.sin(phase / 2), 0];
      if (name.endsWith('Arm') && !name.endsWith('ForeArm')) {
        return [40 * Math.sin(phase), 30 * Math.cos(phase), sign * -50 * (1 + Math.sin(phase)) / 2];
      }
      if (name.endsWith('ForeArm')) return [0, sign * 60 * (1 + Math.cos(phase)) / 2, 0];
      if (name.endsWith('Hand')) return [45 * Math.sin(2 * phase), 0, 20 * Math.cos(phase)];
      if (name.endsWith('UpLeg')) return [-70 * lift(side), 0, 0];
      if (name.endsWith('Leg')) return [100 * lift(side), 0, 0];
      if (name.endsWith('Foot')) return [-30 * lift(side), 0, 0];
      return [0, 0, 0];
    };
    const values = [];
    for (const j of order) {
      if (j.parent === null) values.push(Math.sin(phase / 4), 100 + Math.cos(2 * phase), 0);
      const [x, y, z] = angles(j.name);
      const byAxis = { X: x, Y: y, Z: z };
      for (const ch of orders[joints.indexOf(j) % 3].split(' ')) values.push(byAxis[ch[0]].toFixed(4));
    }
    lines.push(values.join(' '));
  }
  return `${lines.join('\n')}\n`;
}

const bandaiText = fs.readFileSync(
  path.join(SOURCE, 'data/bandai-namco-1/content/dataset-1_bye_normal_001.bvh'), 'utf8');
const mixamoText = mixamoBvh(90);
const CLIPS = [
  { name: 'bye normal', text: bandaiText, mapped: true },
  { name: 'mixamo steps', text: mixamoText, mapped: false },
].map((c) => {
  const bvh = parseBvh(c.text);
  return { ...c, bvh, height: heightOf(bvh) };
});

// The built viewer with `clips` filled in, as `gestyle view` writes it:
// the Bandai clip with its joint mapping (the model joint names are its
// own), the other without.
function writePage(file, clips) {
  const template = fs.readFileSync(path.join(VIEWER_DIR, 'gestyle-viewer.html'), 'utf8');
  const motions = clips.map((c) => {
    const entry = { name: c.name, bvh: c.text };
    if (c.mapped) {
      const names = c.bvh.joints.map((j) => j.name);
      entry.joints = Object.fromEntries(MODEL_JOINTS.map((n) => [n, names.indexOf(n)]));
    }
    return entry;
  });
  const json = JSON.stringify({ generator: 'viewer_motion.test.mjs', motions }).replace(/</g, '\\u003c');
  assert.equal(template.split(MARKER).length, 2, `${MARKER} once in the built page`);
  fs.writeFileSync(file, template.replace(MARKER,
    () => `<script type="application/json" id="gestyle-motions">${json}</script>`));
}

// ---- The browser.

let context;
let userDataDir;
let page;
let pageErrors = [];
let requests = [];
const viewHtml = path.join(OUT, 'view-motion.html');

before(async () => {
  fs.mkdirSync(OUT, { recursive: true });
  assert.ok(fs.existsSync(CHROMIUM), `${CHROMIUM} is missing (apt-get install chromium)`);
  writePage(viewHtml, CLIPS);
  userDataDir = fs.mkdtempSync(path.join(os.tmpdir(), 'gestyle-chromium-'));
  context = await chromium.launchPersistentContext(userDataDir, {
    executablePath: CHROMIUM,
    headless: true,
    viewport: { width: 1280, height: 720 },
    args: [
      '--headless', '--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run',
      '--disable-background-networking', '--disable-component-update', '--disable-sync',
    ],
  });
  page = context.pages()[0] || (await context.newPage());
  page.on('pageerror', (e) => pageErrors.push(e.message));
  page.on('request', (r) => requests.push(r.url()));
  await page.goto(pathToFileURL(viewHtml).href);
  await page.waitForFunction(
    () => window.gestyleViewer && (window.gestyleViewer.ready || window.gestyleViewer.error),
    null, { timeout: 30000 });
  const error = await page.evaluate(() => window.gestyleViewer.error);
  assert.equal(error, null, `viewer error: ${error}`);
});

after(async () => {
  if (context) await context.close();
  if (userDataDir) fs.rmSync(userDataDir, { recursive: true, force: true });
});

// Each clip's fractional frame at time t.
const framesAt = (t) => CLIPS.map((c) => Math.min(t / c.bvh.frameTime, c.bvh.frames - 1));
const fraction = (f) => f - Math.floor(f);

// A snapshot of the drawn pose taken while playing, later than `after`
// seconds, when every clip is between frames (its fraction of a frame
// inside `within`), in the same animation frame as that test; `pause`
// pauses the viewer right there.
async function snapshotBetweenFrames({ after = 0, within = [0.2, 0.8], pause = false } = {}) {
  const handle = await page.waitForFunction(({ frameTimes, frames, after, within, pause }) => {
    const s = window.gestyleViewer.jointWorldPositions();
    if (!s.playing || s.time <= after) return false;
    const between = frameTimes.every((dt, k) => {
      const f = Math.min(s.time / dt, frames[k] - 1);
      const a = f - Math.floor(f);
      return a > within[0] && a < within[1];
    });
    if (!between) return false;
    if (pause) window.gestyleViewer.pause();
    return s;
  }, {
    frameTimes: CLIPS.map((c) => c.bvh.frameTime),
    frames: CLIPS.map((c) => c.bvh.frames),
    after, within, pause,
  }, { timeout: 30000, polling: 'raf' });
  return handle.jsonValue();
}

// Every drawn joint sphere and bone end against the FK at the snapshot's
// time, mapped into the scene by the motion's placement.
function assertMatchesFk(snapshot, when) {
  const frames = framesAt(snapshot.time);
  assert.equal(snapshot.motions.length, CLIPS.length);
  snapshot.motions.forEach((drawn, i) => {
    const clip = CLIPS[i];
    const f = frames[i];
    const fk = forwardKinematics(clip.bvh, f);
    const index = new Map(clip.bvh.joints.map((j, k) => [j.name, k]));
    const expected = (name) => transform(drawn.placement, fk.joints[index.get(name)]);
    const tol = TOLERANCE * clip.height;
    let worst = { error: 0, what: 'nothing' };
    const check = (what, got, want) => {
      const e = distance(got, want);
      if (!(e <= worst.error)) worst = { error: e, what };
    };
    assert.deepEqual(drawn.joints.map(([name]) => name), clip.bvh.joints.map((j) => j.name),
      `${clip.name}: a sphere per BVH joint, in order`);
    for (const [name, p] of drawn.joints) check(`joint ${name}`, p, expected(name));
    assert.ok(drawn.bones.length >= clip.bvh.joints.length - 1, `${clip.name}: ${drawn.bones.length} bones`);
    for (const b of drawn.bones) {
      check(`bone ${b.parent}-${b.child} at ${b.parent}`, b.from, expected(b.parent));
      const end = b.child === 'ENDSITE' ? fk.ends.get(index.get(b.parent)) : null;
      check(`bone ${b.parent}-${b.child} at ${b.child}`, b.to,
        end ? transform(drawn.placement, end) : expected(b.child));
    }
    assert.ok(worst.error <= tol,
      `${when}, ${clip.name} at frame ${f.toFixed(3)}: ${worst.what} is drawn ` +
      `${worst.error.toPrecision(3)} from its forward kinematics (tolerance ${tol.toPrecision(3)}, ` +
      `figure height ${clip.height.toFixed(1)})`);
  });
}

test('the clips are posed far from their unrotated rest pose', () => {
  // Otherwise drawing bones without their rotations could pass.
  for (const c of CLIPS) {
    const posed = forwardKinematics(c.bvh, 40.5).joints;
    const rest = forwardKinematics(c.bvh, 40.5, false).joints;
    const moved = Math.max(...posed.map((p, k) => distance(p, rest[k])));
    assert.ok(moved > 50 * TOLERANCE * c.height, `${c.name}: ${moved.toFixed(2)} from rest`);
  }
});

test('while playing, between frames, the drawn joints follow the clip', async () => {
  assert.equal(await page.evaluate(() => gestyleViewer.isPlaying), true, 'plays on open');
  const s = await snapshotBetweenFrames();
  assert.equal(s.playing, true);
  framesAt(s.time).forEach((f) => assert.ok(fraction(f) > 0.2 && fraction(f) < 0.8, `frame ${f}`));
  assertMatchesFk(s, 'playing');
  // And later in the clip, after the clock has moved on.
  const later = await snapshotBetweenFrames({ after: 1.5 });
  assertMatchesFk(later, 'playing later');
  assert.deepEqual(pageErrors, []);
});

test('at an exact frame the drawn joints are that frame\'s', async () => {
  await page.evaluate(() => gestyleViewer.pause());
  // Timeline frames (30 fps) that are whole frames of the 25 fps clip too.
  for (const frame of [0, 36, 84]) {
    await page.evaluate((k) => gestyleViewer.seek(k), frame);
    const s = await page.evaluate(() => gestyleViewer.jointWorldPositions());
    assert.equal(s.playing, false);
    const frames = framesAt(s.time);
    assert.ok(Math.abs(frames[0] - frame) < 1e-3, `seek(${frame}) shows frame ${frames[0]}`);
    frames.forEach((f) => assert.ok(Math.abs(f - Math.round(f)) < 1e-3, `seek(${frame}): frame ${f}`));
    assertMatchesFk(s, `seek(${frame})`);
  }
});

test('paused between frames, the drawn joints are the interpolated pose and stay', async () => {
  await page.evaluate(() => gestyleViewer.play());
  const s = await snapshotBetweenFrames({ after: 0.3, within: [0.25, 0.75], pause: true });
  assert.equal(await page.evaluate(() => gestyleViewer.isPlaying), false);
  await page.waitForTimeout(300);
  const held = await page.evaluate(() => gestyleViewer.jointWorldPositions());
  assert.equal(held.playing, false);
  assert.equal(held.time, s.time, 'paused: the clock holds');
  framesAt(held.time).forEach((f) => assert.ok(fraction(f) > 0.25 && fraction(f) < 0.75, `frame ${f}`));
  assertMatchesFk(held, 'paused');
  assert.deepEqual(pageErrors, []);
});

// Per frame, the independent contact rule for one joint's heights and
// horizontal positions; null where a value is within the margin of a
// threshold.
function expectedContacts(bvh, k, height) {
  const fps = 1 / bvh.frameTime;
  const path = [];
  for (let f = 0; f < bvh.frames; ++f) path.push(forwardKinematics(bvh, f).joints[k]);
  const ys = path.map((p) => p[1]).sort((a, b) => a - b);
  const low = ys[Math.floor(0.05 * (ys.length - 1))] + CONTACT.height * height;
  const slow = CONTACT.speed * height;
  return path.map((p, f) => {
    const a = path[Math.max(0, f - 1)];
    const b = path[Math.min(path.length - 1, f + 1)];
    const dt = (Math.min(path.length - 1, f + 1) - Math.max(0, f - 1)) / fps;
    const speed = Math.hypot(b[0] - a[0], b[2] - a[2]) / dt;
    if (Math.abs(p[1] - low) < CONTACT.margin * CONTACT.height * height ||
        Math.abs(speed - slow) < CONTACT.margin * slow) return null;
    return p[1] <= low && speed < slow ? 1 : 0;
  });
}

test('each foot and toe has a trail and a floor mark where it is planted', async () => {
  await page.evaluate(() => { gestyleViewer.pause(); gestyleViewer.seek(50); });
  const feet = await page.evaluate(() => gestyleViewer.feet());
  assert.deepEqual(feet.map((m) => m.joints), [
    ['Foot_L', 'Foot_R', 'Toes_L', 'Toes_R'],
    ['mixamorig:LeftFoot', 'mixamorig:RightFoot', 'mixamorig:LeftToeBase', 'mixamorig:RightToeBase'],
  ]);
  const s = await page.evaluate(() => gestyleViewer.jointWorldPositions());
  const frames = framesAt(s.time);
  feet.forEach((m, i) => {
    const clip = CLIPS[i];
    const index = new Map(clip.bvh.joints.map((j, k) => [j.name, k]));
    const end = Math.floor(frames[i] + 1e-6);
    const fk = forwardKinematics(clip.bvh, end);
    const planted = [];
    let compared = 0, touching = 0;
    m.joints.forEach((name, k) => {
      // The trail ends at the joint's position at the current frame.
      const want = transform(s.motions[i].placement, fk.joints[index.get(name)]);
      assert.ok(distance(m.trailEnds[k], want) <= TOLERANCE * clip.height,
        `${clip.name} ${name}: trail ends at ${m.trailEnds[k]}, FK ${want}`);
      const expected = expectedContacts(clip.bvh, index.get(name), clip.height);
      assert.equal(m.contacts[k].length, clip.bvh.frames);
      expected.forEach((e, f) => {
        if (e === null) return;
        compared += 1;
        touching += e;
        assert.equal(m.contacts[k][f], e, `${clip.name} ${name} frame ${f}: contact`);
      });
      if (m.contacts[k][end]) planted.push(name);
    });
    assert.deepEqual(m.marked, planted, `${clip.name}: the joints marked at frame ${end}`);
    assert.ok(compared > 0.9 * m.joints.length * clip.bvh.frames, `${clip.name}: ${compared} compared`);
    assert.ok(touching > 0, `${clip.name}: ${touching} of ${compared} in contact`);
  });
  // The stepping clip lifts each foot in turn: some frames have one foot
  // down and not the other.
  const steps = feet[1].contacts;
  assert.ok(steps[0].some((c, f) => c !== steps[1][f]), 'the Mixamo feet alternate');
  assert.ok(steps[0].includes(0) && steps[0].includes(1), 'the left foot lifts and lands');
});

test('the foot trails checkbox shows and hides the trails and marks', async () => {
  await page.evaluate(() => { gestyleViewer.pause(); gestyleViewer.seek(60); });
  await page.waitForTimeout(200);
  const on = await page.screenshot();
  const toggle = page.locator('label', { hasText: 'foot trails' }).locator('input');
  await toggle.uncheck();
  assert.deepEqual((await page.evaluate(() => gestyleViewer.feet())).map((m) => m.visible), [false, false]);
  await page.waitForTimeout(200);
  const off = await page.screenshot();
  await toggle.check();
  assert.deepEqual((await page.evaluate(() => gestyleViewer.feet())).map((m) => m.visible), [true, true]);
  assert.notDeepEqual(on, off, 'the picture changes with the foot trails');
  assert.deepEqual(requests.filter((u) => !u.startsWith('file:') && !u.startsWith('data:')), []);
  assert.deepEqual(pageErrors, []);
});
