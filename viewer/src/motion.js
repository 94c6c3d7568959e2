// One BVH motion as the viewer uses it: three.js bones from BVHLoader, the
// per-frame channels of its clip, and a sampler that poses the bones at any
// (fractional) frame. Poses are applied directly from the keyframe arrays
// rather than through an AnimationMixer, so joint names that three.js's
// PropertyBinding cannot parse (':' or '.' in Mixamo-style names) still
// animate.
import { Quaternion, Vector3 } from 'three';
import { BVHLoader } from 'three/examples/jsm/loaders/BVHLoader.js';

// BVHLoader turns every "End Site" into a leaf bone called ENDSITE; these
// carry no channels and are not joints of the BVH skeleton.
export function isEndSite(bone) {
  return bone.name === 'ENDSITE' && bone.children.length === 0;
}

function frameTimeOf(text) {
  const m = /Frame\s+Time\s*:\s*([-+0-9.eE]+)/i.exec(text);
  const t = m ? Number(m[1]) : NaN;
  return Number.isFinite(t) && t > 0 ? t : 1 / 30;
}

// Scans BVHLoader's console.error complaints: it reports malformed input
// there instead of throwing.
function parseQuietly(text) {
  const errors = [];
  const original = console.error;
  console.error = (...args) => errors.push(args.join(' '));
  try {
    return { result: new BVHLoader().parse(text), errors };
  } finally {
    console.error = original;
  }
}

const LEFT = /(^|[^a-z])(l|left)([^a-z]|$)|^left|left$/i;
const RIGHT = /(^|[^a-z])(r|right)([^a-z]|$)|^right|right$/i;

function sideOf(name) {
  const spaced = name.replace(/([a-z])([A-Z])/g, '$1 $2');
  const l = LEFT.test(spaced);
  const r = RIGHT.test(spaced);
  if (l === r) return null;
  return l ? 'L' : 'R';
}

// The left and right joints whose names contain `part` (case-insensitive)
// and a side marker (Hand_L, LeftHand, l_hand...). Where several match, the
// shortest name wins (Hand_L over HandThumb1_L).
export function findPair(joints, part) {
  const pick = { L: null, R: null };
  const needle = part.toLowerCase();
  for (const bone of joints) {
    const lower = bone.name.toLowerCase();
    if (!lower.includes(needle)) continue;
    const side = sideOf(bone.name);
    if (!side) continue;
    if (!pick[side] || bone.name.length < pick[side].name.length) {
      pick[side] = bone;
    }
  }
  return pick.L && pick.R ? pick : null;
}

// The model's 21 joints (gestyle's ModelJointNames, rig.h), which a rig's
// joints are mapped onto.
export const MODEL_JOINTS = Object.freeze([
  'Hips', 'Spine', 'Chest', 'Neck', 'Head',
  'Shoulder_L', 'UpperArm_L', 'LowerArm_L', 'Hand_L',
  'Shoulder_R', 'UpperArm_R', 'LowerArm_R', 'Hand_R',
  'UpperLeg_L', 'LowerLeg_L', 'Foot_L', 'Toes_L',
  'UpperLeg_R', 'LowerLeg_R', 'Foot_R', 'Toes_R',
]);

// The model joints as bones, from a page entry's "joints" (model joint
// name -> index into `joints`, the BVH's joints in their order; -1 for one
// the rig lacks), as `gestyle view` maps the rig. A model joint without an
// index of `joints` is left out; null without a mapping.
export function modelJointsOf(joints, mapping) {
  if (!mapping || typeof mapping !== 'object' || Array.isArray(mapping)) return null;
  const model = {};
  for (const name of MODEL_JOINTS) {
    const index = Object.prototype.hasOwnProperty.call(mapping, name) ? mapping[name] : -1;
    if (Number.isInteger(index) && index >= 0 && index < joints.length) {
      model[name] = joints[index];
    }
  }
  return model;
}

// The pair of mapped model joints `left` and `right`, or null unless both
// are mapped.
function mappedPair(model, left, right) {
  return model && model[left] && model[right] ? { L: model[left], R: model[right] } : null;
}

// Whether `root` only projects the body onto the floor (Bandai's joint_Root,
// a "reference" or "trajectory" root) rather than being part of it, judged
// from the skeleton as it stands at frame 0 (`bones` and their world
// positions `pose`): the root has a single child joint; the root is at the
// floor (within 5% of the skeleton's height of its lowest point), its child
// at least a quarter of the height above it, and some other joint (a foot)
// back down near the floor. A pelvis root has the legs as children; an
// upper-body skeleton rooted at its pelvis has nothing back at the floor.
export function isGroundProjection(root, bones, pose) {
  const children = root.children.filter((c) => c.isBone && !isEndSite(c));
  if (children.length !== 1) return false;
  const child = children[0];
  let floor = Infinity, top = -Infinity, rootY = NaN, childY = NaN;
  bones.forEach((b, i) => {
    const y = pose[i].y;
    floor = Math.min(floor, y);
    top = Math.max(top, y);
    if (b === root) rootY = y;
    if (b === child) childY = y;
  });
  const height = top - floor;
  if (!(height > 0)) return false;
  const feet = bones.some((b, i) => b !== root && b !== child &&
    pose[i].y - floor <= 0.1 * height);
  return rootY - floor <= 0.05 * height && childY - rootY >= 0.25 * height && feet;
}

