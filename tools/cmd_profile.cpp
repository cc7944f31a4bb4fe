// kinespec profile CLIP: the skeleton mapping kinespec finds for a clip, and why, as a
// --profile file.
#include <cstdio>

#include "commands.hpp"
#include "mocap/feature_input.hpp"
#include "mocap/skeleton_map.hpp"

namespace kinespec::tools {

const std::string kProfileUsage =
    R"(usage: kinespec profile CLIP [--rate-hz R]

Prints the skeleton mapping kinespec uses for CLIP (BVH or ASF/AMC) in the --profile file
format (`ROLE JOINT`, a `# why` comment on each line), so it can be checked and saved:

  kinespec profile take.bvh > profile.txt      # beside the clips, it applies to every clip below

A built-in profile (cmu-asf, cgspeed-mb, cgspeed-daz, smpl, qtm, optitrack) is used where every
joint it names exists; otherwise the mapping is found from the joint names (Left/Right, L/R,
_L/_R, .L/.R, l/r, namespaces such as mixamorig:; UpperArm/ForeArm, UpLeg/Leg, Foot, Toe,
Shoulder/Clavicle, Spine/Chest, Hips/Pelvis ...) or, where they fail, from the topology and the
first frame's pose (which also checks the sides the names give). The header gives the body
height (segment lengths, any rest pose) and the pelvis axes. Exit status 1, with the roles it is not sure of, when no mapping is certain: then write
the file by hand (roles as printed) and give it with --profile FILE.
)";

namespace {
void print_header(const std::string& clip_path, const std::string& how, const mocap::Skeleton& sk,
                  const mocap::ResolvedProfile& r) {
  const Eigen::Matrix3d axes = mocap::pelvis_axes(sk, r);
  std::printf("# %s: %s, body height %.6g file units (from segment lengths; the rest pose's "
              "extent along y: %.6g)\n",
              clip_path.c_str(), how.c_str(), mocap::body_height(sk, r), mocap::neutral_height(sk));
  std::printf("# pelvis axes in the pelvis joint's frame: left (%g %g %g) up (%g %g %g) "
              "forward (%g %g %g)\n",
              axes(0, 0), axes(1, 0), axes(2, 0), axes(0, 1), axes(1, 1), axes(2, 1), axes(0, 2),
              axes(1, 2), axes(2, 2));
}
}  // namespace

int cmd_profile(cli::Args& args) {
  const auto rate = args.number("rate-hz");
  const auto pos = args.positionals();
  if (pos.size() != 1) throw cli::UsageError("expected one clip");
  const mocap::Clip clip = mocap::read_clip(pos[0], rate);
  const auto names = mocap::joint_names(clip.skeleton);
  const auto& roles = mocap::profile_roles();
  for (const auto& p : mocap::builtin_profiles())
    if (const auto r = mocap::resolve(p, names)) {
      print_header(pos[0], "built-in profile " + p.name, clip.skeleton, *r);
      const auto joints = mocap::role_joints(p);
      for (std::size_t i = 0; i < roles.size(); ++i)
        std::printf("%s %s\n", roles[i].c_str(), joints[i].c_str());
      return 0;
    }
  // the first frame: a rest pose need not be standing (bandai-1's lies along +X)
  const auto m = mocap::map_skeleton(clip.skeleton, clip.values.data());
  if (!m.ok()) {
    std::fprintf(stderr, "kinespec profile: %s: no certain mapping; not sure of:\n",
                 pos[0].c_str());
    for (const auto& u : m.unsure) std::fprintf(stderr, "  %s\n", u.c_str());
    std::fprintf(stderr, "what was found (complete it by hand and give it with --profile FILE):\n%s",
                 m.to_profile_file().c_str());
    return 1;
  }
  print_header(pos[0], "mapped by " + m.method, clip.skeleton, *mocap::resolve(m.profile, names));
  std::fputs(m.to_profile_file().c_str(), stdout);
  return 0;
}

}  // namespace kinespec::tools
