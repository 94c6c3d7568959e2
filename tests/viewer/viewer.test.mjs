// Browser test of `gestyle view`: writes a page for two bundled clips, opens
// it from disk in headless Chromium (Debian's /usr/bin/chromium, driven by
// playwright-core from viewer/node_modules) and checks what a user would
// see: each skeleton with its BVH's joint and frame counts, playback that
// starts on its own and pauses, a rendered (not blank) picture, each motion
// labelled by its role with the style clip shown beside the results, no
// bone up to a root that only projects the body on the floor, hand trails
// that stand out, and nothing fetched from anywhere but the file itself.
//
// Environment (set by tests/CMakeLists.txt):
//   GESTYLE_CLI         the built `gestyle` tool
//   GESTYLE_SOURCE_DIR  the source tree (bundled data, viewer/node_modules)
//   GESTYLE_VIEWER_DIR  the built viewer (gestyle-viewer.html)
//   GESTYLE_TEST_OUT    where pages, the plot and screenshots are written
import assert from 'node:assert/strict';
import { spawnSync } from 'node:child_process';
import fs from 'node:fs';
import { createRequire } from 'node:module';
import os from 'node:os';
import path from 'node:path';
import { after, before, test } from 'node:test';
import { fileURLToPath, pathToFileURL } from 'node:url';
import zlib from 'node:zlib';

const here = path.dirname(fileURLToPath(import.meta.url));
const SOURCE = process.env.GESTYLE_SOURCE_DIR || path.resolve(here, '../..');
const CLI = process.env.GESTYLE_CLI || path.join(SOURCE, 'build/cli/gestyle');
const VIEWER_DIR = process.env.GESTYLE_VIEWER_DIR || path.join(SOURCE, 'build/viewer');
const OUT = process.env.GESTYLE_TEST_OUT || fs.mkdtempSync(path.join(os.tmpdir(), 'gestyle-viewer-'));
const CHROMIUM = '/usr/bin/chromium';
const CLIPS = [
  { label: 'bye normal', file: 'data/bandai-namco-1/content/dataset-1_bye_normal_001.bvh' },
  { label: 'bye happy', file: 'data/bandai-namco-1/styles/dataset-1_bye_happy_001.bvh' },
].map((c) => ({ ...c, file: path.join(SOURCE, c.file) }));
// The viewer's first three colours (viewer/src/viewer.js PALETTE).
// Pixels the trails of the two clips must change on screen at frame 80:
// about 2000 as drawn; 1-pixel trails, the whole clip's at 35% opacity,
// changed 861.
const TRAIL_PIXELS = 1500;
const COLORS = [[0x4e, 0x79, 0xa7], [0xe1, 0x57, 0x59], [0x59, 0xa1, 0x4f]];

const { chromium } = createRequire(path.join(SOURCE, 'viewer/package.json'))('playwright-core');

// Joint and frame counts straight from the BVH text, independent of any
// parser under test.
function bvhCounts(text) {
  const joints = (text.match(/^\s*(ROOT|JOINT)\s+\S+/gm) || []).length;
  const m = /^\s*Frames:\s*(\d+)/m.exec(text);
  return { joints, frames: m ? Number(m[1]) : NaN };
}

function gestyle(args) {
  const r = spawnSync(CLI, ['view', ...args], { encoding: 'utf8', env: { ...process.env, GESTYLE_VIEWER_DIR: VIEWER_DIR } });
  if (r.error) throw r.error;
  return r;
}

