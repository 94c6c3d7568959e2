// The scene: motions side by side on a floor grid, played on one clock.
import {
  AmbientLight, BufferAttribute, BufferGeometry, Color, DirectionalLight, DoubleSide,
  Group, HemisphereLight, InstancedMesh, LineBasicMaterial, LineSegments, Matrix4,
  MeshBasicMaterial, MeshStandardMaterial, PerspectiveCamera, RingGeometry, Scene,
  SphereGeometry, Vector3, WebGLRenderer, GridHelper,
} from 'three';
import { OrbitControls } from 'three/examples/jsm/controls/OrbitControls.js';
import { LineMaterial } from 'three/examples/jsm/lines/LineMaterial.js';
import { LineSegments2 } from 'three/examples/jsm/lines/LineSegments2.js';
import { LineSegmentsGeometry } from 'three/examples/jsm/lines/LineSegmentsGeometry.js';
import { CSS2DObject, CSS2DRenderer } from 'three/examples/jsm/renderers/CSS2DRenderer.js';
import { contactsOf } from './motion.js';

// Same order as the SVG plot of `gestyle view --plot`, so a clip has one
// colour in both.
export const PALETTE = [
  '#4e79a7', '#e15759', '#59a14f', '#f28e2b', '#b07aa1', '#76b7b2',
  '#edc948', '#ff9da7', '#9c755f', '#bab0ac',
];

// Trail length: the last second of each hand's path.
const TRAIL_SECONDS = 1.0;
// Hand trails, widths in CSS pixels: the last second bold and opaque, the
// whole clip thinner and half transparent, so both read at a glance.
const TRAIL_RECENT = { width: 5, opacity: 1 };
const TRAIL_FULL = { width: 2, opacity: 0.7 };
// Foot and toe trails: only the recent path, thinner than the hands', so
// steps read without hiding the legs. Contact marks are rings on the floor
// under each foot joint that touches it (see contactsOf), sized as
// fractions of the scene's height.
const FOOT_TRAIL_SECONDS = 1.5;
const FOOT_TRAIL = { width: 3, opacity: 0.85 };
const MARK_RADII = [0.018, 0.032];

// What a motion is in the `gestyle view` call, as the page says it.
export const ROLES = Object.freeze({
  content: 'content input',
  result: 'stylized result',
  style: 'style clip',
});

// A polyline of points (x, y, z, ...) as line segments (p0 p1, p1 p2, ...).
function segmentsOf(points) {
  const n = Math.max(0, points.length / 3 - 1);
  const out = new Float32Array(6 * n);
  for (let k = 0; k < n; ++k) {
    out.set(points.subarray(3 * k, 3 * k + 6), 6 * k);
  }
  return out;
}

function trailLine(segments, color, style) {
  const geometry = new LineSegmentsGeometry().setPositions(segments);
  const material = new LineMaterial({
    color, linewidth: style.width, opacity: style.opacity,
    transparent: style.opacity < 1,
  });
  const line = new LineSegments2(geometry, material);
  line.frustumCulled = false;
  return line;
}

function niceStep(x) {
  const p = Math.pow(10, Math.floor(Math.log10(x)));
  const m = x / p;
  return (m < 1.5 ? 1 : m < 3.5 ? 2 : m < 7.5 ? 5 : 10) * p;
}

function el(tag, props = {}, children = []) {
  const e = document.createElement(tag);
  Object.assign(e, props);
  for (const c of children) e.append(c);
  return e;
}

export class Viewer {
  // `motions`: Motion objects (see motion.js), already parsed.
  constructor(container, motions) {
    this.container = container;
    this.motions = motions;
    this.time = 0;
    this.playing = false;
    this.speed = 1;
    this.loop = true;
    this.fps = Math.max(...motions.map((m) => m.fps));
    this.duration = Math.max(...motions.map((m) => m.duration));
    this.frameCount = Math.max(1, Math.round(this.duration * this.fps));

    this.stage = el('div', { className: 'gv-stage' });
    container.append(this.stage);
    // preserveDrawingBuffer keeps the last frame readable (screenshots,
    // canvas.toDataURL) at a small cost.
    this.renderer = new WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
    this.renderer.setPixelRatio(window.devicePixelRatio || 1);
    this.renderer.setClearColor(0xf4f5f7);
    this.stage.append(this.renderer.domElement);
    this.labelRenderer = new CSS2DRenderer();
    this.labelRenderer.domElement.className = 'gv-labels';
    this.stage.append(this.labelRenderer.domElement);

    this.scene = new Scene();
    this.scene.add(new HemisphereLight(0xffffff, 0x8a8f98, 1.6));
    this.scene.add(new AmbientLight(0xffffff, 0.4));
    const sun = new DirectionalLight(0xffffff, 1.5);
    sun.position.set(1, 2, 1.5);
    this.scene.add(sun);

    this._layout();
    this._buildControls();
    this._resize = () => this.resize();
    window.addEventListener('resize', this._resize);
    this._keys = (e) => this._onKey(e);
    window.addEventListener('keydown', this._keys);
    this.resize();
    this.resetCamera();
    this.seekTime(0);
    this._last = performance.now();
    this.renderer.setAnimationLoop((now) => this._tick(now));
    // Opens playing; the button, space or pause() stop it.
    this.play();
  }