// The foot joints, left then right per part: the ankle (or foot) and the
// toes, from the page's mapping (Foot_*, Toes_*) or else by name. Where a
// rig has ankles its "foot" joints are the toes (SMPL's left_ankle,
// left_foot); a part found on neither side, or the same joint twice, is
// left out.
export function feetOf(model, joints) {
  const pairs = [
    mappedPair(model, 'Foot_L', 'Foot_R'),
    mappedPair(model, 'Toes_L', 'Toes_R'),
  ];
  if (!pairs[0] && !pairs[1]) {
    const ankle = findPair(joints, 'ankle');
    pairs[0] = ankle || findPair(joints, 'foot');
    pairs[1] = findPair(joints, 'toe') || (ankle ? findPair(joints, 'foot') : null);
  }
  const feet = [];
  for (const pair of pairs) {
    if (!pair) continue;
    for (const bone of [pair.L, pair.R]) {
      if (!feet.includes(bone)) feet.push(bone);
    }
  }
  return feet;
}

// Foot contact, as fractions of the figure's height (3 cm and 25 cm/s for
// a 1.7 m figure), so that clips in metres and in centimetres read alike.
export const CONTACT_HEIGHT = 0.018;
export const CONTACT_SPEED = 0.15;

// Per frame, 1 where the joint whose world positions are `path` (x, y, z
// per frame, Y up) touches the floor: no higher than its own 5th-percentile
// height over the clip plus CONTACT_HEIGHT * `height`, and moving
// horizontally (central difference; one-sided at the ends) slower than
// CONTACT_SPEED * `height` per second.
export function contactsOf(path, fps, height) {
  const n = path.length / 3;
  const out = new Uint8Array(n);
  if (n === 0) return out;
  const ys = new Float64Array(n);
  for (let f = 0; f < n; ++f) ys[f] = path[3 * f + 1];
  ys.sort();
  const low = ys[Math.floor(0.05 * (n - 1))] + CONTACT_HEIGHT * height;
  const slow = CONTACT_SPEED * height;
  for (let f = 0; f < n; ++f) {
    const a = Math.max(0, f - 1);
    const b = Math.min(n - 1, f + 1);
    const dt = b > a ? (b - a) / fps : Infinity;
    const speed = Math.hypot(path[3 * b] - path[3 * a], path[3 * b + 2] - path[3 * a + 2]) / dt;
    out[f] = path[3 * f + 1] <= low && speed < slow ? 1 : 0;
  }
  return out;
}

export class Motion {
  // Throws an Error naming `name` when the text is not a BVH that BVHLoader
  // reads consistently. `mapping`: the rig's model joints as the page maps
  // them (see modelJointsOf); without it the hands, shoulders and feet are
  // found by their names.
  constructor(name, text, mapping = null) {
    this.name = name;
    const { result, errors } = parseQuietly(text);
    if (errors.length > 0) {
      throw new Error(`${name}: ${errors[0]}`);
    }
    this.bones = result.skeleton.bones;
    this.root = this.bones[0];
    this.joints = this.bones.filter((b) => !isEndSite(b));
    const tracks = result.clip.tracks;
    if (tracks.length !== 2 * this.joints.length) {
      throw new Error(
        `${name}: ${tracks.length} animation tracks for ${this.joints.length} joints`);
    }
    // BVHLoader emits, per joint in depth-first order, a position track
    // then a quaternion track. It adds the OFFSET to the position channels;
    // gestyle (like most exporters that write 6 channels per joint) reads
    // position channels as the joint's local translation, replacing the
    // OFFSET, so the OFFSET is taken back out where a joint has them.
    const channelLines = [...text.matchAll(/^\s*CHANNELS\s+\d+([^\r\n]*)/gim)];
    if (channelLines.length !== this.joints.length) {
      throw new Error(
        `${name}: ${channelLines.length} CHANNELS lines for ${this.joints.length} joints`);
    }
    this.positions = [];
    this.quaternions = [];
    for (let j = 0; j < this.joints.length; ++j) {
      const values = Float32Array.from(tracks[2 * j].values);
      if (/position/i.test(channelLines[j][1])) {
        const o = this.joints[j].position;
        for (let k = 0; k < values.length; k += 3) {
          values[k] -= o.x;
          values[k + 1] -= o.y;
          values[k + 2] -= o.z;
        }
      }
      this.positions.push(values);
      this.quaternions.push(tracks[2 * j + 1].values);
    }
    this.frames = tracks.length > 0 ? tracks[0].times.length : 0;
    this.frameTime = frameTimeOf(text);
    this.fps = 1 / this.frameTime;
    this.duration = this.frames * this.frameTime;

    // The model joints as the rig maps them; name patterns only where the
    // page gave no mapping (or the mapping lacks the pair).
    this.model = modelJointsOf(this.joints, mapping);
    const hands = mappedPair(this.model, 'Hand_L', 'Hand_R') ||
      findPair(this.joints, 'hand') || findPair(this.joints, 'wrist');
    this.hands = hands ? [hands.L, hands.R] : [];
    this.shoulders = mappedPair(this.model, 'UpperArm_L', 'UpperArm_R') ||
      mappedPair(this.model, 'UpperLeg_L', 'UpperLeg_R');
    if (!this.shoulders) {
      for (const part of ['upperarm', 'shoulder', 'arm', 'upperleg', 'upleg', 'thigh']) {
        this.shoulders = findPair(this.joints, part);
        if (this.shoulders) break;
      }
    }
    this.feet = feetOf(this.model, this.joints);
    // Quaternion.slerpFlat writes into array slots, not a Quaternion.
    this._slerp = new Float64Array(4);
  }