// A minimal PNG reader (8-bit greyscale/RGB/RGBA, not interlaced), enough
// for Chromium's screenshots.
function decodePng(buf) {
  assert.equal(buf.subarray(0, 8).toString('hex'), '89504e470d0a1a0a', 'PNG signature');
  let off = 8;
  let width = 0, height = 0, colorType = 0;
  const idat = [];
  while (off < buf.length) {
    const len = buf.readUInt32BE(off);
    const type = buf.toString('ascii', off + 4, off + 8);
    const data = buf.subarray(off + 8, off + 8 + len);
    if (type === 'IHDR') {
      width = data.readUInt32BE(0);
      height = data.readUInt32BE(4);
      assert.equal(data[8], 8, 'bit depth 8');
      colorType = data[9];
      assert.equal(data[12], 0, 'not interlaced');
    } else if (type === 'IDAT') {
      idat.push(data);
    } else if (type === 'IEND') {
      break;
    }
    off += 12 + len;
  }
  const channels = { 0: 1, 2: 3, 4: 2, 6: 4 }[colorType];
  assert.ok(channels, `PNG colour type ${colorType}`);
  const raw = zlib.inflateSync(Buffer.concat(idat));
  const stride = width * channels;
  const px = Buffer.alloc(height * stride);
  for (let y = 0; y < height; ++y) {
    const filter = raw[y * (stride + 1)];
    const line = raw.subarray(y * (stride + 1) + 1, (y + 1) * (stride + 1));
    for (let x = 0; x < stride; ++x) {
      const a = x >= channels ? px[y * stride + x - channels] : 0;
      const b = y > 0 ? px[(y - 1) * stride + x] : 0;
      const c = x >= channels && y > 0 ? px[(y - 1) * stride + x - channels] : 0;
      let pred = 0;
      if (filter === 1) pred = a;
      else if (filter === 2) pred = b;
      else if (filter === 3) pred = (a + b) >> 1;
      else if (filter === 4) {
        const p = a + b - c;
        const pa = Math.abs(p - a), pb = Math.abs(p - b), pc = Math.abs(p - c);
        pred = pa <= pb && pa <= pc ? a : pb <= pc ? b : c;
      }
      px[y * stride + x] = (line[x] + pred) & 0xff;
    }
  }
  return { width, height, channels, px };
}

let context;
let userDataDir;
let page;
let pageErrors = [];
let requests = [];
const counts = CLIPS.map((c) => bvhCounts(fs.readFileSync(c.file, 'utf8')));
const viewHtml = path.join(OUT, 'view.html');
const plotSvg = path.join(OUT, 'pose-distance.svg');

before(async () => {
  fs.mkdirSync(OUT, { recursive: true });
  assert.ok(fs.existsSync(CHROMIUM), `${CHROMIUM} is missing (apt-get install chromium)`);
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
});

after(async () => {
  if (context) await context.close();
  if (userDataDir) fs.rmSync(userDataDir, { recursive: true, force: true });
});

async function openPage(file) {
  pageErrors = [];
  requests = [];
  await page.goto(pathToFileURL(file).href);
  await page.waitForFunction(
    () => window.gestyleViewer && (window.gestyleViewer.ready || window.gestyleViewer.error),
    null, { timeout: 30000 });
  const error = await page.evaluate(() => window.gestyleViewer.error);
  assert.equal(error, null, `viewer error: ${error}`);
}

test('gestyle view writes one self-contained page and a plot', () => {
  const r = gestyle([
    ...CLIPS.map((c) => c.file), '-o', viewHtml,
    '--labels', CLIPS.map((c) => c.label).join(','), '--plot', plotSvg,
  ]);
  assert.equal(r.status, 0, r.stderr);
  const html = fs.readFileSync(viewHtml, 'utf8');
  assert.doesNotMatch(html, /<script[^>]*\bsrc\s*=/i, 'no external scripts');
  assert.doesNotMatch(html, /<link[^>]*\bhref\s*=/i, 'no external stylesheets');
  assert.match(html, /<script type="application\/json" id="gestyle-motions">/);

  // One polyline per clip, one point per frame, in the clips' order.
  const svg = fs.readFileSync(plotSvg, 'utf8');
  const lines = [...svg.matchAll(/<polyline[^>]*points="([^"]*)"/g)].map((m) => m[1].split(' '));
  assert.deepEqual(lines.map((l) => l.length), counts.map((c) => c.frames));
  for (const label of CLIPS.map((c) => c.label)) assert.ok(svg.includes(`>${label}</text>`), label);
  assert.match(svg, /time \(s\)/);
  // Frame 0 is the reference pose: it sits on the zero line of the y axis.
  const y0 = lines.map((l) => Number(l[0].split(',')[1]));
  assert.equal(y0[0], y0[1]);
  assert.ok(lines.some((l) => l.some((p) => Number(p.split(',')[1]) < y0[0] - 50)),
    'some pose moves well away from the first one');
});

