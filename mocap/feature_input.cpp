#include "feature_input.hpp"

#include <cmath>
#include <filesystem>
#include <numbers>
#include <stdexcept>

#include "detect_profile.hpp"
#include "dsp/pose.hpp"

namespace kinespec::mocap {

namespace {
Eigen::Matrix3d orientation_of(const LoadedClip& lc, const Pose& pose) {
  return pose.rotations[std::size_t(lc.profile.pelvis)] * lc.pelvis_axes;
}
}  // namespace

FeatureInput feature_input(const LoadedClip& lc, PelvisOrientation orientation) {
  const Clip& clip = lc.clip;
  const ResolvedProfile& profile = lc.profile;
  FeatureInput in;
  in.frames = clip.frames;
  in.rate_hz = clip.rate_hz();
  in.profile = profile;
  in.body_height = lc.body_height;
  if (!(in.body_height > 0)) {
    throw std::runtime_error(clip.source + ": the skeleton has no height (" +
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
            ? orientation_of(lc, pose)
            : dsp::pelvis_frame_from_points(pose.positions[std::size_t(profile.left_hip)],
                                            pose.positions[std::size_t(profile.right_hip)],
                                            pose.positions[std::size_t(profile.spine)]);
    dsp::to_pelvis_frame(
        std::span<const double>(world), profile.major, r, pose.positions[pel], in.body_height,
        std::span<double>(in.channels).subspan(f * dsp::kFeatureChannels, dsp::kFeatureChannels));
  }
  return in;
}

void world_frame(const LoadedClip& lc, std::size_t frame, Pose& pose, std::vector<float>& xyz,
                 std::array<float, 4>& root_wxyz) {
  const Clip& clip = lc.clip;
  const std::size_t nch = clip.skeleton.channel_count();
  forward_kinematics(clip.skeleton, clip.values.data() + frame * nch, pose);
  xyz.resize(3 * pose.positions.size());
  for (std::size_t j = 0; j < pose.positions.size(); ++j)
    for (int a = 0; a < 3; ++a) xyz[3 * j + std::size_t(a)] = float(pose.positions[j][a]);
  const Eigen::Quaterniond q = Eigen::Quaterniond(orientation_of(lc, pose)).normalized();
  root_wxyz = {float(q.w()), float(q.x()), float(q.y()), float(q.z())};
}

Eigen::Matrix3d pelvis_axes(const Skeleton& sk, const ResolvedProfile& p) {
  Pose rest;
  forward_kinematics(sk, nullptr, rest);
  const auto at = [&](int j) { return rest.positions[std::size_t(j)]; };
  const Eigen::Matrix3d body = dsp::pelvis_frame_from_points(at(p.left_hip), at(p.right_hip), at(p.spine));
  const Eigen::Matrix3d m = rest.rotations[std::size_t(p.pelvis)].transpose() * body;
  // the nearest signed permutation: each column's largest entry, if they are distinct axes
  Eigen::Matrix3d snapped = Eigen::Matrix3d::Zero();
  bool used[3] = {false, false, false};
  for (int c = 0; c < 3; ++c) {
    int r = 0;
    m.col(c).cwiseAbs().maxCoeff(&r);
    if (used[r]) return m;
    used[r] = true;
    snapped(r, c) = m(r, c) > 0 ? 1 : -1;
  }
  if (snapped.determinant() < 0) return m;
  const double cos_angle = ((snapped.transpose() * m).trace() - 1) / 2;
  return cos_angle > std::cos(30.0 * std::numbers::pi / 180) ? snapped : m;
}

std::string profile_beside(const std::string& clip_path) {
  namespace fs = std::filesystem;
  std::error_code ec;
  fs::path dir = fs::absolute(fs::path(clip_path), ec).parent_path();
  for (int depth = 0; depth < 64 && !dir.empty(); ++depth) {
    const fs::path f = dir / "profile.txt";
    if (fs::is_regular_file(f, ec)) return f.string();
    if (dir == dir.parent_path()) break;
    dir = dir.parent_path();
  }
  return "";
}

LoadedClip load_clip(const std::string& path, std::optional<double> rate_hz,
                     const std::string& profile_file) {
  LoadedClip lc{read_clip(path, rate_hz), {}};
  const auto names = joint_names(lc.clip.skeleton);
  const std::string file = profile_file.empty() ? profile_beside(path) : profile_file;
  if (!file.empty()) {
    const SkeletonProfile p = read_profile_file(file);
    auto r = resolve(p, names);
    if (!r) throw std::runtime_error(path + ": skeleton lacks joints named in " + file);
    lc.profile = *r;
  } else {
    try {
      lc.profile = detect_profile(lc.clip.skeleton, lc.clip.values.data());  // frame 0
    } catch (const std::runtime_error& e) {
      throw std::runtime_error(path + ": " + e.what());
    }
  }
  place_fingers(lc.clip.skeleton, lc.profile);
  lc.pelvis_axes = pelvis_axes(lc.clip.skeleton, lc.profile);
  lc.body_height = body_height(lc.clip.skeleton, lc.profile);
  return lc;
}

}  // namespace kinespec::mocap