  _layout() {
    const up = new Vector3(0, 1, 0);
    for (const m of this.motions) {
      m.outer = new Group();
      m.inner = new Group();
      m.outer.add(m.inner);
      m.inner.add(m.root);
      m.precompute();
      // Face every motion towards +z (the camera) as it stands at frame 0:
      // forward = (left - right) x up for its shoulders (or hips).
      let yaw = 0;
      if (m.shoulders0) {
        const across = m.shoulders0[0].clone().sub(m.shoulders0[1]);
        const fwd = across.cross(up);
        fwd.y = 0;
        if (fwd.lengthSq() > 1e-12) yaw = -Math.atan2(fwd.x, fwd.z);
      }
      // Centre on the frame-0 centroid of the joints, on the ground plane.
      const c = new Vector3();
      for (const p of m.pose0) c.add(p);
      c.divideScalar(m.pose0.length);
      m.inner.position.set(-c.x, 0, -c.z);
      m.outer.rotation.y = yaw;
      m.outer.updateMatrixWorld(true);
      let xMin = Infinity, xMax = -Infinity, yMin = Infinity, yMax = -Infinity;
      const w = new Vector3();
      for (const p of m.samples) {
        w.copy(p).applyMatrix4(m.inner.matrixWorld);
        xMin = Math.min(xMin, w.x); xMax = Math.max(xMax, w.x);
        yMin = Math.min(yMin, w.y); yMax = Math.max(yMax, w.y);
      }
      m.bounds = { xMin, xMax, yMin, yMax };
      delete m.samples;
    }
    const floor = Math.min(...this.motions.map((m) => m.bounds.yMin));
    const height = Math.max(...this.motions.map((m) => m.bounds.yMax)) - floor || 1;
    const width = Math.max(...this.motions.map((m) => m.bounds.xMax - m.bounds.xMin)) || height;
    const spacing = width + 0.35 * height;
    this.height = height;
    this.floor = floor;
    const n = this.motions.length;
    const radius = 0.012 * height;
    const sphere = new SphereGeometry(radius, 12, 8);
    const ring = new RingGeometry(MARK_RADII[0] * height, MARK_RADII[1] * height, 24)
      .rotateX(-Math.PI / 2);
    this.motions.forEach((m, i) => {
      m.color = new Color(PALETTE[i % PALETTE.length]);
      m.outer.position.x = (i - (n - 1) / 2) * spacing;
      this.scene.add(m.outer);
      // Bones as SkeletonHelper draws them (world space, over the joints),
      // but only those of m.links: none up to a ground-projection root.
      const boneGeometry = new BufferGeometry();
      boneGeometry.setAttribute('position',
        new BufferAttribute(new Float32Array(6 * m.links.length), 3));
      m.boneLines = new LineSegments(boneGeometry, new LineBasicMaterial({
        color: m.color, depthTest: false, depthWrite: false, transparent: true,
      }));
      m.boneLines.frustumCulled = false;
      this.scene.add(m.boneLines);
      m.spheres = new InstancedMesh(sphere,
        new MeshStandardMaterial({ color: m.color, roughness: 0.6 }), m.joints.length);
      m.spheres.frustumCulled = false;
      this.scene.add(m.spheres);
      m.trails = m.handPaths.map((path, k) => {
        const shade = m.color.clone().offsetHSL(0, 0, k === 0 ? 0.06 : -0.14);
        const segments = segmentsOf(path);
        const full = trailLine(segments, shade, TRAIL_FULL);
        // The last second, copied out of `segments` at every frame.
        const span = Math.max(1, Math.round(TRAIL_SECONDS * m.fps));
        const recent = trailLine(new Float32Array(6 * span), shade, TRAIL_RECENT);
        m.inner.add(full, recent);
        return { full, recent, segments, span };
      });
      // Judged against the figure's own height, not the tallest one's.
      const own = m.bounds.yMax - m.bounds.yMin || height;
      m.footTrails = m.footPaths.map((path, k) => {
        const shade = m.color.clone().offsetHSL(0, -0.15, k % 2 === 0 ? 0.16 : -0.06);
        const span = Math.max(1, Math.round(FOOT_TRAIL_SECONDS * m.fps));
        const recent = trailLine(new Float32Array(6 * span), shade, FOOT_TRAIL);
        m.inner.add(recent);
        return { recent, segments: segmentsOf(path), span, contacts: contactsOf(path, m.fps, own) };
      });
      m.marks = new InstancedMesh(ring, new MeshBasicMaterial({
        color: m.color, transparent: true, opacity: 0.9, side: DoubleSide, depthWrite: false,
      }), Math.max(1, m.feet.length));
      m.marks.count = 0;
      m.marks.frustumCulled = false;
      m.marked = [];  // the foot joints with a ring now
      this.scene.add(m.marks);
      const tag = el('div', {
        className: m.role ? `gv-label gv-role-${m.role}` : 'gv-label',
      }, m.role
        ? [el('span', { className: 'gv-role', textContent: ROLES[m.role] }),
           el('span', { className: 'gv-name', textContent: m.name })]
        : [m.name]);
      tag.style.setProperty('--gv-color', PALETTE[i % PALETTE.length]);
      m.label = new CSS2DObject(tag);
      m.label.position.set(0, m.bounds.yMax + 0.08 * height, 0);
      m.outer.add(m.label);
    });
    const extent = n * spacing + height;
    const cell = niceStep(height / 4);
    const divisions = Math.max(2, Math.ceil(extent / cell / 2) * 2);
    const grid = new GridHelper(divisions * cell, divisions, 0x9aa0a6, 0xd0d4da);
    grid.position.y = floor;
    this.scene.add(grid);

    this.camera = new PerspectiveCamera(35, 1, height / 200, height * 200);
    this.controls = new OrbitControls(this.camera, this.renderer.domElement);
    this.controls.enableDamping = true;
    this._home = { extent: n * spacing, target: new Vector3(0, floor + 0.62 * height, 0) };
    this.resetCamera();
  }