test('each skeleton has its BVH joint and frame count', async () => {
  await openPage(viewHtml);
  const motions = await page.evaluate(() => window.gestyleViewer.motions);
  assert.equal(motions.length, CLIPS.length);
  motions.forEach((m, i) => {
    assert.equal(m.name, CLIPS[i].label);
    assert.equal(m.joints, counts[i].joints, `${m.name} joints`);
    assert.equal(m.frames, counts[i].frames, `${m.name} frames`);
    assert.deepEqual(m.hands, ['Hand_L', 'Hand_R']);
    // Found by the rig's mapping, which the page carries.
    assert.equal(m.modelJoints.Hips, 'Hips');
    assert.equal(m.modelJoints.Hand_R, 'Hand_R');
  });
  // Nothing but the page itself is loaded.
  assert.deepEqual(requests.filter((u) => !u.startsWith('file:') && !u.startsWith('data:')), []);
  assert.deepEqual(pageErrors, []);
});

test('the page opens playing, the button pauses and resumes, clips stay in sync', async () => {
  await openPage(viewHtml);
  // Nothing calls play(): the page starts on its own.
  assert.equal(await page.evaluate(() => gestyleViewer.isPlaying), true, 'plays on open');
  await page.waitForFunction(() => window.gestyleViewer.frame >= 10, null, { timeout: 15000 });
  assert.equal(await page.textContent('.gv-play'), 'Pause');
  await page.click('.gv-play');
  assert.equal(await page.evaluate(() => gestyleViewer.isPlaying), false);
  assert.equal(await page.textContent('.gv-play'), 'Play');
  const held = await page.evaluate(() => gestyleViewer.frame);
  await page.waitForTimeout(300);
  assert.equal(await page.evaluate(() => gestyleViewer.frame), held);
  await page.click('.gv-play');
  await page.waitForFunction((f) => window.gestyleViewer.frame !== f, held, { timeout: 15000 });
  await page.evaluate(() => gestyleViewer.pause());
  assert.equal(await page.evaluate(() => gestyleViewer.isPlaying), false);

  // Past the end of the shorter clip it holds its last frame while the
  // longer one goes on.
  const longer = Math.max(...counts.map((c) => c.frames));
  const target = longer - 5;
  await page.evaluate((f) => gestyleViewer.seek(f), target);
  assert.deepEqual(await page.evaluate(() => gestyleViewer.motionFrames()),
    counts.map((c) => Math.min(target, c.frames - 1)));
  await page.evaluate(() => gestyleViewer.seek(60));
  assert.deepEqual(pageErrors, []);
});

