// AutoMapRig (rig_automap.h): the humanoid found in a hierarchy by its
// shape and its names.
#include "gestyle/motion/rig_automap.h"

#include <algorithm>
#include <array>
#include <cctype>
#include <cmath>
#include <limits>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "Eigen/Core"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "gestyle/motion/kinematics.h"
#include "rig_automap_score.h"
#include "rig_names.h"

namespace gestyle::motion {
namespace {

using Vec3 = Eigen::Vector3d;

// Debian's Abseil has its own string_view type, which std::string_view does
// not convert to.
absl::string_view Av(std::string_view s) { return {s.data(), s.size()}; }

bool IsAncestorOrSelf(const Skeleton& s, int ancestor, int joint) {
  for (int j = joint; j >= 0; j = s.parent(j)) {
    if (j == ancestor) return true;
  }
  return false;
}

// The hierarchy of the body joints alone (NameKind::kBody): each one's parent
// is its nearest body ancestor.
struct BodyTree {
  std::vector<int> parent;
  std::vector<std::vector<int>> children;
  std::vector<bool> body;
};

BodyTree MakeBodyTree(const Skeleton& s, const std::vector<NameInfo>& names) {
  const int n = s.num_joints();
  BodyTree t;
  t.parent.assign(n, -1);
  t.children.resize(n);
  t.body.assign(n, false);
  for (int j = 0; j < n; ++j) {
    t.body[j] = names[j].kind == NameKind::kBody;
    if (!t.body[j]) continue;
    int p = s.parent(j);
    while (p >= 0 && !t.body[p]) p = s.parent(p);
    t.parent[j] = p;
    if (p >= 0) t.children[p].push_back(j);
  }
  return t;
}

// From `start`, down while a joint has exactly one body child.
std::vector<int> ChainFrom(const BodyTree& t, int start) {
  std::vector<int> chain = {start};
  while (chain.size() < 16 && t.children[chain.back()].size() == 1) {
    chain.push_back(t.children[chain.back()][0]);
  }
  return chain;
}

// ---- The whole body.

struct Pair {
  int branch = -1;
  std::array<int, 2> start{};  // the two chains' first joints
  std::array<LimbFit, 2> fit;
};

struct Body {
  double score = -std::numeric_limits<double>::infinity();
  const Pair* arms = nullptr;
  const Pair* legs = nullptr;
  std::array<int, kModelJoints> joint;
  std::array<double, kModelJoints> confidence{};
  std::array<std::string, kModelJoints> evidence;
  std::vector<std::string> problems;
  Body() { joint.fill(-1); }
};

int BodyLca(const BodyTree& t, int a, int b) {
  std::vector<int> up;
  for (int j = a; j >= 0; j = t.parent[j]) up.push_back(j);
  for (int j = b; j >= 0; j = t.parent[j]) {
    if (std::find(up.begin(), up.end(), j) != up.end()) return j;
  }
  return -1;
}

// Joints from `top` (excluded) down to `bottom` (included), body tree.
std::vector<int> BodyPath(const BodyTree& t, int top, int bottom) {
  std::vector<int> path;
  for (int j = bottom; j >= 0 && j != top; j = t.parent[j]) path.push_back(j);
  std::reverse(path.begin(), path.end());
  return path;
}

// The chest's other body chain most like a neck and head, its score and the
// runner-up's: a close runner-up leaves the neck and the head ambiguous.
struct NeckChain {
  int start = -1;
  double best = -std::numeric_limits<double>::infinity();
  double second = -std::numeric_limits<double>::infinity();
  std::vector<int> chain;
};

// Where the neck, the head and the chest joint fall on the neck chain, and
// the evidence for each.
struct NeckHead {
  int chest_joint = -1;
  int neck = -1;
  int head = -1;
  std::string neck_evidence;
  std::string head_evidence;
  double neck_confidence = 0;
  double head_confidence = 0;
};

void Put(Body& body, int k, int j, double confidence, std::string evidence) {
  body.joint[k] = j;
  body.confidence[k] = j < 0 ? 0 : confidence;
  body.evidence[k] = std::move(evidence);
}

// The character's up, forward and left in its rest pose, and whether the
// feet gave forward (else a convention is assumed).
struct Facing {
  Vec3 up = Vec3::UnitY();
  Vec3 left = Vec3::Zero();
  bool from_feet = false;
};

class Mapper {
 public:
  explicit Mapper(const Skeleton& s) : s_(s), rest_(RestPositions(s)) {
    for (int j = 0; j < s.num_joints(); ++j) {
      names_.push_back(ReadName(s.joint(j).name));
    }
    tree_ = MakeBodyTree(s, names_);
  }

