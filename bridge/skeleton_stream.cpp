#include "skeleton_stream.hpp"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <stdexcept>

namespace kinespec::bridge {

void AxisConversion::position(const float in[3], float out[3]) const noexcept {
  const double s = metres_per_unit;
  if (z_up) {
    out[0] = float(in[0] * s);
    out[1] = float(in[2] * s);
    out[2] = float(-in[1] * s);
  } else {
    for (int k = 0; k < 3; ++k) out[k] = float(in[k] * s);
  }
}

std::array<float, 4> AxisConversion::orientation(const float q[4]) const noexcept {
  const double x = q[0], y = q[1], z = q[2], w = q[3];
  if (!z_up) return {float(w), float(x), float(y), float(z)};
  // The same rotation in the new axes: c q c* with c = (cos(-45 deg), sin(-45 deg) X), the
  // rotation of -90 degrees about X. Its axis (x, y, z) turns like a position, its angle stays:
  // a segment at rest (identity, upright in QTM) is at rest here too, as kinespec's pelvis frame
  // expects (and a turn about QTM's up axis is a turn about Y).
  return {float(w), float(x), float(z), float(-y)};
}

namespace {
/// v rotated by the unit quaternion (x, y, z, w) q: v + 2 w (u x v) + 2 u x (u x v), u = q's axis.
void rotate(const double* q, const double* v, double* out) noexcept {
  const double t[3] = {2 * (q[1] * v[2] - q[2] * v[1]), 2 * (q[2] * v[0] - q[0] * v[2]),
                       2 * (q[0] * v[1] - q[1] * v[0])};
  out[0] = v[0] + q[3] * t[0] + (q[1] * t[2] - q[2] * t[1]);
  out[1] = v[1] + q[3] * t[1] + (q[2] * t[0] - q[0] * t[2]);
  out[2] = v[2] + q[3] * t[2] + (q[0] * t[1] - q[1] * t[0]);
}
/// a b for quaternions (x, y, z, w): the rotation b, then a.
void multiply(const double* a, const double* b, double* out) noexcept {
  out[0] = a[3] * b[0] + a[0] * b[3] + a[1] * b[2] - a[2] * b[1];
  out[1] = a[3] * b[1] - a[0] * b[2] + a[1] * b[3] + a[2] * b[0];
  out[2] = a[3] * b[2] + a[0] * b[1] - a[1] * b[0] + a[2] * b[3];
  out[3] = a[3] * b[3] - a[0] * b[0] - a[1] * b[1] - a[2] * b[2];
}
}  // namespace

void SkeletonStream::compose(stream::FrameData& out) {
  // joints are ordered parents first: a parent's world transform is ready before its children
  for (std::size_t j = 0; j < world_.size(); ++j) {
    auto& w = world_[j];
    double* q = &w[3];
    const double norm = std::sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
    if (norm > 0)
      for (int k = 0; k < 4; ++k) q[k] /= norm;
    if (info_.parents[j] >= 0) {
      const auto& p = world_[std::size_t(info_.parents[j])];
      double offset[3], rotation[4];
      rotate(&p[3], &w[0], offset);
      multiply(&p[3], q, rotation);
      for (int k = 0; k < 3; ++k) w[std::size_t(k)] = p[std::size_t(k)] + offset[k];
      for (int k = 0; k < 4; ++k) q[k] = rotation[k];
    }
    const float position[3] = {float(w[0]), float(w[1]), float(w[2])};
    axes_.position(position, &out.positions[3 * j]);
  }
  const float root[4] = {float(world_[0][3]), float(world_[0][4]), float(world_[0][5]),
                         float(world_[0][6])};
  out.root_orientation = axes_.orientation(root);
}

SkeletonStream::SkeletonStream(std::string stream_id, std::uint32_t session, double rate_hz,
                               std::string source, const std::vector<SegmentDef>& segments,
                               AxisConversion axes)
    : axes_(axes) {
  if (segments.empty()) throw std::invalid_argument("skeleton " + stream_id + " has no segments");
  if (segments.size() > stream::kMaxJoints)
    throw std::invalid_argument("skeleton " + stream_id + " has " +
                                std::to_string(segments.size()) + " segments (at most " +
                                std::to_string(stream::kMaxJoints) + ")");
  std::unordered_map<std::uint32_t, std::size_t> index_of;  // id -> position in `segments`
  for (std::size_t i = 0; i < segments.size(); ++i)
    if (!index_of.emplace(segments[i].id, i).second)
      throw std::invalid_argument("skeleton " + stream_id + " has segment id " +
                                  std::to_string(segments[i].id) + " twice");
  std::size_t roots = 0;
  for (const auto& s : segments) {
    if (!s.parent_id) {
      ++roots;
      continue;
    }
    if (!index_of.count(*s.parent_id))
      throw std::invalid_argument("skeleton " + stream_id + ": segment " + s.name + "'s parent " +
                                  std::to_string(*s.parent_id) + " is no segment of it");
  }
  if (roots != 1)
    throw std::invalid_argument("skeleton " + stream_id + " has " + std::to_string(roots) +
                                " root segments (needs one)");
  // Parents first, siblings in the system's order: repeatedly place what has a placed parent.
  std::vector<char> placed(segments.size(), 0);
  while (info_.joint_names.size() < segments.size()) {
    const std::size_t before = info_.joint_names.size();
    for (std::size_t i = 0; i < segments.size(); ++i) {
      if (placed[i]) continue;
      const auto& s = segments[i];
      int parent = -1;
      if (s.parent_id) {
        const auto it = joint_of_id_.find(*s.parent_id);
        if (it == joint_of_id_.end()) continue;  // its parent comes later
        parent = int(it->second);
      }
      joint_of_id_[s.id] = info_.joint_names.size();
      info_.joint_names.push_back(s.name);
      info_.parents.push_back(parent);
      placed[i] = 1;
    }
    if (info_.joint_names.size() == before)
      throw std::invalid_argument("skeleton " + stream_id + ": its segments' parents form a cycle");
  }
  for (std::size_t j = 0; j < info_.joint_names.size(); ++j) {
    std::string n = info_.joint_names[j];
    std::transform(n.begin(), n.end(), n.begin(), [](unsigned char c) { return std::tolower(c); });
    if (n == "head") head_ = j;
  }
  info_.stream_id = std::move(stream_id);
  info_.session = session;
  info_.rate_hz = rate_hz;
  info_.source = std::move(source);
  info_.units.assign(1, 'm');  // (assigning the literal trips GCC 12's -Wrestrict, bug 105329)
  info_.up_axis = wire::UP_Y;
  seen_.resize(info_.joint_names.size());
}

Parsed SkeletonStream::frame(std::span<const SegmentSample> segments, std::uint64_t sequence,
                             std::uint64_t capture_time_ns, stream::FrameData& out) {
  const std::size_t n = info_.joint_names.size();
  if (segments.size() != n)
    return Parsed::failure(std::to_string(segments.size()) + " segments, the definition has " +
                           std::to_string(n));
  out.stream_id = info_.stream_id;
  out.session = info_.session;
  out.sequence = sequence;
  out.capture_time_ns = capture_time_ns;
  out.positions.resize(3 * n);
  std::fill(seen_.begin(), seen_.end(), 0);
  if (local_) world_.resize(n);
  for (const SegmentSample& s : segments) {
    const auto it = joint_of_id_.find(s.id);
    if (it == joint_of_id_.end())
      return Parsed::failure("segment id " + std::to_string(s.id) + " is not defined");
    if (seen_[it->second]++)
      return Parsed::failure("segment id " + std::to_string(s.id) + " twice");
    for (float v : s.position)
      if (!std::isfinite(v))
        return Parsed::failure("segment " + info_.joint_names[it->second] + " not tracked");
    if (local_) {
      for (float v : s.rotation)
        if (!std::isfinite(v))
          return Parsed::failure("segment " + info_.joint_names[it->second] + " not tracked");
      auto& w = world_[it->second];
      for (int k = 0; k < 3; ++k) w[std::size_t(k)] = s.position[k];
      for (int k = 0; k < 4; ++k) w[std::size_t(3 + k)] = s.rotation[k];
      continue;
    }
    axes_.position(s.position, &out.positions[3 * it->second]);
    if (it->second == 0) {
      for (float v : s.rotation)
        if (!std::isfinite(v)) return Parsed::failure("root segment's orientation not tracked");
      out.root_orientation = axes_.orientation(s.rotation);
    }
  }
  if (local_) compose(out);
  if (!has_body_height()) {
    float lo = INFINITY, hi = -INFINITY;
    for (std::size_t j = 0; j < n; ++j) {
      lo = std::min(lo, out.positions[3 * j + 1]);
      hi = std::max(hi, out.positions[3 * j + 1]);
    }
    double crown = 0;
    if (head_ != SIZE_MAX && info_.parents[head_] >= 0) {
      const std::size_t p = std::size_t(info_.parents[head_]);
      crown = std::abs(out.positions[3 * head_ + 1] - out.positions[3 * p + 1]);
    }
    const double h = double(hi - lo) + crown;
    if (!(h > 0)) return Parsed::failure("cannot estimate the body height from a flat first frame");
    info_.body_height = h;
  }
  return {};
}

}  // namespace kinespec::bridge