test('the rendered picture is not blank and shows both skeletons', async () => {
  const shot = path.join(OUT, 'viewer.png');
  await page.waitForTimeout(200);
  await page.screenshot({ path: shot });
  const png = decodePng(fs.readFileSync(shot));
  const { width, height, channels, px } = png;
  assert.equal(width, 1280);
  let sum = 0, sum2 = 0;
  const colors = new Set();
  const near = COLORS.map(() => 0);
  for (let i = 0; i < width * height; ++i) {
    const r = px[i * channels], g = px[i * channels + 1], b = px[i * channels + 2];
    const lum = 0.299 * r + 0.587 * g + 0.114 * b;
    sum += lum;
    sum2 += lum * lum;
    colors.add((r << 16) | (g << 8) | b);
    // Only the 3-D view (below the legend, above the control bar).
    const y = Math.floor(i / width);
    if (y > 130 && y < height - 60) {
      COLORS.forEach((c, k) => {
        if (Math.abs(r - c[0]) + Math.abs(g - c[1]) + Math.abs(b - c[2]) < 90) near[k] += 1;
      });
    }
  }
  const n = width * height;
  const variance = sum2 / n - (sum / n) ** 2;
  assert.ok(variance > 20, `luminance variance ${variance.toFixed(1)}`);
  assert.ok(colors.size > 200, `${colors.size} distinct colours`);
  near.slice(0, CLIPS.length).forEach((count, k) => assert.ok(count > 300, `skeleton ${k}: ${count} pixels of its colour`));

  // The WebGL canvas itself holds a drawn scene, not just the clear colour.
  const canvas = await page.evaluate(() => {
    const src = document.querySelector('.gv-stage canvas');
    const c = document.createElement('canvas');
    c.width = src.width;
    c.height = src.height;
    const g = c.getContext('2d');
    g.drawImage(src, 0, 0);
    const d = g.getImageData(0, 0, c.width, c.height).data;
    const seen = new Set();
    for (let i = 0; i < d.length; i += 4) seen.add((d[i] << 16) | (d[i + 1] << 8) | d[i + 2]);
    return { distinct: seen.size };
  });
  assert.ok(canvas.distinct > 100, `${canvas.distinct} distinct colours on the canvas`);
});

// Colour-matching pixels of each motion in the 3-D view of a screenshot.
async function colourCounts(shot, colors) {
  await page.screenshot({ path: shot });
  const { width, height, channels, px } = decodePng(fs.readFileSync(shot));
  const near = colors.map(() => 0);
  for (let y = 130; y < height - 60; ++y) {
    for (let x = 0; x < width; ++x) {
      const i = (y * width + x) * channels;
      colors.forEach((c, k) => {
        if (Math.abs(px[i] - c[0]) + Math.abs(px[i + 1] - c[1]) + Math.abs(px[i + 2] - c[2]) < 90) near[k] += 1;
      });
    }
  }
  return near;
}

test('each motion is labelled by its role and the style clip is shown', async () => {
  // As demo.sh calls it: the content, its result, the style clip.
  const style = CLIPS[1].file;
  const result = path.join(OUT, 'bye_normal_as_happy.bvh');
  fs.copyFileSync(path.join(SOURCE, 'data/bandai-namco-1/styles/dataset-1_bye_old_001.bvh'), result);
  const file = path.join(OUT, 'view-roles.html');
  const svg = path.join(OUT, 'pose-distance-roles.svg');
  const r = gestyle([CLIPS[0].file, result, '--style', style, '-o', file, '--plot', svg]);
  assert.equal(r.status, 0, r.stderr);
  await openPage(file);
  const motions = await page.evaluate(() => window.gestyleViewer.motions);
  assert.deepEqual(motions.map((m) => [m.role, m.caption, m.name, m.style]), [
    ['content', 'content input', 'bye normal', null],
    ['result', 'stylized result', 'bye normal \u00d7 happy style', 'happy'],
    ['style', 'style clip', 'happy', null],
  ]);
  // The style clip is the style BVH itself, not a stand-in.
  const styleCounts = bvhCounts(fs.readFileSync(style, 'utf8'));
  assert.deepEqual([motions[2].file, motions[2].joints, motions[2].frames],
    [path.basename(style), styleCounts.joints, styleCounts.frames]);

  // What the page shows: the role above each skeleton's name, and in the legend.
  const tags = await page.$$eval('.gv-label', (els) => els.map((e) => [
    e.querySelector('.gv-role')?.textContent, e.querySelector('.gv-name')?.textContent,
  ]));
  assert.deepEqual(tags, [
    ['content input', 'bye normal'],
    ['stylized result', 'bye normal \u00d7 happy style'],
    ['style clip', 'happy'],
  ]);
  const legend = await page.$$eval('.gv-legend-row', (els) => els.map((e) => e.textContent));
  assert.match(legend[1], /^stylized result:bye normal \u00d7 happy style/);
  assert.match(legend[2], /^style clip:happy/);
  assert.ok(legend[2].includes(path.basename(style)), legend[2]);
  assert.match(await page.title(), /style clip: happy/);

  // All three skeletons are on screen, the style clip's label inside the view.
  await page.evaluate(() => { gestyleViewer.pause(); gestyleViewer.seek(30); });
  await page.waitForTimeout(200);
  const near = await colourCounts(path.join(OUT, 'viewer-roles.png'), COLORS);
  near.forEach((count, k) => assert.ok(count > 300, `${motions[k].label}: ${count} pixels of its colour`));
  const box = await page.locator('.gv-label').nth(2).boundingBox();
  assert.ok(box && box.x >= 0 && box.x + box.width <= 1280 && box.y >= 0 && box.y < 720 - 52,
    `style clip label at ${JSON.stringify(box)}`);

  // The plot says the same, in the same colours and order.
  const plot = fs.readFileSync(svg, 'utf8');
  const legendTexts = [...plot.matchAll(/<text x="[^"]*" y="[^"]*">([^<]*)<\/text>\n/g)].map((m) => m[1]);
  for (const t of ['content: bye normal', 'bye normal \u00d7 happy style', 'style clip: happy']) {
    assert.ok(legendTexts.includes(t), `plot legend ${t}: ${legendTexts.join(' | ')}`);
  }
  assert.deepEqual(pageErrors, []);

  // One result per --style, in order; or one --style for all.
  const two = gestyle([CLIPS[0].file, result, result, '--style', style, '--style', style,
    '-o', path.join(OUT, 'x2.html'), '--style-labels', 'happy,again']);
  assert.equal(two.status, 0, two.stderr);
  assert.match(two.stdout, /bye normal \u00d7 again style/);
  const mismatch = gestyle([CLIPS[0].file, result, result, result, '--style', style, '--style', style,
    '-o', path.join(OUT, 'x3.html')]);
  assert.equal(mismatch.status, 2);
  assert.match(mismatch.stderr, /3 stylized results for 2 --style clips/);
});