  resetCamera() {
    const { extent, target } = this._home;
    const aspect = this.camera.aspect || 1;
    const vfov = (this.camera.fov * Math.PI) / 180;
    const hfov = 2 * Math.atan(Math.tan(vfov / 2) * aspect);
    // Room for the labels above the heads and the legend in the corner.
    const d = Math.max(1.25 * extent / (2 * Math.tan(hfov / 2)),
                       1.6 * this.height / (2 * Math.tan(vfov / 2)));
    this.camera.position.set(0, target.y + 0.2 * this.height, target.z + d);
    this.controls.target.copy(target);
    this.controls.update();
  }

  _buildControls() {
    const bar = el('div', { className: 'gv-bar' });
    this.playButton = el('button', { className: 'gv-play', type: 'button' });
    this.playButton.addEventListener('click', () => (this.playing ? this.pause() : this.play()));
    this.scrub = el('input', { type: 'range', min: 0, max: this.frameCount - 1, step: 1, value: 0 });
    this.scrub.setAttribute('aria-label', 'frame');
    this.scrub.addEventListener('input', () => this.seekFrame(Number(this.scrub.value)));
    this.timeText = el('span', { className: 'gv-time' });
    const speed = el('select');
    for (const s of [0.1, 0.25, 0.5, 1, 1.5, 2, 4]) {
      speed.append(el('option', { value: String(s), textContent: `${s}x`, selected: s === 1 }));
    }
    speed.addEventListener('change', () => { this.speed = Number(speed.value); });
    const loop = el('input', { type: 'checkbox', checked: true });
    loop.addEventListener('change', () => { this.loop = loop.checked; });
    const trails = el('input', { type: 'checkbox', checked: true });
    trails.addEventListener('change', () => this.setTrailsVisible(trails.checked));
    const feet = el('input', { type: 'checkbox', checked: true });
    feet.addEventListener('change', () => this.setFeetVisible(feet.checked));
    const reset = el('button', { type: 'button', textContent: 'Reset view' });
    reset.addEventListener('click', () => this.resetCamera());
    bar.append(
      this.playButton, this.scrub, this.timeText,
      el('label', {}, ['speed ', speed]),
      el('label', {}, [loop, ' loop']),
      el('label', {}, [trails, ' hand trails']),
      el('label', {}, [feet, ' foot trails']),
      reset);
    this.container.append(bar);
    this.bar = bar;

    const legend = el('div', { className: 'gv-legend' });
    this.motions.forEach((m, i) => {
      const sw = el('span', { className: 'gv-swatch' });
      sw.style.background = PALETTE[i % PALETTE.length];
      legend.append(el('div', { className: 'gv-legend-row' }, [
        sw,
        ...(m.role ? [el('span', { className: 'gv-legend-role', textContent: `${ROLES[m.role]}:` })] : []),
        el('span', { className: 'gv-legend-name', textContent: m.name }),
        el('span', {
          className: 'gv-legend-meta',
          textContent: (m.file ? `${m.file}, ` : '') +
            `${m.joints.length} joints, ${m.frames} frames at ${+m.fps.toFixed(3)} fps` +
            (m.hands.length ? '' : ', no hand joints found'),
        }),
      ]));
    });
    const grounded = [...new Set(this.motions.filter((m) => m.groundRoot).map((m) => m.groundRoot.name))];
    legend.append(el('div', {
      className: 'gv-legend-note',
      textContent: `Hand trails: the last ${TRAIL_SECONDS} s (thin: whole clip). ` +
        `Foot trails: the last ${FOOT_TRAIL_SECONDS} s, rings where a foot is planted. ` +
        (grounded.length ? `${grounded.join(', ')}: ground projection, a dot without a bone. ` : '') +
        'Drag to orbit, wheel to zoom, space to play/pause, arrows to step.',
    }));
    this.container.append(legend);
    this.legend = legend;
    this._updatePlayButton();
  }

