#include "skeleton_map.hpp"

#include <Eigen/Geometry>
#include <algorithm>
#include <cctype>
#include <cstdio>
#include <map>
#include <set>

namespace kinespec::mocap {

namespace {

// What a name says about a joint, once split into words.
enum class Part {
  none, pelvis, root, spine, neck, head, collar, shoulder_weak, upper_arm, forearm, hand,
  finger, upper_leg, lower_leg, foot, toe
};

struct NameInfo {
  char side = 0;     // 'L', 'R' or 0
  std::string key;   // the words but the side and a trailing number, lower case, joined
  int number = -1;   // a trailing number (Spine1: 1), -1 if none
  bool end = false;  // an End Site / nub
  Part part = Part::none;
};

std::string lower(std::string s) {
  for (char& c : s) c = char(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

bool is_sep(char c) { return c == '_' || c == ' ' || c == '.' || c == '-'; }

// Camel case, separators and digit runs: "LeftUpLeg" -> Left Up Leg, "LUArm" -> LU Arm,
// "Spine1" -> Spine 1, "upperarm.l" -> upperarm l.
std::vector<std::string> split_words(const std::string& s) {
  std::vector<std::string> w;
  std::string cur;
  auto flush = [&] {
    if (!cur.empty()) w.push_back(cur);
    cur.clear();
  };
  for (std::size_t i = 0; i < s.size(); ++i) {
    const char c = s[i];
    if (is_sep(c)) {
      flush();
      continue;
    }
    const bool digit = std::isdigit(static_cast<unsigned char>(c)) != 0;
    if (!cur.empty()) {
      const char p = cur.back();
      const bool pdigit = std::isdigit(static_cast<unsigned char>(p)) != 0;
      const bool up = std::isupper(static_cast<unsigned char>(c)) != 0;
      const bool pup = std::isupper(static_cast<unsigned char>(p)) != 0;
      const bool next_low =
          i + 1 < s.size() && std::islower(static_cast<unsigned char>(s[i + 1])) != 0;
      if (digit != pdigit || (up && !pup) || (up && pup && next_low)) flush();
    }
    cur += c;
  }
  flush();
  return w;
}

Part part_of(const std::string& key) {
  static const std::map<std::string, Part> table = {
      {"hips", Part::pelvis},         {"pelvis", Part::pelvis},       {"root", Part::root},
      {"spine", Part::spine},         {"chest", Part::spine},         {"upperchest", Part::spine},
      {"abdomen", Part::spine},       {"ab", Part::spine},            {"torso", Part::spine},
      {"back", Part::spine},          {"lowerback", Part::spine},     {"upperback", Part::spine},
      {"waist", Part::spine},         {"thorax", Part::spine},        {"neck", Part::neck},
      {"lowerneck", Part::neck},      {"upperneck", Part::neck},      {"head", Part::head},
      {"clavicle", Part::collar},     {"collar", Part::collar},       {"shoulder", Part::shoulder_weak},
      {"upperarm", Part::upper_arm},  {"arm", Part::upper_arm},       {"uparm", Part::upper_arm},
      {"uarm", Part::upper_arm},      {"humerus", Part::upper_arm},   {"shldr", Part::upper_arm},
      {"forearm", Part::forearm},     {"lowerarm", Part::forearm},    {"elbow", Part::forearm},
      {"farm", Part::forearm},        {"radius", Part::forearm},      {"loarm", Part::forearm},
      {"hand", Part::hand},           {"wrist", Part::hand},          {"handmiddle", Part::finger},
      {"middle", Part::finger},       {"mid", Part::finger},          {"middlefinger", Part::finger},
      {"fingers", Part::finger},      {"upleg", Part::upper_leg},     {"upperleg", Part::upper_leg},
      {"thigh", Part::upper_leg},     {"hip", Part::upper_leg},       {"femur", Part::upper_leg},
      {"leg", Part::lower_leg},       {"lowerleg", Part::lower_leg},  {"shin", Part::lower_leg},
      {"calf", Part::lower_leg},      {"knee", Part::lower_leg},      {"tibia", Part::lower_leg},
      {"loleg", Part::lower_leg},     {"foot", Part::foot},           {"ankle", Part::foot},
      {"toe", Part::toe},             {"toes", Part::toe},            {"toebase", Part::toe},
      {"ball", Part::toe},
  };
  const auto it = table.find(key);
  return it == table.end() ? Part::none : it->second;
}

NameInfo read_name(const std::string& name, std::size_t cut) {
  NameInfo n;
  std::vector<std::string> w = split_words(name.substr(cut));
  std::vector<std::string> lw;
  for (const auto& x : w) lw.push_back(lower(x));
  auto drop_back = [&] {
    w.pop_back();
    lw.pop_back();
  };
  auto drop_front = [&] {
    w.erase(w.begin());
    lw.erase(lw.begin());
  };
  if (!lw.empty() && (lw.back() == "end" || lw.back() == "nub" || lw.back() == "tip" ||
                      lw.back() == "site")) {
    n.end = true;
    drop_back();
  }
  auto side_word = [](const std::string& s) -> char {
    if (s == "left" || s == "l") return 'L';
    if (s == "right" || s == "r") return 'R';
    return 0;
  };
  if (!lw.empty() && side_word(lw.front()) && lw.size() > 1) {
    n.side = side_word(lw.front());
    drop_front();
  } else if (!lw.empty() && side_word(lw.back()) && lw.size() > 1) {
    n.side = side_word(lw.back());
    drop_back();
  } else if (!lw.empty() && lw.size() > 1 && w.front().size() == 2 &&
             (w.front()[0] == 'L' || w.front()[0] == 'R') &&
             std::isupper(static_cast<unsigned char>(w.front()[1]))) {
    // Motive's LUArm, LFArm: side and the first letter of the part in one upper-case word
    n.side = w.front()[0];
    lw.front() = lw.front().substr(1);
  } else if (lw.size() == 1 || (lw.size() == 2 && std::isdigit(static_cast<unsigned char>(lw[1][0])))) {
    // one lower-case word: lhip, rknee, leftarm
    const std::string& s = lw.front();
    for (const auto& [prefix, side] :
         {std::pair<std::string, char>{"left", 'L'}, {"right", 'R'}, {"l", 'L'}, {"r", 'R'}}) {
      if (s.size() > prefix.size() + 1 && s.compare(0, prefix.size(), prefix) == 0 &&
          part_of(s.substr(prefix.size())) != Part::none) {
        n.side = side;
        lw.front() = s.substr(prefix.size());
        break;
      }
    }
  }
  if (!lw.empty() && std::isdigit(static_cast<unsigned char>(lw.back()[0]))) {
    n.number = std::atoi(lw.back().c_str());
    lw.pop_back();
  }
  for (const auto& x : lw) n.key += x;
  n.part = part_of(n.key);
  // a sided "hip" is the thigh's start; an unsided one is the pelvis
  if (n.part == Part::upper_leg && n.key == "hip" && !n.side) n.part = Part::pelvis;
  return n;
}

// The longest prefix all names share, cut back to just after a separator (Motive's
// "Skeleton 002_"), so that no name is left empty.
std::size_t shared_prefix(const std::vector<std::string>& names) {
  if (names.size() < 2) return 0;
  std::size_t n = names[0].size();
  for (const auto& s : names) {
    std::size_t k = 0;
    while (k < n && k < s.size() && s[k] == names[0][k]) ++k;
    n = k;
  }
  while (n > 0 && !is_sep(names[0][n - 1])) --n;
  for (const auto& s : names)
    if (s.size() <= n) return 0;
  return n;
}

// A namespace is cut from every name: "mixamorig:LeftArm" -> "LeftArm", "Armature|Hips".
std::string base_name(const std::string& s) {
  const auto p = s.find_last_of(":|");
  return p == std::string::npos ? s : s.substr(p + 1);
}

struct Builder;

class Mapper {
 public:
  Mapper(const std::vector<std::string>& names, const std::vector<int>& parents,
         const std::vector<Eigen::Vector3d>* pose)
      : names_(names), parents_(parents), pose_(pose), n_(int(names.size())) {
    std::vector<std::string> bases;
    for (const auto& s : names) bases.push_back(base_name(s));
    const std::size_t cut = shared_prefix(bases);
    for (const auto& b : bases) info_.push_back(read_name(b, cut));
    children_.resize(std::size_t(n_));
    for (int i = 0; i < n_; ++i)
      if (parents_[std::size_t(i)] >= 0) children_[std::size_t(parents_[std::size_t(i)])].push_back(i);
    subtree_.assign(std::size_t(n_), 1);  // parents precede children: one pass from the leaves
    for (int i = n_ - 1; i >= 0; --i)
      if (parents_[std::size_t(i)] >= 0) subtree_[std::size_t(parents_[std::size_t(i)])] += subtree_[std::size_t(i)];
    if (pose_)
      for (const auto& p : *pose_) scale_ = std::max(scale_, p.norm());
  }

  SkeletonMapping by_names();
  SkeletonMapping by_topology();
  // A limb's main path: hip, knee, ankle, toes (or shoulder, elbow, wrist, fingers).
  struct Limb {
    int a = -1, b = -1, c = -1, d = -1;
  };
  // The body's trunk by its branches: the pelvis (three branches: two legs, a spine), the upper
  // spine (two arms and a neck), the neck's branch, the arms; pelvis < 0 when not found (`why`).
  struct Trunk {
    int pelvis = -1, upper = -1, neck_branch = -1;
    std::vector<int> pelvis_branches, arms;
    Eigen::Vector3d up = Eigen::Vector3d::Zero();
    std::string role, why;  // the role that could not be placed, and why
  };
  // Where the pose says left lies (up x forward), checked against the mapping's left hip.
  std::string check_sides(const SkeletonMapping& m) const;

 private:
  bool ancestor(int a, int j) const {  // a is j or one of its ancestors
    for (; j >= 0; j = parents_[std::size_t(j)])
      if (j == a) return true;
    return false;
  }
  bool coincides(int j) const {  // sits on its parent (a zero-length segment)
    const int p = parents_[std::size_t(j)];
    return pose_ && p >= 0 && ((*pose_)[std::size_t(j)] - (*pose_)[std::size_t(p)]).norm() <= 1e-9 * scale();
  }
  // the pose's size, for the tolerances of "coincides" and "degenerate"
  double scale() const { return std::max(scale_, 1e-300); }
  // j's End Site child that has a length (zero_length: that has none), -1 if none
  int end_child(int j, bool zero_length = false) const {
    for (int c : children_[std::size_t(j)])
      if (info_[std::size_t(c)].end && coincides(c) == zero_length) return c;
    return -1;
  }
  // The candidates of `parts` on `side` under `under` (-1: anywhere) nearest the root. -1 if
  // none; -2 if two on different branches (ambiguous).
  int find(std::initializer_list<Part> parts, char side, int under) const;
  std::size_t subtree(int j) const { return subtree_[std::size_t(j)]; }  // joints, itself included
  // j's branches of at least min_size joints, the biggest first
  std::vector<int> branches(int j, std::size_t min_size) const;
  Trunk trunk() const;
  // The joints of a limb's main path that do not sit on their predecessor; the two longest
  // adjacent segments are the upper and lower limb.
  Limb limb(int root) const;
  // Finds a limb's joints parent to child, each step below the one before (the first anywhere
  // on `side`), and sets their roles; returns them (< 0 from the step that failed on).
  struct Step {
    std::initializer_list<Part> parts;
    const char* role;  // without the side: "hip", "knee", ...
    const char* what;  // the names looked for, for the reason
  };
  std::vector<int> limb(Builder& b, char side, std::initializer_list<Step> steps) const;
  // The limb's tip (toes, fingers) below `base`: a joint so named, else (if `end_site`) the
  // base's End Site, else the base again. Two so named on different branches: unsure if
  // `strict`, else the base again.
  void tip(Builder& b, char side, Part part, int base, const char* role, const char* what,
           bool end_site, bool strict) const;
  std::string why(int j) const {
    const auto& in = info_[std::size_t(j)];
    std::string w = "name '" + names_[std::size_t(j)] + "' = ";
    if (in.side) w += std::string("side ") + in.side + " + ";
    return w + in.key;
  }
  // The path from the root of a branch down its largest children, End Sites included.
  std::vector<int> main_path(int j) const {
    std::vector<int> p{j};
    while (!children_[std::size_t(p.back())].empty()) {
      const auto& ch = children_[std::size_t(p.back())];
      p.push_back(*std::max_element(ch.begin(), ch.end(), [&](int a, int b) {
        return subtree(a) < subtree(b);
      }));
    }
    return p;
  }
  Eigen::Vector3d at(int j) const { return (*pose_)[std::size_t(j)]; }

  const std::vector<std::string>& names_;
  const std::vector<int>& parents_;
  const std::vector<Eigen::Vector3d>* pose_;
  int n_;
  std::vector<NameInfo> info_;
  std::vector<std::vector<int>> children_;
  std::vector<std::size_t> subtree_;
  double scale_ = 0;
};

int Mapper::find(std::initializer_list<Part> parts, char side, int under) const {
  for (Part part : parts) {
    std::vector<int> c;
    for (int j = 0; j < n_; ++j) {
      const auto& in = info_[std::size_t(j)];
      if (in.part != part || in.side != side || in.end) continue;
      if (under >= 0 && (j == under || !ancestor(under, j))) continue;
      c.push_back(j);
    }
    // the candidates with no candidate above them: one walk up per candidate, O(n x depth)
    // (a pairwise check was cubic for a hostile description of 512 chained "Arm_N" joints)
    std::vector<char> is_candidate(std::size_t(n_), 0);
    for (int j : c) is_candidate[std::size_t(j)] = 1;
    std::vector<int> top;
    for (int j : c) {
      bool above = false;
      for (int a = parents_[std::size_t(j)]; a >= 0 && !above; a = parents_[std::size_t(a)])
        above = is_candidate[std::size_t(a)] != 0;
      if (!above) top.push_back(j);
    }
    if (top.size() == 1) return top[0];
    if (top.size() > 1) return -2;
  }
  return -1;
}

struct Builder {
  SkeletonMapping m;
  const std::vector<std::string>& names;
  explicit Builder(const std::vector<std::string>& n) : names(n) {
    for (const auto& r : profile_roles()) m.roles.push_back({r, "", ""});
  }
  void set(const std::string& role, int j, const std::string& why_found,
           const std::string& why_not) {
    set(role, j, j >= 0 ? why_found : why_not);
  }
  void set(const std::string& role, int j, const std::string& why) {
    for (auto& r : m.roles)
      if (r.role == role) {
        if (j >= 0) {
          r.joint = names[std::size_t(j)];
          r.why = why;
        } else {
          m.unsure.push_back(role + ": " + why);
        }
      }
  }
  SkeletonMapping done(const std::string& method) {
    if (m.unsure.empty()) {
      m.method = method;
      std::array<std::string, kProfileRoles> joints;
      for (std::size_t i = 0; i < kProfileRoles; ++i) joints[i] = m.roles[i].joint;
      m.profile = profile_of("auto-" + method, joints);
    }
    return m;
  }
};

std::string side_name(char s) { return s == 'L' ? "left" : "right"; }

std::string missing_name(int r, const std::string& what) {
  return r == -2 ? "two joints on different branches are named " + what
                 : "no joint is named " + what;
}

std::vector<int> Mapper::limb(Builder& b, char side, std::initializer_list<Step> steps) const {
  const std::string sn = side_name(side);
  std::vector<int> found;
  for (const Step& st : steps) {
    const int j = found.empty() || found.back() >= 0
                      ? find(st.parts, side, found.empty() ? -1 : found.back())
                      : -1;
    b.set(sn + "_" + st.role, j, j >= 0 ? why(j) : missing_name(j, sn + " " + st.what));
    found.push_back(j);
  }
  return found;
}

void Mapper::tip(Builder& b, char side, Part part, int base, const char* role, const char* what,
                 bool end_site, bool strict) const {
  const std::string r = side_name(side) + "_" + role;
  if (base < 0) return b.set(r, -1, std::string("no ") + (part == Part::toe ? "ankle" : "wrist"));
  const int j = find({part}, side, base);
  if (j >= 0) return b.set(r, j, why(j));
  if (j == -2 && strict) return b.set(r, -1, missing_name(-2, side_name(side) + " " + what));
  if (const int e = end_site && j == -1 ? end_child(base) : -1; e >= 0)
    return b.set(r, e, "no " + lower(what) + " joint: the foot's End Site");
  if (part == Part::finger && j == -1) {
    if (const int e = end_child(base); e >= 0)
      return b.set(r, e, "no " + lower(what) + " joint: the wrist's End Site");
    if (const int e = end_child(base, /*zero_length=*/true); e >= 0) {
      char on[96];
      std::snprintf(on, sizeof on, "put %g forearm lengths on (place_fingers)", kFingersPerForearm);
      return b.set(r, e,
                   "no " + lower(what) +
                       " joint: the wrist's End Site, of no length in the file: " + on +
                       ", where the wrist's rotation turns it");
    }
  }
  b.set(r, base, "no " + lower(what) + " joint: the " + (part == Part::toe ? "ankle" : "wrist") +
                     " again");
}

SkeletonMapping Mapper::by_names() {
  Builder b(names_);
  int hip[2];
  for (int s = 0; s < 2; ++s) {
    const char side = s == 0 ? 'L' : 'R';
    const auto leg = limb(b, side,
                          {{{Part::upper_leg}, "hip", "UpLeg/Thigh"},
                           {{Part::lower_leg}, "knee", "Leg/Shin/Knee below the hip"},
                           {{Part::foot}, "ankle", "Foot/Ankle below the knee"}});
    tip(b, side, Part::toe, leg[2], "toes", "Toe", /*end_site=*/true, /*strict=*/true);
    const auto arm = limb(b, side,
                          {{{Part::upper_arm, Part::shoulder_weak}, "shoulder", "UpperArm/Arm/Shoulder"},
                           {{Part::forearm}, "elbow", "ForeArm/LowerArm/Elbow below the shoulder"},
                           {{Part::hand}, "wrist", "Hand/Wrist below the elbow"}});
    tip(b, side, Part::finger, arm[2], "fingers", "middle finger", /*end_site=*/false,
        /*strict=*/false);
    hip[s] = leg[0];
  }
  // The pelvis: the deepest Hips/Pelvis that holds both legs, else a Root that does, else the
  // legs' nearest common ancestor.
  int pelvis = -1;
  std::string pwhy;
  if (hip[0] >= 0 && hip[1] >= 0) {
    for (Part part : {Part::pelvis, Part::root}) {
      for (int j = 0; j < n_; ++j)
        if (info_[std::size_t(j)].part == part && ancestor(j, hip[0]) && ancestor(j, hip[1]) &&
            j != hip[0] && j != hip[1] && (pelvis < 0 || ancestor(pelvis, j)))
          pelvis = j;
      if (pelvis >= 0) break;
    }
    if (pelvis >= 0) {
      pwhy = why(pelvis) + ", holds both legs";
    } else {
      for (int j = parents_[std::size_t(hip[0])]; j >= 0 && pelvis < 0; j = parents_[std::size_t(j)])
        if (ancestor(j, hip[1])) pelvis = j;
      pwhy = "topology: the legs' nearest common ancestor";
    }
  }
  b.set("pelvis", pelvis, pwhy, "no two legs to find it from");
  const int neck = pelvis >= 0 ? find({Part::neck}, 0, pelvis) : -1;
  b.set("neck", neck, neck >= 0 ? why(neck) : missing_name(neck, "Neck above the pelvis"));
  const int head = neck >= 0 ? find({Part::head}, 0, neck) : -1;
  b.set("head", head, head >= 0 ? why(head) : missing_name(head, "Head above the neck"));
  int spine = -1;
  if (pelvis >= 0 && neck >= 0) {
    std::vector<int> path;  // neck up to (without) the pelvis
    for (int j = neck; j >= 0 && j != pelvis; j = parents_[std::size_t(j)]) path.push_back(j);
    for (auto it = path.rbegin(); it != path.rend() && spine < 0; ++it)
      if (!coincides(*it) && !ancestor(*it, hip[0]) && !ancestor(*it, hip[1])) spine = *it;
  }
  b.set("spine", spine,
        spine >= 0 ? "topology: the first joint from the pelvis towards the neck ('" +
                         names_[std::size_t(spine)] + "')"
                   : "no spine between the pelvis and the neck");
  return b.done("names");
}

std::vector<int> Mapper::branches(int j, std::size_t min_size) const {
  std::vector<int> out;
  for (int c : children_[std::size_t(j)])
    if (subtree(c) >= min_size) out.push_back(c);
  std::sort(out.begin(), out.end(), [&](int a, int c) { return subtree(a) > subtree(c); });
  return out;
}

Mapper::Trunk Mapper::trunk() const {
  Trunk t;
  int pelvis = -1;
  for (int j = 0; j < n_ && pelvis < 0; ++j)
    if (branches(j, 3).size() >= 3) pelvis = j;
  if (pelvis < 0) {
    t.role = "pelvis";
    t.why = "topology: no joint has three branches (two legs and a spine)";
    return t;
  }
  const auto pb = branches(pelvis, 3);
  int upper = -1;
  for (int j : main_path(pb[0]))
    if (branches(j, 3).size() >= 2 && branches(j, 1).size() >= 3) {
      upper = j;
      break;
    }
  if (upper < 0) {
    t.role = "pelvis";
    t.why = "topology: no upper spine with two arms and a neck above '" +
            names_[std::size_t(pelvis)] + "'";
    return t;
  }
  const Eigen::Vector3d up = (at(upper) - at(pelvis)).normalized();
  // The neck: of the upper spine's branches, the one that goes on along the spine.
  auto ub = branches(upper, 1);
  auto lead = [&](int c) {  // direction of a branch's first segment of length
    for (int j : main_path(c))
      if ((at(j) - at(upper)).norm() > 1e-9 * scale())
        return Eigen::Vector3d((at(j) - at(upper)).normalized());
    return Eigen::Vector3d::Zero().eval();
  };
  const int neck_branch = *std::max_element(
      ub.begin(), ub.end(), [&](int a, int c) { return lead(a).dot(up) < lead(c).dot(up); });
  for (int c : branches(upper, 3))
    if (c != neck_branch) t.arms.push_back(c);
  if (t.arms.size() != 2) {
    t.role = "left_shoulder";
    t.why = "topology: the upper spine has not exactly two arms";
    return t;
  }
  t.pelvis = pelvis;
  t.upper = upper;
  t.neck_branch = neck_branch;
  t.pelvis_branches = pb;
  t.up = up;
  return t;
}

Mapper::Limb Mapper::limb(int root) const {
  std::vector<int> kept;
  for (int j : main_path(root))
    if (kept.empty() ? !coincides(j) || j == root
                     : (at(j) - at(kept.back())).norm() > 1e-9 * scale())
      kept.push_back(j);
  // of the adjacent pairs within 15% of the longest, the last: a clavicle and upper arm can be
  // as long as the upper arm and forearm (CMU's skeletons), never longer by much
  std::vector<double> pair;
  for (std::size_t i = 0; i + 2 < kept.size(); ++i)
    pair.push_back((at(kept[i + 1]) - at(kept[i])).norm() +
                   (at(kept[i + 2]) - at(kept[i + 1])).norm());
  Limb l;
  const double best = pair.empty() ? 0 : *std::max_element(pair.begin(), pair.end());
  for (std::size_t i = 0; i < pair.size(); ++i)
    if (pair[i] >= 0.85 * best)
      l = {kept[i], kept[i + 1], kept[i + 2], i + 3 < kept.size() ? kept[i + 3] : kept[i + 2]};
  return l;
}

SkeletonMapping Mapper::by_topology() {
  Builder b(names_);
  if (!pose_) {
    b.set("pelvis", -1, "names fail and no pose is known to read the topology from");
    return b.m;
  }
  const Trunk tr = trunk();
  if (tr.pelvis < 0) {
    b.set(tr.role, -1, tr.why);
    return b.m;
  }
  const auto& pb = tr.pelvis_branches;
  const Limb leg0 = limb(pb[1]), leg1 = limb(pb[2]), arm0 = limb(tr.arms[0]),
             arm1 = limb(tr.arms[1]);
  if (leg0.a < 0 || leg1.a < 0 || arm0.a < 0 || arm1.a < 0) {
    b.set("left_knee", -1, "topology: a limb has fewer than three joints apart");
    return b.m;
  }
  const Eigen::Vector3d& up = tr.up;
  Eigen::Vector3d fwd = (at(leg0.d) - at(leg0.c)) + (at(leg1.d) - at(leg1.c));
  fwd -= fwd.dot(up) * up;
  if (fwd.norm() < 1e-6 * scale()) {
    b.set("left_hip", -1, "topology: no toes point forward, so left cannot be told from right");
    return b.m;
  }
  const Eigen::Vector3d left = up.cross(fwd.normalized());
  const double s_leg = (at(leg0.a) - at(leg1.a)).dot(left),
               s_arm = (at(arm0.a) - at(arm1.a)).dot(left);
  if (std::abs(s_leg) < 1e-6 * scale() || std::abs(s_arm) < 1e-6 * scale()) {
    b.set("left_hip", -1, "topology: the limbs do not lie left and right of the body");
    return b.m;
  }
  const std::string t = "topology: ";
  for (int s = 0; s < 2; ++s) {
    const Limb& l = (s == 0) == (s_leg > 0) ? leg0 : leg1;
    const Limb& a = (s == 0) == (s_arm > 0) ? arm0 : arm1;
    const std::string sn = side_name(s == 0 ? 'L' : 'R');
    const std::string side = " of the " + sn + " leg (side of up x forward)";
    b.set(sn + "_hip", l.a, t + "start of the two longest segments" + side);
    b.set(sn + "_knee", l.b, t + "between the two longest segments" + side);
    b.set(sn + "_ankle", l.c, t + "end of the two longest segments" + side);
    b.set(sn + "_toes", l.d, t + "the next joint after the ankle" + side);
    const std::string aside = " of the " + sn + " arm";
    b.set(sn + "_shoulder", a.a, t + "start of the two longest segments" + aside);
    b.set(sn + "_elbow", a.b, t + "between the two longest segments" + aside);
    b.set(sn + "_wrist", a.c, t + "end of the two longest segments" + aside);
    b.set(sn + "_fingers", a.d, t + "the next joint after the wrist" + aside);
  }
  b.set("pelvis", tr.pelvis, t + "the joint nearest the root with three branches");
  b.set("neck", tr.neck_branch, t + "the upper spine's branch that continues the spine");
  // the head: the last joint of the neck's branch, but for an End Site (a leaf after two or
  // more joints: Neck -> Head -> Head_end; a stream without End Sites ends Neck -> Head)
  auto np = main_path(tr.neck_branch);
  if (np.size() >= 3 || (np.size() == 2 && info_[std::size_t(np.back())].end)) np.pop_back();
  b.set("head", np.back(), t + "the last joint of the neck's branch (an End Site left out)");
  int spine = -1;
  for (int j : main_path(pb[0]))
    if (spine < 0 && (at(j) - at(tr.pelvis)).norm() > 1e-9 * scale()) spine = j;
  b.set("spine", spine, t + "the first joint of the spine apart from the pelvis");
  return b.done("topology");
}

std::string Mapper::check_sides(const SkeletonMapping& m) const {
  if (!pose_ || !m.ok()) return "";
  const auto& names = names_;
  auto idx = [&](const std::string& n) {
    return int(std::find(names.begin(), names.end(), n) - names.begin());
  };
  const int pel = idx(m.profile.pelvis), neck = idx(m.profile.major[14]);
  const Eigen::Vector3d up = (at(neck) - at(pel)).normalized();
  Eigen::Vector3d fwd = Eigen::Vector3d::Zero();
  for (int s = 0; s < 2; ++s) fwd += at(idx(m.profile.major[12 + s])) - at(idx(m.profile.major[10 + s]));
  fwd -= fwd.dot(up) * up;
  if (fwd.norm() < 1e-6 * scale()) return "";  // no toes ahead of the ankles: nothing to check
  const Eigen::Vector3d left = up.cross(fwd.normalized());
  const double s = (at(idx(m.profile.left_hip)) - at(idx(m.profile.right_hip))).dot(left);
  if (s < 0)
    return "left_hip: the names say '" + m.profile.left_hip + "' is left, but it lies on the right "
           "(up x forward, forward where the toes point)";
  return "";
}

}  // namespace

SkeletonMapping map_skeleton(const Skeleton& sk, const double* frame) {
  Pose pose;
  forward_kinematics(sk, frame, pose);
  return map_skeleton(joint_names(sk), parent_indices(sk), &pose.positions);
}

std::string SkeletonMapping::to_profile_file() const {
  std::string out;
  std::size_t w = 0;
  for (const auto& r : roles) w = std::max(w, r.role.size() + 1 + r.joint.size());
  for (const auto& r : roles) {
    std::string line = r.role + " " + (r.joint.empty() ? "?" : r.joint);
    line.resize(std::max(line.size(), w + 2), ' ');
    out += line + "# " + r.why + "\n";
  }
  return out;
}

SkeletonMapping map_skeleton(const std::vector<std::string>& names, const std::vector<int>& parents,
                             const std::vector<Eigen::Vector3d>* pose) {
  if (names.size() != parents.size() || (pose && pose->size() != names.size())) {
    SkeletonMapping m;
    m.unsure.push_back("skeleton: names, parents and pose differ in size");
    return m;
  }
  Mapper mapper(names, parents, pose);
  SkeletonMapping by_names = mapper.by_names();
  if (by_names.ok()) {
    if (const auto bad = mapper.check_sides(by_names); !bad.empty()) {
      by_names.unsure.push_back(bad);
      return by_names;
    }
    return by_names;
  }
  SkeletonMapping by_topology = mapper.by_topology();
  if (by_topology.ok()) return by_topology;
  // neither: report what the names missed (the topology's first reason after them)
  if (!by_topology.unsure.empty())
    by_names.unsure.push_back("(topology) " + by_topology.unsure.front());
  return by_names;
}

}  // namespace kinespec::mocap