// A BVH of `joints` ({name, parent, offset}, parents first) with two still
// frames.
function bvhText(joints) {
  const lines = ['HIERARCHY'];
  const write = (j, depth) => {
    const pad = '  '.repeat(depth);
    const root = j.parent === null;
    lines.push(`${pad}${root ? 'ROOT' : 'JOINT'} ${j.name}`, `${pad}{`,
      `${pad}  OFFSET ${j.offset.join(' ')}`,
      `${pad}  CHANNELS ${root ? '6 Xposition Yposition Zposition' : '3'} Zrotation Xrotation Yrotation`);
    const kids = joints.filter((k) => k.parent === j.name);
    if (kids.length === 0) {
      lines.push(`${pad}  End Site`, `${pad}  {`, `${pad}    OFFSET 0 5 0`, `${pad}  }`);
    }
    for (const k of kids) write(k, depth + 1);
    lines.push(`${pad}}`);
  };
  write(joints[0], 0);
  lines.push('MOTION', 'Frames: 2', 'Frame Time: 0.0333333');
  const values = [...joints[0].offset, ...new Array(3 + 3 * (joints.length - 1)).fill(0)];
  for (let f = 0; f < 2; ++f) lines.push(values.join(' '));
  return `${lines.join('\n')}\n`;
}

// A pelvis with a spine and two legs, under `root` at `rootOffset` (cm).
function body(root, pelvis) {
  return [
    { name: root, parent: null, offset: pelvis ? [0, 90, 0] : [0, 0, 0] },
    ...(pelvis ? [] : [{ name: 'Pelvis', parent: root, offset: [0, 90, 0] }]),
    { name: 'Spine', parent: pelvis ? root : 'Pelvis', offset: [0, 20, 0] },
    { name: 'Head', parent: 'Spine', offset: [0, 40, 0] },
    { name: 'Leg_L', parent: pelvis ? root : 'Pelvis', offset: [10, -45, 0] },
    { name: 'Foot_L', parent: 'Leg_L', offset: [0, -44, 0] },
    { name: 'Leg_R', parent: pelvis ? root : 'Pelvis', offset: [-10, -45, 0] },
    { name: 'Foot_R', parent: 'Leg_R', offset: [0, -44, 0] },
  ];
}

