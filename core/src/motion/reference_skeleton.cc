// The Bandai Namco Research Motion Dataset 1 skeleton as a BVH hierarchy
// (bone offsets of dataset-1_bye_normal_001.bvh, CC BY-NC 4.0): the default
// skeleton of streams that do not send their own.
#include "gestyle/motion/reference_skeleton.h"

#include <cstdio>
#include <cstdlib>

#include "gestyle/motion/bvh.h"

namespace gestyle::motion {
namespace {

constexpr char kBandaiHierarchy[] = R"bvh(
HIERARCHY
ROOT joint_Root
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Hips
  {
    OFFSET 0.0408292 93.9915 0.0639531
    CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
    JOINT Spine
    {
      OFFSET 15.7357 0 0
      CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
      JOINT Chest
      {
        OFFSET 8.98455 -0.406207 0
        CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
        JOINT Neck
        {
          OFFSET 16.3773 0 0
          CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
          JOINT Head
          {
            OFFSET 6.45672 0 0
            CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
            End Site
            {
              OFFSET 10 0 0
            }
          }
        }
        JOINT Shoulder_L
        {
          OFFSET 12.9942 -0.242716 4.98039
          CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
          JOINT UpperArm_L
          {
            OFFSET 5.34809 0 0
            CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
            JOINT LowerArm_L
            {
              OFFSET 24.3286 1.87007e-05 0
              CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
              JOINT Hand_L
              {
                OFFSET 22.2916 0 0
                CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
                End Site
                {
                  OFFSET 5 0 0
                }
              }
            }
          }
        }
        JOINT Shoulder_R
        {
          OFFSET 12.9945 -0.242716 -4.98039
          CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
          JOINT UpperArm_R
          {
            OFFSET -5.34813 0 0
            CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
            JOINT LowerArm_R
            {
              OFFSET -24.3289 0.000322201 0
              CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
              JOINT Hand_R
              {
                OFFSET -22.2915 -0.000108084 0
                CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
                End Site
                {
                  OFFSET -5 0 0
                }
              }
            }
          }
        }
      }
    }
    JOINT UpperLeg_L
    {
      OFFSET -2.19248 -6.46944 0
      CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
      JOINT LowerLeg_L
      {
        OFFSET 39.0811 0 -1.23785e-05
        CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
        JOINT Foot_L
        {
          OFFSET 40.9854 0 -1.26872e-05
          CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
          JOINT Toes_L
          {
            OFFSET 11.7543 0 0
            CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
            End Site
            {
              OFFSET 5 0 0
            }
          }
        }
      }
    }
    JOINT UpperLeg_R
    {
      OFFSET -2.19251 6.46944 0
      CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
      JOINT LowerLeg_R
      {
        OFFSET -39.0811 0 0
        CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
        JOINT Foot_R
        {
          OFFSET -40.9854 0 0
          CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
          JOINT Toes_R
          {
            OFFSET -11.7543 0 0
            CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
            End Site
            {
              OFFSET -5 0 0
            }
          }
        }
      }
    }
  }
}
MOTION
Frames: 0
Frame Time: 0.0166667
)bvh";

}  // namespace

std::string_view BandaiHierarchyBvh() { return kBandaiHierarchy + 1; }

const Skeleton& BandaiReferenceSkeleton() {
  static const Skeleton* const skeleton = [] {
    absl::StatusOr<Motion> m = ParseBvh(BandaiHierarchyBvh(), "<bandai>");
    // A compiled-in constant: failing to parse it is a build defect.
    if (!m.ok()) {
      std::fprintf(stderr, "BandaiReferenceSkeleton: %s\n",
                   std::string(m.status().message()).c_str());
      std::abort();
    }
    return new Skeleton(m->skeleton);
  }();
  return *skeleton;
}

}  // namespace gestyle::motion
