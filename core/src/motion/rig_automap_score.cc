// Candidate scoring of the automatic rig mapping (rig_automap_score.h).
#include "rig_automap_score.h"

#include <algorithm>
#include <array>
#include <functional>
#include <limits>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "rig_names.h"

namespace gestyle::motion {
namespace {

constexpr std::array<int, 4> kArmRoles = {kRCollar, kRUpperArm, kRForeArm,
                                          kRHand};
constexpr std::array<int, 4> kLegRoles = {kRThigh, kRShin, kRFoot, kRToe};

double SlotScore(const NameInfo& n, int role) {
  const double e = n.role[role];
  // A joint named as something else clearly, and not this at all: not it.
  if (e <= 0 && n.best >= 0.8) return -1.0;
  return e + 0.01;
}

// One placement of a limb's slots on a chain: the chain index of each slot
// (-1: left empty), and its score.
struct Candidate {
  std::array<int, 4> at;
  double score;
};

// A complete placement's score: its slots' name scores (`slots`) less what
// it leaves out. Its own step: the rules for the joints between and around
// the slots are read apart from the enumeration.
double PlacementScore(const std::array<int, 4>& at, double slots,
                      const std::vector<int>& chain,
                      const std::vector<NameInfo>& names,
                      const std::array<int, 4>& roles) {
  const int len = static_cast<int>(chain.size());
  int first = len, last = -1;
  for (int a : at) {
    if (a < 0) continue;
    first = std::min(first, a);
    last = std::max(last, a);
  }
  // Joints before the first slot (between the branch and the limb:
  // CMU's LHipJoint) and after the last cost a little; a clearly named
  // limb joint left out between two slots costs more.
  double total = slots - 0.1 * first - 0.05 * (len - 1 - last);
  int prev_role = -1;
  for (int i = first; i <= last; ++i) {
    int slot_here = -1;
    for (int s = 0; s < 4; ++s) {
      if (at[s] == i) slot_here = s;
    }
    if (slot_here >= 0) {
      prev_role = roles[slot_here];
      continue;
    }
    const NameInfo& n = names[chain[i]];
    if (n.best >= 0.8 && n.best_role != prev_role &&
        std::find(roles.begin(), roles.end(), n.best_role) != roles.end()) {
      total -= 0.3;
    }
  }
  return total;
}

// Every increasing placement of the slots on the chain (chains are at most
// 16 long), `required` slots always filled. Its own step: the search, apart
// from choosing among its results.
std::vector<Candidate> AllPlacements(const std::vector<int>& chain,
                                     const std::vector<NameInfo>& names,
                                     const std::array<int, 4>& roles,
                                     const std::array<bool, 4>& required) {
  const int len = static_cast<int>(chain.size());
  std::vector<Candidate> all;
  std::array<int, 4> at = {-1, -1, -1, -1};
  std::function<void(int, int, double)> place = [&](int slot, int from,
                                                    double score) {
    if (slot == 4) {
      all.push_back({at, PlacementScore(at, score, chain, names, roles)});
      return;
    }
    if (!required[slot]) {
      at[slot] = -1;
      place(slot + 1, from, score);
    }
    for (int i = from; i < len; ++i) {
      at[slot] = i;
      place(slot + 1, i + 1, score + SlotScore(names[chain[i]], roles[slot]));
    }
    at[slot] = -1;
  };
  place(0, 0, 0.0);
  return all;
}

// How sure slot `s` of the chosen placement is, and why (LimbFit's
// confidence, evidence and rival). Its own step: the wording of the evidence
// a user reads in `gestyle rig inspect`.
void RateSlot(LimbFit& fit, int s, int i, const std::vector<int>& chain,
              const std::vector<NameInfo>& names, int role, int rival,
              int used) {
  const int len = static_cast<int>(chain.size());
  const NameInfo& n = names[chain[i]];
  const double e = n.role[role];
  if (e >= 0.95) {
    fit.confidence[s] = 1.0;
    fit.evidence[s] = "name";
  } else if (e >= 0.5 && n.best_role == role) {
    fit.confidence[s] = 0.9;
    fit.evidence[s] = "name (a synonym)";
  } else if (e >= 0.25) {
    fit.confidence[s] = 0.9;
    fit.evidence[s] =
        absl::StrCat("name (", RoleWord(n.best_role), " or ", RoleWord(role),
                     ": its place in the chain decides)");
  } else if (n.best >= 0.8) {
    fit.confidence[s] = 0.3;
    fit.evidence[s] = absl::StrCat(
        "its place in the chain, against its "
        "name (a ",
        RoleWord(n.best_role), ")");
  } else if (rival >= 0) {
    fit.confidence[s] = 0.4;
    fit.evidence[s] =
        absl::StrCat("its place alone, in a chain of ", len, " joints");
    fit.rival[s] = rival;
  } else {
    fit.confidence[s] = len == used ? 0.7 : 0.6;
    fit.evidence[s] = absl::StrCat("its place in a chain of ", len,
                                   len == 1 ? " joint" : " joints");
  }
}

}  // namespace

LimbFit FitLimb(const std::vector<int>& chain,
                const std::vector<NameInfo>& names, bool arm) {
  const std::array<int, 4>& roles = arm ? kArmRoles : kLegRoles;
  // The toe is optional; the rest are required.
  const std::array<bool, 4> required = {true, true, true, arm};
  LimbFit fit;
  int side_sum = 0;
  for (int j : chain) side_sum += names[j].side;
  fit.name_side = side_sum > 0 ? 1 : side_sum < 0 ? -1 : 0;

  const std::vector<Candidate> all =
      AllPlacements(chain, names, roles, required);
  if (all.empty()) return fit;
  double best = -std::numeric_limits<double>::infinity();
  for (const Candidate& c : all) best = std::max(best, c.score);
  // The earliest of the best placements is taken (Rigify's upper_arm before
  // upper_arm.001, SMPL's wrist before its hand); the others show where
  // names do not decide.
  const Candidate* chosen = nullptr;
  std::vector<const Candidate*> ties;
  for (const Candidate& c : all) {
    if (c.score < best - 1e-6) continue;
    ties.push_back(&c);
    if (chosen == nullptr || c.at < chosen->at) chosen = &c;
  }
  fit.feasible = true;
  fit.score = best;
  int used = 0;
  for (int s = 0; s < 4; ++s) used += chosen->at[s] >= 0;
  for (int s = 0; s < 4; ++s) {
    const int i = chosen->at[s];
    if (i < 0) continue;
    fit.joint[s] = chain[i];
    int rival = -1;
    for (const Candidate* c : ties) {
      if (c->at[s] >= 0 && c->at[s] != i) rival = chain[c->at[s]];
    }
    RateSlot(fit, s, i, chain, names, roles[s], rival, used);
  }
  return fit;
}

double TorsoScore(const NameInfo& n) {
  // For the hips, spine and chest: a torso name or none is fine.
  if (n.role[kRTorso] >= 0.5 || n.role[kRHips] >= 0.5) return 1.0;
  if (n.best >= 0.8) return 0.3;
  return 0.8;
}

}  // namespace gestyle::motion