test('no bone is drawn up to a root that only projects the body on the floor', async () => {
  // The bundled clips: joint_Root on the floor, Hips above it.
  await openPage(viewHtml);
  for (const m of await page.evaluate(() => window.gestyleViewer.motions)) {
    assert.equal(m.groundRoot, 'joint_Root', m.name);
    assert.deepEqual(m.bones.filter(([parent]) => parent === 'joint_Root'), [], m.name);
    assert.ok(m.bones.some(([p, c]) => p === 'Hips' && c === 'Spine'), m.name);
    assert.ok(m.bones.some(([p, c]) => p === 'Hips' && c === 'UpperLeg_L'), m.name);
  }
  // Decided by the hierarchy, not the name: a floor root called anything
  // loses its bone; a root called joint_Root that is the pelvis keeps its
  // bones (spine and legs hang from it).
  const dir = fs.mkdtempSync(path.join(os.tmpdir(), 'gestyle-roots-'));
  try {
    const floor = path.join(dir, 'floor_root.bvh');
    fs.writeFileSync(floor, bvhText(body('Trajectory', false)));
    const pelvis = path.join(dir, 'pelvis_root.bvh');
    fs.writeFileSync(pelvis, bvhText(body('joint_Root', true)));
    const file = path.join(OUT, 'view-roots.html');
    const r = gestyle([floor, pelvis, '-o', file]);
    assert.equal(r.status, 0, r.stderr);
    await openPage(file);
    const [a, b] = await page.evaluate(() => window.gestyleViewer.motions);
    assert.equal(a.groundRoot, 'Trajectory');
    assert.deepEqual(a.bones.filter(([parent]) => parent === 'Trajectory'), []);
    assert.ok(a.bones.some(([p, c]) => p === 'Pelvis' && c === 'Leg_L'));
    assert.equal(b.groundRoot, null);
    assert.deepEqual(b.bones.filter(([parent]) => parent === 'joint_Root').map(([, c]) => c).sort(),
      ['Leg_L', 'Leg_R', 'Spine']);
    assert.deepEqual(pageErrors, []);
  } finally {
    fs.rmSync(dir, { recursive: true, force: true });
  }
});

// An SMPL rig standing in a T-pose (cm, Y up): its hands are the wrists,
// with SMPL's hand joints below them, so a name pattern ("hand") picks the
// wrong joints.
function smplBody() {
  const side = (s, x) => [
    { name: `${s}_hip`, parent: 'pelvis', offset: [9 * x, -8, 0] },
    { name: `${s}_knee`, parent: `${s}_hip`, offset: [0, -40, 0] },
    { name: `${s}_ankle`, parent: `${s}_knee`, offset: [0, -42, 0] },
    { name: `${s}_foot`, parent: `${s}_ankle`, offset: [0, -5, 12] },
    { name: `${s}_collar`, parent: 'spine3', offset: [7 * x, 12, 0] },
    { name: `${s}_shoulder`, parent: `${s}_collar`, offset: [12 * x, 0, 0] },
    { name: `${s}_elbow`, parent: `${s}_shoulder`, offset: [26 * x, 0, 0] },
    { name: `${s}_wrist`, parent: `${s}_elbow`, offset: [25 * x, 0, 0] },
    { name: `${s}_hand`, parent: `${s}_wrist`, offset: [8 * x, 0, 0] },
  ];
  return [
    { name: 'pelvis', parent: null, offset: [0, 95, 0] },
    { name: 'spine1', parent: 'pelvis', offset: [0, 10, 0] },
    { name: 'spine2', parent: 'spine1', offset: [0, 13, 0] },
    { name: 'spine3', parent: 'spine2', offset: [0, 5, 0] },
    { name: 'neck', parent: 'spine3', offset: [0, 20, 0] },
    { name: 'head', parent: 'neck', offset: [0, 10, 0] },
    ...side('left', 1),
    ...side('right', -1),
  ];
}