  RigAutoMap Run();

 private:
  std::string Name(int j) const {
    return j < 0 ? "?" : absl::StrCat("'", s_.joint(j).name, "'");
  }
  void FindPairs();
  // `legs` null: an upper-body rig, its hips the bottom of the spine
  // (LeglessHips).
  std::optional<Body> Assemble(const Pair& arms, const Pair* legs) const;
  int LeglessHips(int chest) const;
  // Assemble's steps.
  int HipsFor(const Pair& arms, const Pair* legs) const;
  NeckChain FindNeckChain(const Pair& arms, const Vec3& up) const;
  NeckHead PlaceNeckAndHead(const NeckChain& nc, int chest,
                            std::vector<int>& spine_path) const;
  double ScoreBody(const Pair& arms, const Pair* legs, int hips,
                   const NeckChain& nc, const NeckHead& nh,
                   const std::vector<int>& spine_path, const Vec3& up) const;
  void PutTorso(Body& body, int hips, int chest,
                const std::vector<int>& spine_path, const NeckHead& nh,
                const std::vector<int>& neck_chain) const;
  void PutLimbs(Body& body) const;
  // Run's steps.
  std::vector<Body> AssembleBodies() const;
  Facing FacingOf(const Body& body) const;
  std::string SettleSides(Body& body, const Facing& facing) const;
  void MarkRivals(const std::vector<Body>& bodies, RigAutoMap& out) const;
  void ListProblems(bool has_legs, RigAutoMap& out) const;
  RigAutoMap Guess(std::string why) const;

