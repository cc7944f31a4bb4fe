#include <cstdio>
#include <iostream>

#include "commands.hpp"
#include "mocap/feature_input.hpp"
#include "offline_options.hpp"

namespace kinespec::tools {

const std::string kPositionsUsage =
    R"(usage: kinespec positions CLIP [--first N] [--count N] [--rate-hz R]

Forward kinematics of a clip: prints world joint positions (file units), one line per frame and
joint: `frame joint_index joint_name x y z`, full precision. End Sites are joints named
<parent>_end; a wrist's End Site of no length that the profile takes for the fingers is put 0.6
forearm lengths beyond the wrist (docs/capture.md, "Bring your own skeleton"). The first lines (starting
with #) give the skeleton profile and body height.

  --first N   first frame (0-based, default 0)
  --count N   number of frames (default: all)
)";

int cmd_positions(cli::Args& args) {
  const auto first = args.integer_or("first", 0);
  const auto count = args.integer_or("count", -1);
  const auto rate = args.number("rate-hz");
  const auto pos = args.positionals();
  if (pos.size() != 1) throw cli::UsageError("expected one clip");
  // with a profile, the body height from its segments; without one, the rest pose's extent
  mocap::LoadedClip lc;
  std::string profile = "none";
  try {
    lc = mocap::load_clip(pos[0], rate, args.value_or("profile", ""));
    profile = lc.profile.name;
  } catch (const mocap::ParseError&) {
    throw;
  } catch (const std::exception&) {
    lc.clip = mocap::read_clip(pos[0], rate);
    lc.body_height = mocap::neutral_height(lc.clip.skeleton);
  }
  const mocap::Clip& clip = lc.clip;
  const double height = lc.body_height;
  std::printf("# clip %s format %s frames %zu rate_hz %.17g profile %s body_height %.17g\n",
              pos[0].c_str(), clip.format.c_str(), clip.frames, clip.rate_hz(), profile.c_str(),
              height);
  if (first < 0 || std::size_t(first) >= clip.frames) throw cli::UsageError("--first out of range");
  const std::size_t end =
      count < 0 ? clip.frames : std::min(clip.frames, std::size_t(first + count));
  mocap::Pose pose;
  const std::size_t nch = clip.skeleton.channel_count();
  for (std::size_t f = std::size_t(first); f < end; ++f) {
    mocap::forward_kinematics(clip.skeleton, clip.values.data() + f * nch, pose);
    for (std::size_t j = 0; j < pose.positions.size(); ++j) {
      const auto& p = pose.positions[j];
      std::printf("%zu %zu %s %.17g %.17g %.17g\n", f, j, clip.skeleton.joints[j].name.c_str(),
                  p.x(), p.y(), p.z());
    }
  }
  return 0;
}

}  // namespace kinespec::tools
