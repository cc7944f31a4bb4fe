#include <algorithm>
#include <filesystem>
#include <map>
#include <numbers>
#include <sstream>
#include <unordered_set>

#include "readers.hpp"
#include "text_scanner.hpp"

namespace kinespec::mocap {
namespace {

using detail::Scanner;

struct Dof {
  Channel channel;
};

struct Bone {
  std::string name;
  std::size_t line = 0;
  Eigen::Vector3d direction = Eigen::Vector3d::Zero();
  double length = 0;
  Eigen::Vector3d axis_deg = Eigen::Vector3d::Zero();
  std::string axis_order = "XYZ";
  std::vector<Channel> dofs;  // in the order the ASF (and so the AMC) lists them
  bool have_direction = false, have_length = false;
};

struct Asf {
  double length_unit = 1.0;
  bool radians = false;
  std::vector<Channel> root_order;  // AMC value order for the root
  std::string root_axis = "XYZ";
  Eigen::Vector3d root_position = Eigen::Vector3d::Zero();
  Eigen::Vector3d root_orientation = Eigen::Vector3d::Zero();
  std::vector<Bone> bones;
  std::map<std::string, std::vector<std::string>> children;  // hierarchy
};

std::vector<std::string_view> words_of(std::string_view line) {
  std::vector<std::string_view> w;
  std::size_t i = 0;
  while (i < line.size()) {
    while (i < line.size() && (line[i] == ' ' || line[i] == '\t' || line[i] == '\r')) ++i;
    const std::size_t b = i;
    while (i < line.size() && !(line[i] == ' ' || line[i] == '\t' || line[i] == '\r')) ++i;
    if (i > b) w.push_back(line.substr(b, i - b));
  }
  return w;
}

// A line-oriented view of a file with error reporting "file:line: ...".
struct Lines {
  std::string name;
  std::vector<std::string_view> lines;
  std::size_t at = 0;  // index of the line being looked at
  [[noreturn]] void fail(const std::string& what) const {
    throw ParseError(name + ":" + std::to_string(at + 1) + ": " + what);
  }
  double number(std::string_view t, const std::string& what) const {
    Scanner s(t, name);
    try {
      return s.number(t, what.c_str());
    } catch (const ParseError&) {
      fail("'" + std::string(t.substr(0, 40)) + "': expected " + what);
    }
  }
};

Lines split_lines(const std::string& text, const std::string& name) {
  Lines l;
  l.name = name;
  std::size_t b = 0;
  while (b <= text.size()) {
    std::size_t e = text.find('\n', b);
    if (e == std::string::npos) e = text.size();
    l.lines.push_back(std::string_view(text).substr(b, e - b));
    b = e + 1;
  }
  return l;
}

bool parse_axis_order(std::string_view t, std::string& out) {
  std::string s(t);
  std::transform(s.begin(), s.end(), s.begin(), ::toupper);
  std::string sorted = s;
  std::sort(sorted.begin(), sorted.end());
  if (sorted != "XYZ") return false;
  out = s;
  return true;
}

Channel dof_channel(const Lines& L, std::string_view t) {
  std::string s(t);
  std::transform(s.begin(), s.end(), s.begin(), ::tolower);
  if (s == "rx") return Channel::x_rotation;
  if (s == "ry") return Channel::y_rotation;
  if (s == "rz") return Channel::z_rotation;
  if (s == "tx") return Channel::x_position;
  if (s == "ty") return Channel::y_position;
  if (s == "tz") return Channel::z_position;
  if (s == "l") L.fail("dof 'l' (bone length change) is not supported");
  L.fail("'" + std::string(t) + "': expected a dof (rx ry rz tx ty tz)");
}

// R = R_C * R_B * R_A for the order "ABC" (rotate about A first), angles in degrees per axis.
Eigen::Matrix3d ordered_rotation(const std::string& order, const Eigen::Vector3d& deg) {
  Eigen::Matrix3d r = Eigen::Matrix3d::Identity();
  for (char c : order) {
    const int a = c - 'X';
    r = axis_rotation(a, deg[a]) * r;
  }
  return r;
}

/// What parse_asf keeps between lines.
struct AsfState {
  Asf asf;
  std::unordered_set<std::string> bone_names;  // (a pairwise check is quadratic in the bones)
  std::string section;
  bool have_root = false, have_hierarchy = false, in_bone = false, in_limits = false;
};

using Words = decltype(words_of(std::string_view()));

void units_line(Lines& L, const Words& w, Asf& asf) {
  if (w.size() < 2) L.fail("expected 'mass|length|angle VALUE'");
  if (w[0] == "length") {
    asf.length_unit = L.number(w[1], "a length unit");
  } else if (w[0] == "angle") {
    if (w[1] == "deg")
      asf.radians = false;
    else if (w[1] == "rad")
      asf.radians = true;
    else
      L.fail("'" + std::string(w[1]) + "': expected deg or rad");
  }
}

void root_line(Lines& L, const Words& w, Asf& asf) {
  if (w[0] == "order") {
    for (std::size_t i = 1; i < w.size(); ++i) asf.root_order.push_back(dof_channel(L, w[i]));
    if (asf.root_order.empty()) L.fail("root order lists no channel");
  } else if (w[0] == "axis") {
    if (w.size() != 2 || !parse_axis_order(w[1], asf.root_axis))
      L.fail("expected 'axis XYZ' (any order)");
  } else if (w[0] == "position" || w[0] == "orientation") {
    if (w.size() != 4) L.fail("expected '" + std::string(w[0]) + " X Y Z'");
    Eigen::Vector3d& v = w[0] == "position" ? asf.root_position : asf.root_orientation;
    for (int a = 0; a < 3; ++a) v[a] = L.number(w[std::size_t(a) + 1], "a number");
  } else {
    L.fail("'" + std::string(w[0]) + "': expected order, axis, position or orientation");
  }
}

/// A field of the bone being read (between begin and end).
void bone_field(Lines& L, const Words& w, Bone& b, AsfState& st) {
  if (w[0] == "name") {
    if (w.size() != 2) L.fail("expected 'name NAME'");
    b.name = std::string(w[1]);
    if (b.name == "root" || !st.bone_names.insert(b.name).second)
      L.fail("bone name '" + b.name + "' is used twice");
  } else if (w[0] == "direction") {
    if (w.size() != 4) L.fail("expected 'direction X Y Z'");
    for (int a = 0; a < 3; ++a) b.direction[a] = L.number(w[std::size_t(a) + 1], "a number");
    b.have_direction = true;
  } else if (w[0] == "length") {
    if (w.size() != 2) L.fail("expected 'length L'");
    b.length = L.number(w[1], "a bone length");
    b.have_length = true;
  } else if (w[0] == "axis") {
    if (w.size() != 5) L.fail("expected 'axis A B C ORDER'");
    for (int a = 0; a < 3; ++a) b.axis_deg[a] = L.number(w[std::size_t(a) + 1], "an axis angle");
    if (!parse_axis_order(w[4], b.axis_order))
      L.fail("'" + std::string(w[4]) + "': expected an axis order such as XYZ");
  } else if (w[0] == "dof") {
    for (std::size_t i = 1; i < w.size(); ++i) b.dofs.push_back(dof_channel(L, w[i]));
  } else if (w[0] == "limits" || (st.in_limits && w[0][0] == '(')) {
    st.in_limits = true;  // read, not enforced
  } else if (w[0] != "id" && w[0] != "bodymass" && w[0] != "cofmass") {
    L.fail("'" + std::string(w[0]) + "': unknown bone field");
  }
  if (w[0] != "limits" && w[0][0] != '(') st.in_limits = false;
}

void bonedata_line(Lines& L, const Words& w, AsfState& st) {
  if (w[0] == "begin") {
    if (st.in_bone) L.fail("'begin' inside a bone");
    st.in_bone = true;
    st.asf.bones.push_back(Bone{});
    st.asf.bones.back().line = L.at + 1;
    return;
  }
  if (!st.in_bone) L.fail("'" + std::string(w[0]) + "': expected 'begin'");
  Bone& b = st.asf.bones.back();
  if (w[0] == "end") {
    if (b.name.empty()) L.fail("bone without a name");
    if (!b.have_direction || !b.have_length)
      L.fail("bone '" + b.name + "' lacks direction or length");
    st.in_bone = false;
    st.in_limits = false;
    return;
  }
  bone_field(L, w, b, st);
}

/// A section's first line (`:name`): true if it is one, else the line is the section's.
bool section_line(Lines& L, const Words& w, AsfState& st) {
  if (w[0][0] != ':') return false;
  if (st.in_bone) L.fail("new section '" + std::string(w[0]) + "' inside a bone's begin/end");
  st.section = std::string(w[0]);
  st.in_limits = false;
  if (st.section == ":root") st.have_root = true;
  if (st.section == ":hierarchy") st.have_hierarchy = true;
  for (const char* known : {":units", ":root", ":bonedata", ":hierarchy", ":version", ":name",
                            ":documentation", ":skin"})
    if (st.section == known) return true;
  L.fail("unknown section '" + st.section + "'");
}

Asf parse_asf(const std::string& text, const std::string& name) {
  Lines L = split_lines(text, name);
  AsfState st;
  for (L.at = 0; L.at < L.lines.size(); ++L.at) {
    const auto w = words_of(L.lines[L.at]);
    if (w.empty() || w[0][0] == '#' || section_line(L, w, st)) continue;
    if (st.section == ":units") {
      units_line(L, w, st.asf);
    } else if (st.section == ":root") {
      root_line(L, w, st.asf);
    } else if (st.section == ":bonedata") {
      bonedata_line(L, w, st);
    } else if (st.section == ":hierarchy") {
      if (w[0] == "begin" || w[0] == "end") continue;
      std::vector<std::string>& kids = st.asf.children[std::string(w[0])];
      for (std::size_t i = 1; i < w.size(); ++i) kids.emplace_back(w[i]);
    }
  }
  if (st.in_bone) L.fail("file ends inside a bone's begin/end");
  if (!st.have_root) throw ParseError(name + ": no :root section");
  if (!st.have_hierarchy) throw ParseError(name + ": no :hierarchy section");
  Asf& asf = st.asf;
  if (asf.root_order.empty()) throw ParseError(name + ": :root has no 'order' line");
  if (asf.radians) {
    for (Bone& b : asf.bones) b.axis_deg *= 180.0 / std::numbers::pi;
    asf.root_orientation *= 180.0 / std::numbers::pi;
  }
  return asf;
}

// One joint's channel list in multiplication order, and where each AMC value goes.
struct ChannelLayout {
  std::vector<Channel> channels;
  std::vector<std::size_t> slot_of_value;  // AMC value i -> channel slot
};

ChannelLayout layout(const std::vector<Channel>& dofs, const std::string& order) {
  ChannelLayout out;
  for (Channel c : dofs)
    if (c == Channel::x_position || c == Channel::y_position || c == Channel::z_position)
      out.channels.push_back(c);
  // rotate about order[0] first: R = R_order[2] R_order[1] R_order[0]
  for (int k = 2; k >= 0; --k) {
    const Channel rc = order[std::size_t(k)] == 'X'   ? Channel::x_rotation
                       : order[std::size_t(k)] == 'Y' ? Channel::y_rotation
                                                      : Channel::z_rotation;
    if (std::find(dofs.begin(), dofs.end(), rc) != dofs.end()) out.channels.push_back(rc);
  }
  for (Channel c : dofs) {
    out.slot_of_value.push_back(
        std::size_t(std::find(out.channels.begin(), out.channels.end(), c) - out.channels.begin()));
  }
  return out;
}

/// The joints of an ASF, built depth-first from the root, with each joint's AMC channel layout.
/// Each bone appears once; a bone listed under two parents, or a cycle, is an error; bones never
/// reached from the root are an error.
struct AsfSkeleton {
  Skeleton skeleton;
  std::vector<ChannelLayout> layouts;  // per joint
};

/// A bone's joint (and, for a leaf, its End Site), after its parent's.
void add_bone(const Bone& b, int parent_joint, const Asf& asf, AsfSkeleton& out,
              std::vector<Eigen::Matrix3d>& c_of_joint, std::vector<Eigen::Vector3d>& vec_of_joint) {
  Skeleton& sk = out.skeleton;
  const auto p = std::size_t(parent_joint);
  const Eigen::Matrix3d c = ordered_rotation(b.axis_order, b.axis_deg);
  Joint j;
  j.name = b.name;
  j.parent = parent_joint;
  j.offset = c_of_joint[p].transpose() * vec_of_joint[p];
  j.pre = c_of_joint[p].transpose() * c;
  const ChannelLayout lay = layout(b.dofs, b.axis_order);
  j.channels = lay.channels;
  out.layouts.push_back(lay);
  sk.joints.push_back(j);
  const int ji = int(sk.joints.size() - 1);
  c_of_joint.push_back(c);
  vec_of_joint.push_back(b.direction.normalized() * b.length);
  const bool leaf = !asf.children.count(b.name) || asf.children.at(b.name).empty();
  if (!leaf) return;
  Joint e;
  e.name = b.name + "_end";
  e.parent = ji;
  e.offset = c.transpose() * vec_of_joint.back();
  e.end_site = true;
  sk.joints.push_back(e);
  out.layouts.push_back({});
  c_of_joint.push_back(c);
  vec_of_joint.push_back(Eigen::Vector3d::Zero());
}

AsfSkeleton asf_skeleton(const Asf& asf, const std::string& asf_path) {
  std::map<std::string, std::size_t> bone_index;
  for (std::size_t i = 0; i < asf.bones.size(); ++i) bone_index[asf.bones[i].name] = i;
  for (const auto& [parent, kids] : asf.children) {
    if (parent != "root" && !bone_index.count(parent))
      throw ParseError(asf_path + ": :hierarchy names unknown bone '" + parent + "'");
    for (const auto& k : kids)
      if (!bone_index.count(k))
        throw ParseError(asf_path + ": :hierarchy names unknown bone '" + k + "'");
  }
  AsfSkeleton out;
  std::vector<int> joint_of_bone(asf.bones.size(), -1);
  const Eigen::Matrix3d c_root = ordered_rotation(asf.root_axis, asf.root_orientation);
  Joint root;
  root.name = "root";
  root.offset = asf.root_position;
  root.pre = c_root;
  const ChannelLayout root_layout = layout(asf.root_order, asf.root_axis);
  root.channels = root_layout.channels;
  out.layouts.push_back(root_layout);
  out.skeleton.joints.push_back(root);
  std::vector<Eigen::Matrix3d> c_of_joint{c_root};
  std::vector<Eigen::Vector3d> vec_of_joint{Eigen::Vector3d::Zero()};  // bone vector, global rest
  std::vector<std::pair<std::string, int>> stack;  // (bone, its parent's joint)
  auto push_children = [&](const std::string& parent, int parent_joint) {
    auto it = asf.children.find(parent);
    if (it == asf.children.end()) return;
    for (auto k = it->second.rbegin(); k != it->second.rend(); ++k)
      stack.emplace_back(*k, parent_joint);
  };
  push_children("root", 0);
  while (!stack.empty()) {
    const auto [bone, parent_joint] = stack.back();
    stack.pop_back();
    const std::size_t bi = bone_index.at(bone);
    if (joint_of_bone[bi] >= 0)
      throw ParseError(asf_path + ": bone '" + bone +
                       "' appears twice in :hierarchy (cycle or two parents)");
    joint_of_bone[bi] = int(out.skeleton.joints.size());
    add_bone(asf.bones[bi], parent_joint, asf, out, c_of_joint, vec_of_joint);
    push_children(asf.bones[bi].name, joint_of_bone[bi]);
  }
  for (std::size_t i = 0; i < asf.bones.size(); ++i)
    if (joint_of_bone[i] < 0)
      throw ParseError(asf_path + ":" + std::to_string(asf.bones[i].line) + ": bone '" +
                       asf.bones[i].name + "' is not connected to the root in :hierarchy");
  return out;
}

/// The AMC's frames into `clip` (its skeleton's channels, values in degrees).
void read_amc(const std::string& amc_text, const std::string& amc_path,
              const std::string& asf_path, bool radians, const AsfSkeleton& a, Clip& clip) {
  const Skeleton& sk = a.skeleton;
  std::vector<std::size_t> first_channel(sk.joints.size());  // in a frame row
  std::size_t nch = 0;
  for (std::size_t i = 0; i < sk.joints.size(); ++i) {
    first_channel[i] = nch;
    nch += sk.joints[i].channels.size();
  }
  std::map<std::string, int> joint_by_name;
  for (std::size_t i = 0; i < sk.joints.size(); ++i)
    if (!sk.joints[i].end_site) joint_by_name[sk.joints[i].name] = int(i);
  Lines L = split_lines(amc_text, amc_path);
  long expected_frame = -1;
  std::vector<double> row;
  auto finish_frame = [&]() {
    if (expected_frame < 0) return;
    clip.values.insert(clip.values.end(), row.begin(), row.end());
    ++clip.frames;
  };
  for (L.at = 0; L.at < L.lines.size(); ++L.at) {
    const auto w = words_of(L.lines[L.at]);
    if (w.empty() || w[0][0] == '#') continue;
    if (w[0][0] == ':') {
      if (w[0] == ":RADIANS") radians = true;
      if (w[0] == ":DEGREES") radians = false;
      continue;
    }
    if (w.size() == 1 && std::all_of(w[0].begin(), w[0].end(), ::isdigit)) {
      // a frame number is counted in a long: more than 18 digits cannot be one (std::stol
      // threw a bare "stol"; LONG_MAX overflowed the + 1 below)
      if (w[0].size() > 18) L.fail("frame number '" + std::string(w[0]) + "' is out of range");
      const long n = std::stol(std::string(w[0]));
      if (expected_frame >= 0 && n != expected_frame + 1)
        L.fail("frame number " + std::to_string(n) + " after frame " +
               std::to_string(expected_frame));
      finish_frame();
      expected_frame = n;
      row.assign(nch, 0.0);
      continue;
    }
    if (expected_frame < 0)
      L.fail("'" + std::string(w[0]) + "': expected a frame number before bone values");
    const auto it = joint_by_name.find(std::string(w[0]));
    if (it == joint_by_name.end())
      L.fail("unknown bone '" + std::string(w[0]) + "' (not in " + asf_path + ")");
    const auto ji = std::size_t(it->second);
    const ChannelLayout& lay = a.layouts[ji];
    if (w.size() - 1 != lay.slot_of_value.size())
      L.fail("bone '" + std::string(w[0]) + "' has " + std::to_string(w.size() - 1) +
             " values, expected " + std::to_string(lay.slot_of_value.size()) +
             " (its dof in the ASF)");
    for (std::size_t i = 0; i + 1 < w.size(); ++i) {
      double v = L.number(w[i + 1], "a number");
      const Channel c = sk.joints[ji].channels[lay.slot_of_value[i]];
      const bool rotation =
          c == Channel::x_rotation || c == Channel::y_rotation || c == Channel::z_rotation;
      if (rotation && radians) v *= 180.0 / std::numbers::pi;
      row[first_channel[ji] + lay.slot_of_value[i]] = v;
    }
  }
  finish_frame();
  if (clip.frames == 0) throw ParseError(amc_path + ": no frames");
}

}  // namespace

Clip read_asf_amc(const std::string& asf_path, const std::string& amc_path, double rate_hz) {
  if (!(rate_hz > 0) || !std::isfinite(rate_hz))
    throw ParseError(amc_path + ": frame rate " + std::to_string(rate_hz) + " must be > 0");
  return parse_asf_amc(detail::read_file(asf_path), asf_path, detail::read_file(amc_path),
                       amc_path, rate_hz);
}

Clip parse_asf_amc(const std::string& asf_text, const std::string& asf_path,
                   const std::string& amc_text, const std::string& amc_path, double rate_hz) {
  if (!(rate_hz > 0) || !std::isfinite(rate_hz))
    throw ParseError(amc_path + ": frame rate " + std::to_string(rate_hz) + " must be > 0");
  const Asf asf = parse_asf(asf_text, asf_path);
  Clip clip;
  clip.format = "asf/amc";
  clip.source = amc_path;
  clip.frame_time_s = 1.0 / rate_hz;
  clip.units = "ASF length units (length " + std::to_string(asf.length_unit) + ")";
  AsfSkeleton a = asf_skeleton(asf, asf_path);
  read_amc(amc_text, amc_path, asf_path, asf.radians, a, clip);
  clip.skeleton = std::move(a.skeleton);
  return clip;
}

Clip read_clip(const std::string& path, std::optional<double> rate_hz) {
  namespace fs = std::filesystem;
  const fs::path p(path);
  std::string ext = p.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), ::tolower);
  if (rate_hz && !(*rate_hz > 0 && std::isfinite(*rate_hz)))
    throw ParseError(path + ": rate " + std::to_string(*rate_hz) + " Hz must be > 0");
  if (ext == ".bvh") {
    Clip c = read_bvh(path);
    if (rate_hz) c.frame_time_s = 1.0 / *rate_hz;
    return c;
  }
  if (ext == ".amc") {
    const std::string stem = p.stem().string();
    fs::path asf = p.parent_path() / (stem.substr(0, stem.find('_')) + ".asf");
    if (!fs::exists(asf)) {
      std::vector<fs::path> found;
      for (const auto& e : fs::directory_iterator(p.parent_path().empty() ? "." : p.parent_path()))
        if (e.path().extension() == ".asf") found.push_back(e.path());
      if (found.size() != 1)
        throw ParseError(path + ": no skeleton file " + asf.string() +
                         " beside it (and not exactly one .asf in its folder)");
      asf = found.front();
    }
    return read_asf_amc(asf.string(), path, rate_hz.value_or(120.0));
  }
  throw ParseError(path + ": unknown clip format '" + ext + "' (expected .bvh or .amc)");
}

}  // namespace kinespec::mocap