  // Poses the bones at frame `f` (fractional frames interpolate: lerp for
  // positions, slerp for rotations). Does not update world matrices.
  setFrame(f) {
    if (this.frames === 0) return;
    const clamped = Math.min(Math.max(f, 0), this.frames - 1);
    const i0 = Math.floor(clamped);
    const i1 = Math.min(i0 + 1, this.frames - 1);
    const a = clamped - i0;
    for (let j = 0; j < this.joints.length; ++j) {
      const bone = this.joints[j];
      const p = this.positions[j];
      bone.position.set(
        p[3 * i0] + a * (p[3 * i1] - p[3 * i0]),
        p[3 * i0 + 1] + a * (p[3 * i1 + 1] - p[3 * i0 + 1]),
        p[3 * i0 + 2] + a * (p[3 * i1 + 2] - p[3 * i0 + 2]));
      const q = this.quaternions[j];
      if (a === 0) {
        bone.quaternion.fromArray(q, 4 * i0);
      } else {
        Quaternion.slerpFlat(this._slerp, 0, q, 4 * i0, q, 4 * i1, a);
        bone.quaternion.fromArray(this._slerp);
      }
    }
  }

  // Per-frame world positions of the hands and the bounds of every joint
  // over the clip, with the motion's root parented to `holder` (whose
  // transform must be the identity while this runs).
  precompute() {
    const v = new Vector3();
    const n = Math.max(this.frames, 1);
    this.handPaths = this.hands.map(() => new Float32Array(3 * n));
    this.footPaths = this.feet.map(() => new Float32Array(3 * n));
    this.samples = [];  // every joint at every frame, for the layout
    const stride = Math.max(1, Math.floor(this.frames / 600));
    for (let f = 0; f < n; ++f) {
      this.setFrame(f);
      this.root.updateMatrixWorld(true);
      this.hands.forEach((bone, k) => {
        bone.getWorldPosition(v);
        v.toArray(this.handPaths[k], 3 * f);
      });
      this.feet.forEach((bone, k) => {
        bone.getWorldPosition(v);
        v.toArray(this.footPaths[k], 3 * f);
      });
      if (f % stride === 0 || f === n - 1) {
        for (const bone of this.bones) {
          this.samples.push(bone.getWorldPosition(new Vector3()));
        }
      }
    }
    this.setFrame(0);
    this.root.updateMatrixWorld(true);
    this.pose0 = this.bones.map((b) => b.getWorldPosition(new Vector3()));
    this.shoulders0 = this.shoulders
      ? [this.shoulders.L.getWorldPosition(new Vector3()),
         this.shoulders.R.getWorldPosition(new Vector3())]
      : null;
    // A root the rig maps to the Hips is the body's, whatever it stands on.
    const hips = this.model ? this.model.Hips : null;
    this.groundRoot = this.root !== hips && isGroundProjection(this.root, this.bones, this.pose0)
      ? this.root : null;
    // The bones to draw, [child, parent]: every joint to its parent but the
    // pelvis to a ground-projection root.
    this.links = this.bones
      .filter((b) => b.parent && b.parent.isBone && b.parent !== this.groundRoot)
      .map((b) => [b, b.parent]);
  }
}