  const Skeleton& s_;
  std::vector<Vec3> rest_;
  std::vector<NameInfo> names_;
  BodyTree tree_;
  std::vector<Pair> arm_pairs_;
  std::vector<Pair> leg_pairs_;
};

void Mapper::FindPairs() {
  for (int b = 0; b < s_.num_joints(); ++b) {
    const std::vector<int>& kids = tree_.children[b];
    if (!tree_.body[b] || kids.size() < 2) continue;
    std::vector<std::vector<int>> chains;
    std::vector<LimbFit> arm_fit;
    std::vector<LimbFit> leg_fit;
    for (int c : kids) {
      chains.push_back(ChainFrom(tree_, c));
      const bool long_enough = chains.back().size() >= 3;
      arm_fit.push_back(long_enough ? FitLimb(chains.back(), names_, true)
                                    : LimbFit{});
      leg_fit.push_back(long_enough ? FitLimb(chains.back(), names_, false)
                                    : LimbFit{});
    }
    for (size_t i = 0; i < kids.size(); ++i) {
      for (size_t k = i + 1; k < kids.size(); ++k) {
        const int si = arm_fit[i].name_side;
        const int sk = arm_fit[k].name_side;
        if (si != 0 && si == sk) continue;  // both left, or both right
        if (arm_fit[i].feasible && arm_fit[k].feasible) {
          arm_pairs_.push_back(
              {b, {kids[i], kids[k]}, {arm_fit[i], arm_fit[k]}});
        }
        if (leg_fit[i].feasible && leg_fit[k].feasible) {
          leg_pairs_.push_back(
              {b, {kids[i], kids[k]}, {leg_fit[i], leg_fit[k]}});
        }
      }
    }
  }
}

// The hips of a rig with no legs: on the body path up to the chest, the
// first joint named as hips (pelvis, hip...), else the lowest body joint;
// -1 when that leaves no spine joint between it and the chest, or when
// something hangs from it beside the spine that could be legs under names
// not read as such (RigHipsLookLegless).
int Mapper::LeglessHips(int chest) const {
  std::vector<int> path;  // root first, the chest last
  for (int j = chest; j >= 0; j = tree_.parent[j]) path.push_back(j);
  std::reverse(path.begin(), path.end());
  if (path.size() < 3) return -1;
  int hips = path[0];
  for (size_t i = 0; i + 2 < path.size(); ++i) {
    if (names_[path[i]].role[kRHips] >= 0.5) {
      hips = path[i];
      break;
    }
  }
  const std::vector<int> spine = BodyPath(tree_, hips, chest);
  if (spine.size() < 2 || !RigHipsLookLegless(s_, hips, spine[0])) return -1;
  return hips;
}

// The hips for these arms and legs: where the legs and the spine meet, or for
// an upper-body rig the bottom of its spine; -1 when the limbs overlap (the
// legs must not hold the chest, nor the arms the legs) or none is found. Its
// own step: every candidate body is refused here before any scoring.
int Mapper::HipsFor(const Pair& arms, const Pair* legs) const {
  const int chest = arms.branch;
  if (legs == nullptr) return LeglessHips(chest);
  for (int start : legs->start) {
    if (IsAncestorOrSelf(s_, start, chest)) return -1;
  }
  for (int start : arms.start) {
    if (IsAncestorOrSelf(s_, start, legs->start[0]) ||
        IsAncestorOrSelf(s_, start, legs->start[1])) {
      return -1;
    }
  }
  return BodyLca(tree_, legs->branch, chest);
}

// Its own step: every other chain from the chest competes, and the runner-up
// is kept to judge the winner's margin.
NeckChain Mapper::FindNeckChain(const Pair& arms, const Vec3& up) const {
  const int chest = arms.branch;
  NeckChain out;
  for (int c : tree_.children[chest]) {
    if (c == arms.start[0] || c == arms.start[1]) continue;
    const std::vector<int> chain = ChainFrom(tree_, c);
    double neck = 0, head = 0, limb = 0;
    int sided = 0;
    for (int j : chain) {
      neck = std::max(neck, names_[j].role[kRNeck]);
      head = std::max(head, names_[j].role[kRHead]);
      if (names_[j].best >= 0.8 && names_[j].best_role >= kRCollar) limb += 1;
      sided += names_[j].side != 0;
    }
    double v = neck + head + (chain.size() >= 2 ? 0.2 : 0) - 0.5 * limb -
               (sided > 0 ? 0.5 : 0);
    if (up.norm() > 0 && (rest_[chain.back()] - rest_[chest]).dot(up) > 0) {
      v += 0.1;
    }
    if (v > out.best) {
      out.second = out.best;
      out.best = v;
      out.start = c;
      out.chain = chain;
    } else if (v > out.second) {
      out.second = v;
    }
  }
  return out;
}

// Its own step: the names decide first, the place on the chain second, and a
// neck-named chest (3ds Max's Biped) moves the chest down the spine, so
// `spine_path` (hips excluded, the chest last) may lose its top.
NeckHead Mapper::PlaceNeckAndHead(const NeckChain& nc, int chest,
                                  std::vector<int>& spine_path) const {
  NeckHead out;
  out.chest_joint = chest;
  if (nc.start < 0) return out;
  const std::vector<int>& neck_chain = nc.chain;
  int& neck = out.neck;
  int& head = out.head;
  for (int j : neck_chain) {
    if (names_[j].role[kRNeck] >= 0.5) {
      neck = j;
      break;
    }
  }
  const bool neck_named = neck >= 0;
  if (!neck_named && neck_chain.size() >= 2) neck = neck_chain[0];
  bool past_neck = neck < 0;
  for (int j : neck_chain) {
    if (past_neck && j != neck && names_[j].role[kRHead] >= 0.5) {
      head = j;
      break;
    }
    if (j == neck) past_neck = true;
  }
  const bool head_named = head >= 0;
  if (!head_named && neck_chain.back() != neck) head = neck_chain.back();
  // 3ds Max's Biped: the clavicles and the head hang from the neck.
  if (neck < 0 && names_[chest].role[kRNeck] >= 0.5 && spine_path.size() >= 3) {
    neck = chest;
    out.chest_joint = spine_path[spine_path.size() - 2];
    spine_path.pop_back();
    out.neck_evidence = "name (the arms hang from it)";
    out.neck_confidence = 0.9;
  } else if (neck_named) {
    out.neck_evidence = "name";
    out.neck_confidence = names_[neck].role[kRNeck] >= 0.95 ? 1.0 : 0.9;
  } else if (neck >= 0) {
    const bool against =
        names_[neck].best >= 0.8 && names_[neck].best_role != kRTorso;
    out.neck_confidence = against ? 0.3 : 0.7;
    out.neck_evidence = against ? "its place, against its name"
                                : "its place: the first joint above the chest";
  }
  if (head_named) {
    out.head_evidence = "name";
    out.head_confidence = names_[head].role[kRHead] >= 0.95 ? 1.0 : 0.9;
  } else if (head >= 0) {
    const bool against =
        names_[head].best >= 0.8 && names_[head].best_role != kRTorso;
    const size_t len = neck_chain.size();
    out.head_confidence = against ? 0.3 : len <= 2 ? 0.7 : len == 3 ? 0.6 : 0.4;
    out.head_evidence =
        absl::StrCat("its place: the last of ", len, " joints above the chest");
  }
  if (nc.best - nc.second < 0.05 && !neck_named && !head_named) {
    out.neck_confidence = std::min(out.neck_confidence, 0.4);
    out.head_confidence = std::min(out.head_confidence, 0.4);
    out.neck_evidence += " (another chain from the chest fits as well)";
    out.head_evidence += " (another chain from the chest fits as well)";
  }
  return out;
}

// Its own step: the one number the candidate bodies are ranked by; the terms
// are added in this order so that ties stay as they were.
double Mapper::ScoreBody(const Pair& arms, const Pair* legs, int hips,
                         const NeckChain& nc, const NeckHead& nh,
                         const std::vector<int>& spine_path,
                         const Vec3& up) const {
  double score = 0;
  for (const LimbFit& f : arms.fit) score += f.score;
  if (legs != nullptr) {
    for (const LimbFit& f : legs->fit) score += f.score;
  }
  if (nc.start >= 0) score += std::max(nc.best, 0.0);
  score -= nh.neck < 0 || nh.head < 0 ? 2 : 0;
  // The spine's joints carry no limb names.
  for (int j : spine_path) {
    if (names_[j].best >= 0.8 && names_[j].best_role >= kRNeck) score -= 1;
  }
  score += TorsoScore(names_[hips]) + TorsoScore(names_[nh.chest_joint]);
  // A standing rest pose: the feet below the hips, the head above.
  if (up.norm() > 0) {
    for (int side = 0; legs != nullptr && side < 2; ++side) {
      const LimbFit& f = legs->fit[side];
      if ((rest_[f.joint[2]] - rest_[hips]).dot(up) < 0) score += 0.25;
    }
    if (nh.head >= 0 && (rest_[nh.head] - rest_[hips]).dot(up) > 0) {
      score += 0.25;
    }
  }
  return score;
}

// The hips, spine, chest, neck and head with their evidence. Its own step:
// the torso's joints are placed by structure, the limbs' by their fits.
void Mapper::PutTorso(Body& body, int hips, int chest,
                      const std::vector<int>& spine_path, const NeckHead& nh,
                      const std::vector<int>& neck_chain) const {
  const int chest_joint = nh.chest_joint;
  const double hips_c = TorsoScore(names_[hips]);
  Put(body, kHips, hips,
      names_[hips].role[kRHips] >= 0.95 ? 1.0
      : body.legs == nullptr            ? std::min(hips_c, 0.6)
                                        : std::min(hips_c, 0.8),
      names_[hips].role[kRHips] >= 0.95 ? "name"
      : body.legs == nullptr
          ? "structure: the bottom of the spine (the rig has no legs)"
          : "structure: where the legs and the spine meet");
  if (spine_path.size() >= 2) {
    const int spine = spine_path[0];
    const NameInfo& n = names_[spine];
    Put(body, kSpine, spine,
        n.role[kRTorso] >= 0.95 ? 1.0 : std::min(TorsoScore(n), 0.8),
        n.role[kRTorso] >= 0.95 ? "name"
                                : "structure: the first joint above the hips");
  } else {
    Put(body, kSpine, -1, 0,
        absl::StrCat("no joint between the hips ", Name(hips),
                     " and the chest ", Name(chest_joint)));
  }
  {
    const NameInfo& n = names_[chest_joint];
    Put(body, kChest, chest_joint,
        n.role[kRTorso] >= 0.95 ? 1.0 : std::min(TorsoScore(n), 0.8),
        absl::StrCat(n.role[kRTorso] >= 0.95 ? "name; " : "",
                     chest_joint == chest
                         ? "structure: where the arms and the neck meet"
                         : "structure: below the neck the arms hang from"));
  }
  Put(body, kNeck, nh.neck, nh.neck_confidence,
      nh.neck >= 0
          ? nh.neck_evidence
          : absl::StrCat(
                "no neck above the chest ", Name(chest_joint),
                neck_chain.empty()
                    ? ""
                    : absl::StrCat(" (only ", Name(neck_chain[0]), ")")));
  Put(body, kHead, nh.head, nh.head_confidence,
      nh.head >= 0 ? nh.head_evidence
                   : absl::StrCat("no head above the neck ", Name(nh.neck)));
}

// The arms' and the legs' joints from their fits, chain 0 taken as the left
// (Run settles the sides once the whole body is known, hence its own step).
void Mapper::PutLimbs(Body& body) const {
  for (int limb = 0; limb < 2; ++limb) {
    if (limb == 1 && body.legs == nullptr) {
      for (int k = kUpperLegL; k < kModelJoints; ++k) {
        Put(body, k, -1, 0,
            "none: the rig has no legs (the model's estimated legs are added "
            "to the result unless --lower-body content)");
      }
      continue;
    }
    const Pair& p = limb == 0 ? *body.arms : *body.legs;
    for (int side = 0; side < 2; ++side) {
      const int base = limb == 0 ? (side == 0 ? kShoulderL : kShoulderR)
                                 : (side == 0 ? kUpperLegL : kUpperLegR);
      const LimbFit& f = p.fit[side];
      for (int s = 0; s < 4; ++s) {
        std::string evidence = f.evidence[s];
        if (f.rival[s] >= 0) {
          absl::StrAppend(&evidence, "; ", Name(f.rival[s]), " as likely");
        }
        if (f.joint[s] < 0 && s == 3 && limb == 1) {
          evidence =
              "none: the rig has no toe (held at the model's reference "
              "pose, nothing written back)";
        }
        Put(body, base + s, f.joint[s], f.confidence[s], std::move(evidence));
      }
    }
  }
}

std::optional<Body> Mapper::Assemble(const Pair& arms, const Pair* legs) const {
  const int chest = arms.branch;
  const int hips = HipsFor(arms, legs);
  if (hips < 0 || hips == chest) return std::nullopt;
  const Vec3 up = rest_[chest] - rest_[hips];
  const NeckChain neck_chain = FindNeckChain(arms, up);
  // The spine, from the hips up to the chest.
  std::vector<int> spine_path = BodyPath(tree_, hips, chest);
  const NeckHead nh = PlaceNeckAndHead(neck_chain, chest, spine_path);
  Body body;
  body.arms = &arms;
  body.legs = legs;
  body.score = ScoreBody(arms, legs, hips, neck_chain, nh, spine_path, up);
  PutTorso(body, hips, chest, spine_path, nh, neck_chain.chain);
  PutLimbs(body);
  return body;
}

RigAutoMap Mapper::Guess(std::string why) const {
  // No body found: each model joint's best-named joint, for the profile to
  // edit.
  RigAutoMap out;
  out.problems.push_back(std::move(why));
  constexpr std::array<int, kModelJoints> kRole = {
      kRHips,    kRTorso, kRTorso,  kRNeck,     kRHead,    kRCollar, kRUpperArm,
      kRForeArm, kRHand,  kRCollar, kRUpperArm, kRForeArm, kRHand,   kRThigh,
      kRShin,    kRFoot,  kRToe,    kRThigh,    kRShin,    kRFoot,   kRToe};
  for (int k = 0; k < kModelJoints; ++k) {
    const int side =
        (k >= kShoulderL && k <= kHandL) || (k >= kUpperLegL && k <= kToesL) ? 1
        : k > kHead ? -1
                    : 0;
    double best = 0.5;
    for (int j = 0; j < s_.num_joints(); ++j) {
      if (names_[j].kind != NameKind::kBody || names_[j].side != side) continue;
      double e = names_[j].role[kRole[k]];
      // The chest: the last torso joint; the spine: the first.
      if (k == kChest && e > 0) e += 1e-6 * j;
      if (e > best) {
        best = e;
        out.joint[k] = j;
      }
    }
    out.evidence[k] =
        out.joint[k] >= 0 ? "name only (no body found)" : "no joint named so";
    if (out.joint[k] < 0 && !ModelJointIsOptional(k)) {
      out.problems.push_back(
          absl::StrCat(Av(ModelJointNames()[k]), ": no joint named so"));
    }
  }
  out.confidence_overall = 0;
  return out;
}

// Every pair of arms with every pair of legs; with none, the arms alone as an
// upper-body rig. Its own step: the candidates, before any ranking.
std::vector<Body> Mapper::AssembleBodies() const {
  std::vector<Body> bodies;
  for (const Pair& arms : arm_pairs_) {
    for (const Pair& legs : leg_pairs_) {
      if (std::optional<Body> b = Assemble(arms, &legs)) {
        bodies.push_back(*std::move(b));
      }
    }
  }
  // No body with legs: an upper-body rig, if its hips have nothing that
  // could be legs (the arm chains themselves may look like a leg pair).
  if (bodies.empty()) {
    for (const Pair& arms : arm_pairs_) {
      if (std::optional<Body> b = Assemble(arms, nullptr)) {
        bodies.push_back(*std::move(b));
      }
    }
  }
  return bodies;
}

// Best first, ties in the order found. (std::sort on the positions, not
// std::stable_sort: GCC 12's temporary buffer for it is freed with the
// wrong deallocator under AddressSanitizer, as style.cc notes.)
void RankBodies(std::vector<Body>& bodies) {
  std::vector<size_t> order(bodies.size());
  for (size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::sort(order.begin(), order.end(), [&](size_t a, size_t b) {
    if (bodies[a].score != bodies[b].score) {
      return bodies[a].score > bodies[b].score;
    }
    return a < b;
  });
  std::vector<Body> sorted;
  sorted.reserve(bodies.size());
  for (size_t i : order) sorted.push_back(std::move(bodies[i]));
  bodies = std::move(sorted);
}

// The character's up and forward in its rest pose. Its own step: the sides
// are read off it when the names do not give them.
Facing Mapper::FacingOf(const Body& body) const {
  const int hips = body.joint[kHips];
  const int chest = body.joint[kChest];
  Facing out;
  Vec3& up = out.up;
  up = rest_[chest] - rest_[hips];
  up = up.norm() > 0 ? up.normalized() : Vec3::UnitY();
  Vec3 forward = Vec3::Zero();
  double foot_length = 0;
  for (int side = 0; body.legs != nullptr && side < 2; ++side) {
    const LimbFit& f = body.legs->fit[side];
    const int foot = f.joint[2];
    std::optional<Vec3> d;
    if (f.joint[3] >= 0) {
      d = rest_[f.joint[3]] - rest_[foot];
    } else if (const auto& end = s_.joint(foot).end_site; end.has_value()) {
      d = *end;
    } else {
      for (int c = foot + 1; c < s_.num_joints(); ++c) {
        if (s_.parent(c) == foot) {
          d = rest_[c] - rest_[foot];
          break;
        }
      }
    }
    if (!d.has_value()) continue;
    foot_length += d->norm();
    forward += *d - d->dot(up) * up;
  }
  out.from_feet = foot_length > 0 && forward.norm() > 0.3 * foot_length;
  if (out.from_feet) {
    forward.normalize();
  } else {
    // BVH's convention: facing +Z with Y up; Blender's: -Y with Z up.
    forward =
        std::abs(up.z()) > std::abs(up.y()) ? Vec3(0, -1, 0) : Vec3(0, 0, 1);
    forward = (forward - forward.dot(up) * up);
    forward = forward.norm() > 1e-9 ? forward.normalized() : Vec3::UnitX();
  }
  out.left = up.cross(forward);
  return out;
}

// Left and right: by the names, else by the rest pose; the two sides' joints
// swapped where chain 0 is the right one. Returns how the sides were told
// (RigAutoMap::sides). Its own step: it rewrites the winner's limbs only.
std::string Mapper::SettleSides(Body& body, const Facing& facing) const {
  std::vector<std::string> side_notes;
  bool all_named = true;
  double side_cap = 1.0;
  for (int limb = 0; limb < 2; ++limb) {
    if (limb == 1 && body.legs == nullptr) continue;
    const Pair& p = limb == 0 ? *body.arms : *body.legs;
    const int a = p.fit[0].name_side;
    const int b = p.fit[1].name_side;
    int first_is_left;  // +1: chain 0 is the left one
    if (a != 0 || b != 0) {
      first_is_left = a != 0 ? a : -b;
    } else {
      all_named = false;
      Vec3 ma = Vec3::Zero(), mb = Vec3::Zero();
      for (int s = 0; s < 4; ++s) {
        if (p.fit[0].joint[s] >= 0) ma += rest_[p.fit[0].joint[s]];
        if (p.fit[1].joint[s] >= 0) mb += rest_[p.fit[1].joint[s]];
      }
      const double d = (ma - mb).dot(facing.left);
      first_is_left = d >= 0 ? 1 : -1;
      const double cap = std::abs(d) < 1e-9 * (1 + ma.norm()) ? 0.4
                         : facing.from_feet                   ? 0.9
                                                              : 0.6;
      side_cap = std::min(side_cap, cap);
      side_notes.push_back(absl::StrCat(
          limb == 0 ? "arms" : "legs",
          " by geometry (the character's left "
          "is up x forward, forward ",
          facing.from_feet ? "read off the feet" : "assumed", ")"));
    }
    if (first_is_left < 0) {
      // Swap the two sides' joints.
      const int l = limb == 0 ? kShoulderL : kUpperLegL;
      const int r = limb == 0 ? kShoulderR : kUpperLegR;
      for (int s = 0; s < 4; ++s) {
        std::swap(body.joint[l + s], body.joint[r + s]);
        std::swap(body.confidence[l + s], body.confidence[r + s]);
        std::swap(body.evidence[l + s], body.evidence[r + s]);
      }
    }
    if (a == 0 && b == 0) {
      const int l = limb == 0 ? kShoulderL : kUpperLegL;
      const int r = limb == 0 ? kShoulderR : kUpperLegR;
      for (int s = 0; s < 4; ++s) {
        for (int k : {l + s, r + s}) {
          if (body.joint[k] < 0) continue;
          body.confidence[k] = std::min(body.confidence[k], side_cap);
          absl::StrAppend(&body.evidence[k], "; side by geometry");
        }
      }
    }
  }
  return all_named ? "names" : absl::StrJoin(side_notes, "; ");
}

// Another body as good: the joints where it differs are ambiguous (for
// a limb, the two sides' joints together: the other bodies' sides are
// not settled). Its own step: it compares the ranked bodies, not one body.
void Mapper::MarkRivals(const std::vector<Body>& bodies,
                        RigAutoMap& out) const {
  auto mirror = [](int k) {
    if (k >= kShoulderL && k <= kHandL) return k + 4;
    if (k >= kShoulderR && k <= kHandR) return k - 4;
    if (k >= kUpperLegL && k <= kToesL) return k + 4;
    if (k >= kUpperLegR && k <= kToesR) return k - 4;
    return k;
  };
  for (size_t i = 1; i < bodies.size(); ++i) {
    if (bodies[0].score - bodies[i].score > 0.25) break;
    const std::array<int, kModelJoints>& other = bodies[i].joint;
    for (int k = 0; k < kModelJoints; ++k) {
      const int m = mirror(k);
      const bool same =
          (other[k] == out.joint[k] && other[m] == out.joint[m]) ||
          (other[k] == out.joint[m] && other[m] == out.joint[k]);
      if (same || out.confidence[k] <= 0.4) continue;
      out.confidence[k] = 0.4;
      const int rival = other[k] == out.joint[k] ? other[m] : other[k];
      absl::StrAppend(&out.evidence[k], "; ", Name(rival),
                      " as likely (another chain fits as well)");
    }
  }
}

// The problems a user must fix (a required joint missing, or one below the
// confidence the binding accepts) and the overall confidence, the least of
// the joints'. Its own step: it reads the finished mapping only.
void Mapper::ListProblems(bool has_legs, RigAutoMap& out) const {
  const std::array<std::string_view, kModelJoints> model = ModelJointNames();
  double least = 1.0;
  for (int k = 0; k < kModelJoints; ++k) {
    if (out.joint[k] < 0) {
      if (!ModelJointIsOptional(k) && !(!has_legs && ModelJointIsLeg(k))) {
        least = 0;
        out.problems.push_back(
            absl::StrCat(Av(model[k]), ": ", out.evidence[k]));
      }
      continue;
    }
    least = std::min(least, out.confidence[k]);
    if (out.confidence[k] < kMinRigMapConfidence) {
      out.problems.push_back(
          absl::StrFormat("%s %s (%.1f): %s", model[k], Name(out.joint[k]),
                          out.confidence[k], out.evidence[k]));
    }
  }
  out.confidence_overall = least;
}

RigAutoMap Mapper::Run() {
  FindPairs();
  std::vector<Body> bodies = AssembleBodies();
  if (bodies.empty()) {
    return Guess(absl::StrCat(
        "found no humanoid: no joint where two leg chains (thigh, shin, "
        "foot) and a spine meet, the spine leading up to a joint where two "
        "arm chains (collar, upper arm, forearm, hand) and a neck meet (",
        arm_pairs_.size(), " pairs of chains looked like arms, ",
        leg_pairs_.size(), " like legs)"));
  }
  RankBodies(bodies);
  Body& body = bodies[0];
  RigAutoMap out;
  out.sides = SettleSides(body, FacingOf(body));
  out.joint = body.joint;
  out.confidence = body.confidence;
  out.evidence = body.evidence;
  MarkRivals(bodies, out);
  ListProblems(body.legs != nullptr, out);
  return out;
}

}  // namespace

bool RigHipsLookLegless(const Skeleton& skeleton, int hips, int toward_spine) {
  if (hips < 0 || toward_spine < 0) return false;
  int spine_child = toward_spine;
  while (spine_child >= 0 && skeleton.parent(spine_child) != hips) {
    spine_child = skeleton.parent(spine_child);
  }
  if (spine_child < 0) return false;
  // Depth-first order: a joint's subtree is the run after it of joints
  // whose parents lie in it, each one a step below its parent.
  std::vector<int> depth(skeleton.num_joints(), 0);
  for (int c = hips + 1; c < skeleton.num_joints(); ++c) {
    const int p = skeleton.parent(c);
    if (p < hips) break;  // past the hips' subtree
    if (p == hips) {
      depth[c] = c == spine_child ? 0 : 1;
    } else if (depth[p] > 0) {
      depth[c] = depth[p] + 1;
    }
    if (depth[c] >= 3) return false;
  }
  return true;
}

RigAutoMap AutoMapRig(const Skeleton& skeleton) {
  if (skeleton.num_joints() == 0 || !skeleton.Validate().ok()) {
    RigAutoMap out;
    out.problems.push_back("not a valid skeleton");
    return out;
  }
  return Mapper(skeleton).Run();
}

std::string RigProfileJson(const Skeleton& skeleton,
                           const std::array<int, kModelJoints>& joint,
                           std::string_view name, bool pretty) {
  nlohmann::ordered_json joints = nlohmann::ordered_json::object();
  const std::array<std::string_view, kModelJoints> model = ModelJointNames();
  for (int k = 0; k < kModelJoints; ++k) {
    const std::string key(model[k]);
    if (joint[k] >= 0 && joint[k] < skeleton.num_joints()) {
      joints[key] = skeleton.joint(joint[k]).name;
    } else if (ModelJointIsOptional(k)) {
      joints[key] = nlohmann::ordered_json::array();
    } else {
      joints[key] = "?";
    }
  }
  nlohmann::ordered_json doc = nlohmann::ordered_json::object();
  doc["name"] = std::string(name);
  doc["joints"] = std::move(joints);
  if (!pretty)
    return doc.dump(-1, ' ', false,
                    nlohmann::ordered_json::error_handler_t::replace);
  // One key a line under "joints".
  std::string out = absl::StrCat("{\n  \"name\": ", doc["name"].dump(),
                                 ",\n  \"joints\": {\n");
  bool first = true;
  for (const auto& [key, value] : doc["joints"].items()) {
    absl::StrAppend(
        &out, first ? "" : ",\n", "    \"", key, "\": ",
        value.dump(-1, ' ', false,
                   nlohmann::ordered_json::error_handler_t::replace));
    first = false;
  }
  absl::StrAppend(&out, "\n  }\n}");
  return out;
}

std::string UnmappedJointReason(const Skeleton& skeleton,
                                const RigBinding& binding, int joint) {
  if (joint < 0 || joint >= skeleton.num_joints() ||
      static_cast<int>(binding.model_joint_of.size()) !=
          skeleton.num_joints()) {
    return "";
  }
  const std::array<std::string_view, kModelJoints> model = ModelJointNames();
  const NameInfo n = ReadName(skeleton.joint(joint).name);
  std::string kind;
  switch (n.kind) {
    case NameKind::kEnd:
      kind = "end joint";
      break;
    case NameKind::kTwist:
      kind = absl::StrCat(n.kind_word, " bone");
      break;
    case NameKind::kHelper:
      kind = absl::StrCat("helper (", n.kind_word, ")");
      break;
    case NameKind::kFinger:
      kind = "finger";
      break;
    case NameKind::kFace:
      kind = absl::StrCat("face (", n.kind_word, ")");
      break;
    case NameKind::kOther:
      kind = n.kind_word;
      break;
    case NameKind::kBody:
      break;
  }
  const int k = binding.model_joint_of[joint];
  if (k >= 0) {
    if (binding.joint[k] == joint) return "";
    return absl::StrCat("folded into ", Av(model[k]),
                        kind.empty() ? "" : absl::StrCat(" (", kind, ")"));
  }
  const int hips = binding.joint[kHips];
  if (hips >= 0 && IsAncestorOrSelf(skeleton, joint, hips)) {
    return kind.empty() ? "above the hips"
                        : absl::StrCat(kind, ", above the hips");
  }
  if (!kind.empty()) return kind;
  // A body joint: between two mapped ones, or below one.
  int above = -1;
  for (int p = skeleton.parent(joint); p >= 0; p = skeleton.parent(p)) {
    if (binding.model_joint_of[p] >= 0) {
      above = binding.model_joint_of[p];
      break;
    }
  }
  int below = -1;
  for (int m = 0; m < kModelJoints && below < 0; ++m) {
    if (binding.joint[m] >= 0 &&
        IsAncestorOrSelf(skeleton, joint, binding.joint[m])) {
      below = m;
    }
  }
  auto named = [&](int m) {
    return absl::StrCat(Av(model[m]), " '",
                        skeleton.joint(binding.joint[m]).name, "'");
  };
  if (above >= 0 && below >= 0) {
    return absl::StrCat("between ", named(above), " and ", named(below));
  }
  if (above >= 0) return absl::StrCat("below ", named(above));
  return "not on the body's chains";
}

}  // namespace gestyle::motion