  // Per motion, per hand: the width (CSS px) and opacity of the recent and
  // the whole-clip trail, as their materials have them.
  trailStyles() {
    const style = (line) => ({
      width: line.material.linewidth, opacity: line.material.opacity, visible: line.visible,
    });
    return this.motions.map((m) => m.trails.map((t) => ({
      recent: style(t.recent), full: style(t.full),
    })));
  }

  // Per motion: its foot joints, whether their trails and marks are shown,
  // each joint's contact per frame, and what is drawn now (the last point
  // of each trail, in world space, and the joints with a mark).
  footState() {
    const v = new Vector3();
    return this.motions.map((m) => ({
      joints: m.feet.map((b) => b.name),
      visible: m.marks.visible,
      contacts: m.footTrails.map((t) => Array.from(t.contacts)),
      trailEnds: m.footTrails.map((t) => {
        const n = t.recent.geometry.instanceCount;
        if (!(n > 0) || n === Infinity) return null;
        const a = t.recent.geometry.attributes.instanceStart.data.array;
        return v.fromArray(a, 6 * n - 3).applyMatrix4(m.inner.matrixWorld).toArray();
      }),
      marked: m.marked.map((b) => b.name),
    }));
  }

  setFeetVisible(on) {
    for (const m of this.motions) {
      for (const t of m.footTrails) t.recent.visible = on;
      m.marks.visible = on;
    }
  }

  // Per motion, what is drawn now in world space: each joint's sphere (in
  // the BVH's joint order) and each bone's ends, with the transform that
  // places the motion's own coordinates in the scene. For tests.
  drawnPose() {
    const m4 = new Matrix4();
    const v = new Vector3();
    return this.motions.map((m) => {
      const joints = m.joints.map((bone, j) => {
        m.spheres.getMatrixAt(j, m4);
        return [bone.name, v.setFromMatrixPosition(m4).toArray()];
      });
      const a = m.boneLines.geometry.attributes.position.array;
      const bones = m.links.map(([child, parent], k) => ({
        parent: parent.name, child: child.name,
        from: Array.from(a.subarray(6 * k + 3, 6 * k + 6)),
        to: Array.from(a.subarray(6 * k, 6 * k + 3)),
      }));
      return { joints, bones, placement: m.inner.matrixWorld.toArray() };
    });
  }

  setTrailsVisible(on) {
    for (const m of this.motions) {
      for (const t of m.trails) { t.full.visible = on; t.recent.visible = on; }
    }
  }

  _onKey(e) {
    if (e.target && (e.target.tagName === 'INPUT' || e.target.tagName === 'SELECT') &&
        e.target.type !== 'range' && e.target.type !== 'checkbox') return;
    if (e.code === 'Space') {
      e.preventDefault();
      this.playing ? this.pause() : this.play();
    } else if (e.code === 'ArrowRight' || e.code === 'ArrowLeft') {
      e.preventDefault();
      this.pause();
      this.seekFrame(this.frame + (e.code === 'ArrowRight' ? 1 : -1));
    }
  }