test('hand trails follow the joints the rig maps, name patterns only without a mapping', async () => {
  const dir = fs.mkdtempSync(path.join(os.tmpdir(), 'gestyle-rigs-'));
  try {
    const smpl = path.join(dir, 'smpl.bvh');
    fs.writeFileSync(smpl, bvhText(smplBody()));
    // No legs: no rig gestyle can describe, so the page gets no mapping.
    const upper = path.join(dir, 'upper.bvh');
    fs.writeFileSync(upper, bvhText([
      { name: 'Hips', parent: null, offset: [0, 100, 0] },
      { name: 'Spine', parent: 'Hips', offset: [0, 30, 0] },
      { name: 'Head', parent: 'Spine', offset: [0, 30, 0] },
      { name: 'Arm_L', parent: 'Spine', offset: [20, 20, 0] },
      { name: 'Hand_L', parent: 'Arm_L', offset: [30, 0, 0] },
      { name: 'Arm_R', parent: 'Spine', offset: [-20, 20, 0] },
      { name: 'Hand_R', parent: 'Arm_R', offset: [-30, 0, 0] },
    ]));
    const file = path.join(OUT, 'view-rigs.html');
    const r = gestyle([smpl, upper, '-o', file]);
    assert.equal(r.status, 0, r.stderr);
    const entries = JSON.parse(/<script type="application\/json" id="gestyle-motions">([^<]*)<\/script>/
      .exec(fs.readFileSync(file, 'utf8'))[1]).motions;
    assert.equal(entries[0].rig.profile, 'smpl');
    assert.equal(entries[1].joints, undefined);
    await openPage(file);
    const [a, b] = await page.evaluate(() => window.gestyleViewer.motions);
    assert.deepEqual(a.hands, ['left_wrist', 'right_wrist']);
    assert.equal(a.modelJoints.Hips, 'pelvis');
    assert.equal(a.modelJoints.Hand_L, 'left_wrist');
    assert.equal(a.modelJoints.UpperArm_R, 'right_shoulder');
    assert.equal(a.modelJoints.Toes_L, 'left_foot');
    assert.equal(Object.keys(a.modelJoints).length, 21);
    assert.equal(b.modelJoints, null);
    assert.deepEqual(b.hands, ['Hand_L', 'Hand_R']);
    // A trail per mapped hand.
    assert.deepEqual((await page.evaluate(() => window.gestyleViewer.trails())).map((t) => t.length), [2, 2]);
    assert.deepEqual(pageErrors, []);

    // The same SMPL file opened without gestyle: found by name, the hand
    // joints below the wrists.
    await page.goto(pathToFileURL(path.join(VIEWER_DIR, 'gestyle-viewer.html')).href);
    await page.setInputFiles('input[type=file]', [smpl]);
    await page.waitForFunction(() => window.gestyleViewer.ready, null, { timeout: 30000 });
    const [picked] = await page.evaluate(() => window.gestyleViewer.motions);
    assert.equal(picked.modelJoints, null);
    assert.deepEqual(picked.hands, ['left_hand', 'right_hand']);
  } finally {
    fs.rmSync(dir, { recursive: true, force: true });
  }
});

