#include "wire.hpp"

#include <chrono>
#include <cmath>
#include <unordered_set>

#include "mocap/profile.hpp"

namespace kinespec::stream {

const char* to_string(DropReason r) noexcept {
  switch (r) {
    case DropReason::not_protobuf:
      return "not_protobuf";
    case DropReason::oversize:
      return "oversize";
    case DropReason::empty_envelope:
      return "empty_envelope";
    case DropReason::bad_description:
      return "bad_description";
    case DropReason::bad_stream_id:
      return "bad_stream_id";
    case DropReason::no_description:
      return "no_description";
    case DropReason::joint_count:
      return "joint_count";
    case DropReason::orientation_size:
      return "orientation_size";
    case DropReason::non_finite:
      return "non_finite";
    case DropReason::absurd_value:
      return "absurd_value";
    case DropReason::duplicate:
      return "duplicate";
    case DropReason::late:
      return "late";
    case DropReason::foreign_source:
      return "foreign_source";
    case DropReason::sequence_jump:
      return "sequence_jump";
    case DropReason::unroutable:
      return "unroutable";
    case DropReason::unauthenticated:
      return "unauthenticated";
    case DropReason::replayed:
      return "replayed";
    case DropReason::wrong_partition:
      return "wrong_partition";
    case DropReason::stream_cap:
      return "stream_cap";
    case DropReason::count_:
      break;
  }
  return "?";
}

bool valid_stream_id(std::string_view id) noexcept {
  if (id.empty() || id.size() > 64) return false;
  for (char c : id) {
    const bool ok = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') ||
                    c == '_' || c == '.' || c == ':' || c == '-';
    if (!ok) return false;
  }
  return true;
}

std::optional<StreamInfo> from_wire(const wire::StreamDescription& d, std::string* why) {
  auto fail = [&](const std::string& w) -> std::optional<StreamInfo> {
    if (why) *why = w;
    return std::nullopt;
  };
  if (!valid_stream_id(d.stream_id()))
    return fail("stream id '" + d.stream_id().substr(0, 80) + "' is invalid");
  const int n = d.joint_names_size();
  if (n < 1 || std::size_t(n) > kMaxJoints)
    return fail("stream " + d.stream_id() + ": " + std::to_string(n) + " joints (need 1.." +
                std::to_string(kMaxJoints) + ")");
  if (d.parent_indices_size() != n)
    return fail("stream " + d.stream_id() + ": " + std::to_string(d.parent_indices_size()) +
                " parent indices for " + std::to_string(n) + " joints");
  std::unordered_set<std::string> names;
  StreamInfo s;
  s.stream_id = d.stream_id();
  s.session = d.session();
  for (int i = 0; i < n; ++i) {
    const std::string& name = d.joint_names(i);
    if (name.empty() || !names.insert(name).second)
      return fail("stream " + d.stream_id() + ": joint " + std::to_string(i) + " name '" + name +
                  "' is empty or repeated");
    const int p = d.parent_indices(i);
    if (p < -1 || p >= i)
      return fail("stream " + d.stream_id() + ": joint " + std::to_string(i) + " has parent " +
                  std::to_string(p) + " (must be -1.." + std::to_string(i - 1) + ")");
    s.joint_names.push_back(name);
    s.parents.push_back(p);
  }
  if (!(d.nominal_rate_hz() > 0 && d.nominal_rate_hz() <= 10000))
    return fail("stream " + d.stream_id() + ": nominal_rate_hz " +
                std::to_string(d.nominal_rate_hz()) + " outside (0, 10000]");
  if (!(std::isfinite(d.body_height()) && d.body_height() > 0))
    return fail("stream " + d.stream_id() + ": body_height " + std::to_string(d.body_height()) +
                " must be > 0");
  s.units = d.units();
  if (!wire::UpAxis_IsValid(d.up_axis()))  // (proto3 enums are open: any number arrives)
    return fail("stream " + d.stream_id() + ": up_axis " + std::to_string(int(d.up_axis())) +
                " is none of UP_Y, UP_Z, UP_X");
  s.up_axis = d.up_axis();
  s.rate_hz = d.nominal_rate_hz();
  s.source = d.source();
  s.body_height = d.body_height();
  s.skeleton_profile = d.skeleton_profile();
  if (d.profile_joints_size() != 0 && d.profile_joints_size() != int(mocap::kProfileRoles))
    return fail("stream " + d.stream_id() + ": " + std::to_string(d.profile_joints_size()) +
                " profile_joints (need 0 or " + std::to_string(mocap::kProfileRoles) + ")");
  for (int j : d.profile_joints()) {
    if (j < 0 || j >= n)
      return fail("stream " + d.stream_id() + ": profile joint " + std::to_string(j) +
                  " is not a joint (0.." + std::to_string(n - 1) + ")");
    s.profile_joints.push_back(j);
  }
  return s;
}

void to_wire(const StreamInfo& s, wire::StreamDescription* d) {
  d->Clear();
  d->set_stream_id(s.stream_id);
  d->set_session(s.session);
  for (const auto& n : s.joint_names) d->add_joint_names(n);
  for (int p : s.parents) d->add_parent_indices(p);
  d->set_units(s.units);
  d->set_up_axis(s.up_axis);
  d->set_nominal_rate_hz(s.rate_hz);
  d->set_source(s.source);
  d->set_body_height(s.body_height);
  d->set_skeleton_profile(s.skeleton_profile);
  for (int j : s.profile_joints) d->add_profile_joints(j);
}

void to_wire(const FrameData& f, wire::SkeletonFrame* out) {
  out->Clear();
  out->set_stream_id(f.stream_id);
  out->set_session(f.session);
  out->set_sequence(f.sequence);
  out->set_capture_time_ns(f.capture_time_ns);
  out->mutable_positions()->Add(f.positions.begin(), f.positions.end());
  if (f.root_orientation)
    out->mutable_root_orientation()->Add(f.root_orientation->begin(), f.root_orientation->end());
}

std::optional<DropReason> validate_frame(const wire::SkeletonFrame& f,
                                         std::size_t joints) noexcept {
  if (std::size_t(f.positions_size()) != 3 * joints) return DropReason::joint_count;
  for (float x : f.positions()) {
    if (!std::isfinite(x)) return DropReason::non_finite;
    if (std::abs(x) > 1e6f) return DropReason::absurd_value;
  }
  if (f.root_orientation_size() != 0) {
    if (f.root_orientation_size() != 4) return DropReason::orientation_size;
    double n2 = 0;
    for (float q : f.root_orientation()) {
      if (!std::isfinite(q)) return DropReason::non_finite;
      n2 += double(q) * q;
    }
    if (std::abs(std::sqrt(n2) - 1.0) > 1e-3) return DropReason::absurd_value;
  }
  return std::nullopt;
}

std::optional<DropReason> parse_envelope(std::string_view bytes, wire::Envelope& env) noexcept {
  if (bytes.size() > kMaxMessageBytes) return DropReason::oversize;
  if (!env.ParseFromArray(bytes.data(), static_cast<int>(bytes.size())))
    return DropReason::not_protobuf;
  if (env.body_case() == wire::Envelope::BODY_NOT_SET) return DropReason::empty_envelope;
  return std::nullopt;
}

namespace {

/// Reads protobuf wire format: varints, length-delimited fields, skips. False on malformed input.
struct WireReader {
  std::string_view b;
  std::size_t i = 0;
  bool done() const { return i >= b.size(); }
  bool varint(std::uint64_t& v) { return read_varint(b, i, v); }
  bool bytes(std::string_view& out) {
    std::uint64_t n;
    if (!varint(n) || n > b.size() - i) return false;
    out = b.substr(i, n);
    i += n;
    return true;
  }
  /// Skips the field whose tag was just read (unknown fields are skipped like protobuf does).
  bool skip(std::uint64_t tag, int depth = 0) {
    std::uint64_t v;
    std::string_view s;
    switch (tag & 7) {
      case 0:
        return varint(v);
      case 1:
        return (i += 8) <= b.size();
      case 2:
        return bytes(s);
      case 3: {  // a group: fields up to the matching end-group tag
        if (depth > 32) return false;
        while (i < b.size()) {
          std::uint64_t t;
          if (!varint(t)) return false;
          if ((t & 7) == 4) return (t >> 3) == (tag >> 3);
          if (!skip(t, depth + 1)) return false;
        }
        return false;
      }
      case 5:
        return (i += 4) <= b.size();
      default:
        return false;  // an end-group tag without its start, or wire types 6, 7
    }
  }
};

}  // namespace

EnvelopePeek peek_envelope(std::string_view bytes) noexcept {
  EnvelopePeek out;
  WireReader r{bytes};
  std::string_view id;
  std::uint64_t last_case = 0;
  while (!r.done()) {
    std::uint64_t tag;
    if (!r.varint(tag)) return {};
    const std::uint64_t field = tag >> 3;
    if ((field == 1 || field == 2) && (tag & 7) == 2) {  // description / frame
      std::string_view body;
      if (!r.bytes(body)) return {};
      if (field != last_case) id = {};  // another oneof case replaces the message
      last_case = field;
      WireReader s{body};
      while (!s.done()) {
        std::uint64_t t;
        if (!s.varint(t)) return {};
        if (t == ((1 << 3) | 2)) {
          if (!s.bytes(id)) return {};
        } else if (!s.skip(t)) {
          return {};
        }
      }
    } else if (!r.skip(tag)) {
      return {};
    }
  }
  out.stream_id = id;
  out.description = last_case == 1;
  out.frame = last_case == 2;
  out.well_formed = true;
  return out;
}

void encode_update(const UpdateContent& c, const wire::PipelineSettings& settings,
                   wire::FeatureUpdate& u, std::string& out) {
  u.Clear();
  u.set_stream_id(c.stream_id.data(), c.stream_id.size());
  u.set_session(c.session);
  u.set_sequence(c.sequence);
  u.set_capture_time_ns(c.capture_time_ns);
  u.set_receive_time_ns(c.receive_time_ns);
  u.set_window_fill(c.window_fill);
  u.set_window_frames(c.window_frames);
  u.set_q1(c.q1);
  u.set_qc(c.qc);
  u.set_label(c.label.data(), c.label.size());
  u.set_raw_label(c.raw_label.data(), c.raw_label.size());
  u.set_confidence(c.confidence);
  u.set_runner_up(c.runner_up.data(), c.runner_up.size());
  for (std::size_t i = 0; i < c.distances.size(); ++i) {
    auto* d = u.add_distances();
    d->set_name(c.distance_names[i]);
    d->set_distance(c.distances[i]);
  }
  *u.mutable_settings() = settings;
  u.set_frames_bridged(c.frames_bridged);
  u.set_model(c.model.data(), c.model.size());
  u.SerializeToString(&out);  // publish_time_ns unset: append_publish_time() adds it
}

void append_publish_time(std::string& update, std::uint64_t publish_ns) {
  update.push_back(char(6 << 3));  // field 6 (publish_time_ns), varint
  append_varint(update, publish_ns);
}

void encode_ended(std::string_view stream_id, std::uint32_t session, std::uint64_t last_sequence,
                  std::string_view reason, std::uint64_t publish_ns,
                  const wire::PipelineSettings& settings, wire::FeatureUpdate& u,
                  std::string& out) {
  u.Clear();
  u.set_stream_id(stream_id.data(), stream_id.size());
  u.set_session(session);
  u.set_sequence(last_sequence);
  u.set_ended(true);
  u.set_end_reason(reason.data(), reason.size());
  u.set_publish_time_ns(publish_ns);
  *u.mutable_settings() = settings;
  u.SerializeToString(&out);
}

void encode_status(const StatusContent& c, wire::NodeStatus& st, std::string& out) {
  st.Clear();
  st.set_time_ns(c.time_ns);
  st.set_frames_in(c.frames_in);
  st.set_updates_out(c.updates_out);
  for (std::size_t r = 0; r < kDropReasons; ++r) {
    auto* d = st.add_drops();
    d->set_reason(to_string(DropReason(r)));
    d->set_count(c.drops[r]);
  }
  st.set_active_streams(c.active_streams);
  st.set_streams_refused(c.streams_refused);
  st.set_streams_closed(c.streams_closed);
  st.set_max_round_us(c.max_round_us);
  if (c.has_latency) {
    st.set_latency_p50_us(c.latency_p50_us);
    st.set_latency_p90_us(c.latency_p90_us);
    st.set_latency_p99_us(c.latency_p99_us);
    st.set_latency_max_us(c.latency_max_us);
  }
  st.set_model(c.model.data(), c.model.size());
  st.set_previous_model(c.previous_model.data(), c.previous_model.size());
  st.set_node(c.node.data(), c.node.size());
  for (std::uint32_t p : c.partitions) st.add_partitions(p);
  st.set_fenced(c.fenced);
  if (c.colocated_cpu >= 0) st.set_colocated_cpu(std::uint32_t(c.colocated_cpu));
  if (c.recording) {
    const RecordingContent& r = *c.recording;
    auto* rs = st.mutable_recording();
    rs->set_path(r.path.data(), r.path.size());
    rs->set_failing(r.failing);
    rs->set_error(r.error.data(), r.error.size());
    rs->set_records(r.records);
    rs->set_bytes(r.bytes);
    rs->set_lost_records(r.lost_records);
    rs->set_lost_bytes(r.lost_bytes);
  }
  st.SerializeToString(&out);
}

bool read_varint(std::string_view b, std::size_t& pos, std::uint64_t& v) noexcept {
  v = 0;
  for (int shift = 0; shift < 64 && pos < b.size(); shift += 7) {
    const auto c = static_cast<unsigned char>(b[pos++]);
    v |= std::uint64_t(c & 0x7f) << shift;
    if (!(c & 0x80)) return true;
  }
  return false;
}

void append_varint(std::string& out, std::uint64_t v) {
  do {
    unsigned char b = v & 0x7f;
    v >>= 7;
    if (v) b |= 0x80;
    out.push_back(static_cast<char>(b));
  } while (v);
}

std::uint64_t now_ns() noexcept {
  return static_cast<std::uint64_t>(std::chrono::duration_cast<std::chrono::nanoseconds>(
                                        std::chrono::system_clock::now().time_since_epoch())
                                        .count());
}

}  // namespace kinespec::stream
