// Scoring the candidates of the automatic rig mapping (rig_automap.cc): which
// joint of a chain plays each slot of a limb, and how well a joint's name
// fits the torso. The mapper pairs and assembles the limbs these score.
// Internal to core/src/motion.
#ifndef GESTYLE_MOTION_RIG_AUTOMAP_SCORE_H_
#define GESTYLE_MOTION_RIG_AUTOMAP_SCORE_H_

#include <array>
#include <limits>
#include <string>
#include <vector>

#include "rig_names.h"

namespace gestyle::motion {

// One limb: which chain joint plays each of its slots (an arm's collar,
// upper arm, forearm and hand; a leg's thigh, shin, foot and toe).
struct LimbFit {
  bool feasible = false;
  double score = -std::numeric_limits<double>::infinity();
  std::array<int, 4> joint = {-1, -1, -1, -1};  // rig joints
  std::array<double, 4> confidence{};
  std::array<std::string, 4> evidence;
  std::array<int, 4> rival = {-1, -1, -1, -1};  // as likely, if any
  int name_side = 0;  // +1/-1 by the chain's names, 0 when they say none
};
// The best placement of an arm's (`arm`) or a leg's slots on `chain` (rig
// joints, from the limb's top down; at most 16), by the joints' `names` (one
// per rig joint); infeasible when the chain cannot hold the required slots.
LimbFit FitLimb(const std::vector<int>& chain,
                const std::vector<NameInfo>& names, bool arm);

// How well a name fits the hips, spine or chest: a torso name or none is
// fine, one clearly naming something else is not.
double TorsoScore(const NameInfo& n);

}  // namespace gestyle::motion

#endif  // GESTYLE_MOTION_RIG_AUTOMAP_SCORE_H_