test('hand trails are thick and opaque enough to see', async () => {
  const file = path.join(OUT, 'view-trails.html');
  const r = gestyle([...CLIPS.map((c) => c.file), '-o', file]);
  assert.equal(r.status, 0, r.stderr);
  await openPage(file);
  // On screen: turning the trails off changes many pixels, strongly.
  await page.evaluate(() => { gestyleViewer.pause(); gestyleViewer.seek(80); });
  await page.waitForTimeout(200);
  const on = decodePng(await page.screenshot());
  const toggle = page.locator('label', { hasText: 'hand trails' }).locator('input');
  await toggle.uncheck();
  await page.waitForTimeout(200);
  const off = decodePng(await page.screenshot());
  await toggle.check();
  let changed = 0;
  for (let i = 0; i < on.px.length; i += on.channels) {
    const d = Math.abs(on.px[i] - off.px[i]) + Math.abs(on.px[i + 1] - off.px[i + 1]) +
      Math.abs(on.px[i + 2] - off.px[i + 2]);
    if (d > 80) changed += 1;
  }
  assert.ok(changed > TRAIL_PIXELS, `${changed} pixels show the trails`);

  const styles = await page.evaluate(() => window.gestyleViewer.trails());
  assert.equal(styles.length, CLIPS.length);
  for (const hands of styles) {
    assert.equal(hands.length, 2);
    for (const { recent, full } of hands) {
      assert.ok(recent.width >= 3 && recent.opacity === 1, JSON.stringify(recent));
      assert.ok(full.width >= 2 && full.opacity >= 0.5, JSON.stringify(full));
    }
  }
  assert.deepEqual(pageErrors, []);
});

test('labels cannot break out of the page', async () => {
  const evil = '</script><script>window.__pwned=1</script><!--';
  const file = path.join(OUT, 'view-escaped.html');
  const r = gestyle([CLIPS[0].file, CLIPS[1].file, '-o', file, '--labels', `${evil},b&amp;`]);
  assert.equal(r.status, 0, r.stderr);
  await openPage(file);
  const names = await page.evaluate(() => window.gestyleViewer.motions.map((m) => m.name));
  assert.deepEqual(names, [evil, 'b&amp;']);
  assert.equal(await page.evaluate(() => window.__pwned), undefined);
  assert.deepEqual(pageErrors, []);
});

test('the built viewer alone opens local BVH files', async () => {
  await page.goto(pathToFileURL(path.join(VIEWER_DIR, 'gestyle-viewer.html')).href);
  await page.setInputFiles('input[type=file]', CLIPS.map((c) => c.file));
  await page.waitForFunction(() => window.gestyleViewer.ready, null, { timeout: 30000 });
  const motions = await page.evaluate(() => window.gestyleViewer.motions);
  assert.deepEqual(motions.map((m) => [m.name, m.joints, m.frames]),
    CLIPS.map((c, i) => [path.basename(c.file, '.bvh'), counts[i].joints, counts[i].frames]));
  // Without a page's mapping the hands are found by name.
  for (const m of motions) {
    assert.equal(m.modelJoints, null);
    assert.deepEqual(m.hands, ['Hand_L', 'Hand_R']);
  }
});

test('gestyle view explains what is missing or wrong', () => {
  const empty = fs.mkdtempSync(path.join(os.tmpdir(), 'gestyle-noviewer-'));
  try {
    const missing = gestyle([CLIPS[0].file, '-o', path.join(OUT, 'x.html'), '--viewer-dir', empty]);
    assert.equal(missing.status, 1);
    assert.match(missing.stderr, /gestyle-viewer\.html is missing/);
    assert.match(missing.stderr, /gestyle_viewer/);
    assert.ok(missing.stderr.includes(empty), missing.stderr);
    // The plot needs no viewer.
    const plotOnly = gestyle([CLIPS[0].file, '--plot', path.join(empty, 'p.svg'), '--viewer-dir', empty]);
    assert.equal(plotOnly.status, 0, plotOnly.stderr);

    const bad = path.join(empty, 'broken.bvh');
    fs.writeFileSync(bad, 'HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0\n');
    const invalid = gestyle([CLIPS[0].file, bad, '-o', path.join(OUT, 'x.html')]);
    assert.equal(invalid.status, 1);
    assert.ok(invalid.stderr.includes(bad), invalid.stderr);
    assert.equal(fs.existsSync(path.join(OUT, 'x.html')), false);

    const labels = gestyle([CLIPS[0].file, CLIPS[1].file, '-o', path.join(OUT, 'x.html'), '--labels', 'one']);
    assert.equal(labels.status, 2);
    assert.match(labels.stderr, /1 labels for 2 motions/);
  } finally {
    fs.rmSync(empty, { recursive: true, force: true });
  }
});
