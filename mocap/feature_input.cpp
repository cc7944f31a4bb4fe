#include "feature_input.hpp"

#include <stdexcept>

#include "dsp/pose.hpp"

namespace kinespec::mocap {

FeatureInput feature_input(const Clip& clip, const ResolvedProfile& profile,
                           PelvisOrientation orientation) {
  FeatureInput in;
  in.frames = clip.frames;
  in.rate_hz = clip.rate_hz();
  in.profile = profile;
  in.body_height = neutral_height(clip.skeleton);
  if (!(in.body_height > 0)) {
    throw std::runtime_error(clip.source + ": the neutral pose has no height (" +
                             std::to_string(in.body_height) + "); cannot normalise");
  }
  const std::size_t nch = clip.skeleton.channel_count();
  const std::size_t nj = clip.skeleton.joints.size();
  in.channels.resize(clip.frames * dsp::kFeatureChannels);
  Pose pose;
  std::vector<double> world(3 * nj);
  for (std::size_t f = 0; f < clip.frames; ++f) {
    forward_kinematics(clip.skeleton, clip.values.data() + f * nch, pose);
    for (std::size_t j = 0; j < nj; ++j)
      for (int a = 0; a < 3; ++a) world[3 * j + std::size_t(a)] = pose.positions[j][a];
    const auto pel = std::size_t(profile.pelvis);
    const Eigen::Matrix3d r =
        orientation == PelvisOrientation::root_joint
            ? pose.rotations[pel]
            : dsp::pelvis_frame_from_points(pose.positions[std::size_t(profile.left_hip)],
                                            pose.positions[std::size_t(profile.right_hip)],
                                            pose.positions[std::size_t(profile.spine)]);
    dsp::to_pelvis_frame(
        std::span<const double>(world), profile.major, r, pose.positions[pel], in.body_height,
        std::span<double>(in.channels).subspan(f * dsp::kFeatureChannels, dsp::kFeatureChannels));
  }
  return in;
}

void world_frame(const Clip& clip, std::size_t frame, Pose& pose, std::vector<float>& xyz,
                 std::array<float, 4>& root_wxyz) {
  const std::size_t nch = clip.skeleton.channel_count();
  forward_kinematics(clip.skeleton, clip.values.data() + frame * nch, pose);
  xyz.resize(3 * pose.positions.size());
  for (std::size_t j = 0; j < pose.positions.size(); ++j)
    for (int a = 0; a < 3; ++a) xyz[3 * j + std::size_t(a)] = float(pose.positions[j][a]);
  const Eigen::Quaterniond q = Eigen::Quaterniond(pose.rotations[0]).normalized();
  root_wxyz = {float(q.w()), float(q.x()), float(q.y()), float(q.z())};
}

LoadedClip load_clip(const std::string& path, std::optional<double> rate_hz,
                     const std::string& profile_file) {
  LoadedClip lc{read_clip(path, rate_hz), {}};
  const auto names = joint_names(lc.clip.skeleton);
  if (!profile_file.empty()) {
    const SkeletonProfile p = read_profile_file(profile_file);
    auto r = resolve(p, names);
    if (!r) throw std::runtime_error(path + ": skeleton lacks joints named in " + profile_file);
    lc.profile = *r;
  } else {
    try {
      lc.profile = detect_profile(names);
    } catch (const std::runtime_error& e) {
      throw std::runtime_error(path + ": " + e.what());
    }
  }
  return lc;
}

}  // namespace kinespec::mocap