  get frame() {
    return Math.min(this.frameCount - 1, Math.max(0, Math.floor(this.time * this.fps + 1e-6)));
  }

  motionFrame(m) {
    return m.frames === 0 ? 0 : Math.min(m.frames - 1, Math.floor(this.time * m.fps + 1e-6));
  }

  play() {
    if (!this.loop && this.frame >= this.frameCount - 1) this.time = 0;
    this.playing = true;
    this._last = performance.now();
    this._updatePlayButton();
  }

  pause() {
    this.playing = false;
    this._updatePlayButton();
  }

  _updatePlayButton() {
    this.playButton.textContent = this.playing ? 'Pause' : 'Play';
  }

  seekFrame(frame) {
    const f = Math.min(this.frameCount - 1, Math.max(0, Math.round(frame)));
    this.seekTime(f / this.fps);
  }

  seekTime(t) {
    this.time = Math.min(Math.max(t, 0), this.duration);
    this._apply();
  }

  _apply() {
    const m4 = new Matrix4();
    const v = new Vector3();
    for (const m of this.motions) {
      const f = Math.min(this.time * m.fps, Math.max(m.frames - 1, 0));
      m.setFrame(f);
      m.outer.updateMatrixWorld(true);
      m.joints.forEach((bone, j) => {
        bone.getWorldPosition(v);
        m.spheres.setMatrixAt(j, m4.makeTranslation(v.x, v.y, v.z));
      });
      m.spheres.instanceMatrix.needsUpdate = true;
      const bones = m.boneLines.geometry.attributes.position;
      m.links.forEach(([child, parent], k) => {
        child.getWorldPosition(v);
        v.toArray(bones.array, 6 * k);
        parent.getWorldPosition(v);
        v.toArray(bones.array, 6 * k + 3);
      });
      bones.needsUpdate = true;
      const end = Math.floor(f + 1e-6);
      for (const trails of [m.trails, m.footTrails]) {
        for (const t of trails) {
          const start = Math.max(0, end - t.span);
          const buffer = t.recent.geometry.attributes.instanceStart.data;
          buffer.array.set(t.segments.subarray(6 * start, 6 * end));
          buffer.needsUpdate = true;
          t.recent.geometry.instanceCount = end - start;
        }
      }
      // A ring on the floor under each foot joint in contact at this frame.
      m.marked.length = 0;
      m.feet.forEach((bone, k) => {
        if (!m.footTrails[k].contacts[end]) return;
        bone.getWorldPosition(v);
        m.marks.setMatrixAt(m.marked.length, m4.makeTranslation(v.x, this.floor + 0.001 * this.height, v.z));
        m.marked.push(bone);
      });
      m.marks.count = m.marked.length;
      m.marks.instanceMatrix.needsUpdate = true;
    }
    const frame = this.frame;
    if (Number(this.scrub.value) !== frame) this.scrub.value = String(frame);
    this.timeText.textContent =
      `frame ${frame} / ${this.frameCount - 1}  ${this.time.toFixed(2)} s`;
  }

  _tick(now) {
    const dt = Math.min(0.1, Math.max(0, (now - this._last) / 1000));
    this._last = now;
    if (this.playing) {
      let t = this.time + dt * this.speed;
      if (t >= this.duration) {
        if (this.loop && this.duration > 0) {
          t %= this.duration;
        } else {
          t = (this.frameCount - 1) / this.fps;
          this.pause();
        }
      }
      this.seekTime(t);
    }
    this.controls.update();
    this.renderer.render(this.scene, this.camera);
    this.labelRenderer.render(this.scene, this.camera);
  }

  resize() {
    const w = this.stage.clientWidth || 1;
    const h = this.stage.clientHeight || 1;
    this.renderer.setSize(w, h);
    this.labelRenderer.setSize(w, h);
    this.camera.aspect = w / h;
    this.camera.updateProjectionMatrix();
  }

  dispose() {
    this.renderer.setAnimationLoop(null);
    window.removeEventListener('resize', this._resize);
    window.removeEventListener('keydown', this._keys);
    this.controls.dispose();
    this.scene.traverse((o) => {
      if (o.geometry) o.geometry.dispose();
      if (o.material) o.material.dispose();
    });
    this.renderer.dispose();
    this.stage.remove();
    this.bar.remove();
    this.legend.remove();
  }
}
