// kinespec generate: a small synthetic motion generator. It writes BVH clips of a 20-joint
// skeleton (cgspeed MotionBuilder joint names, metres, Y up) moving in one of a few styles,
// built from sinusoids and pulses on joint angles plus a little measurement jitter. The clips
// are synthetic: they stand in for real captures in the shipped demo session (replay_data/),
// nothing more.
#include <cmath>
#include <cstdio>
#include <functional>
#include <iostream>
#include <numbers>
#include <random>
#include <string>
#include <vector>

#include "commands.hpp"

namespace kinespec::tools {

const std::string kGenerateUsage =
    R"(usage: kinespec generate --style STYLE -o FILE.bvh [--duration S] [--rate-hz R] [--seed N]

Writes a synthetic BVH clip (20 joints named like the cgspeed MotionBuilder skeleton, metres,
Y up). Styles:
  walk    gait at 0.9 Hz: legs, counter-swinging arms, turning slowly
  sway    slow dance at 0.4 Hz: swaying hips, arms rising and falling, torso bends
  punch   boxing: alternating sharp arm extensions at 1.4 Hz, bouncing stance
  run     running at 2.6 Hz with large leg and arm amplitudes
  still   standing, breathing (almost no motion)
Measurement jitter (0.3 degrees, white) is added to every angle.

  --duration S   seconds (default 20)
  --rate-hz R    frames per second (default 60)
  --seed N       random seed for phases and jitter (default 1)
)";

namespace {
struct J {
  const char* name;
  int parent;
  double ox, oy, oz;
};

// Hips first; order = BVH order (depth first).
const std::vector<J> kJoints = {
    {"Hips", -1, 0, 0.95, 0},
    {"LeftUpLeg", 0, 0.09, -0.05, 0},
    {"LeftLeg", 1, 0, -0.42, 0},
    {"LeftFoot", 2, 0, -0.42, 0},
    {"LeftToeBase", 3, 0, -0.05, 0.13},
    {"RightUpLeg", 0, -0.09, -0.05, 0},
    {"RightLeg", 5, 0, -0.42, 0},
    {"RightFoot", 6, 0, -0.42, 0},
    {"RightToeBase", 7, 0, -0.05, 0.13},
    {"Spine", 0, 0, 0.12, 0},
    {"Neck", 9, 0, 0.40, 0},
    {"Head", 10, 0, 0.10, 0},
    {"LeftArm", 9, 0.18, 0.36, 0},
    {"LeftForeArm", 12, 0.28, 0, 0},
    {"LeftHand", 13, 0.26, 0, 0},
    {"LFingers", 14, 0.08, 0, 0},
    {"RightArm", 9, -0.18, 0.36, 0},
    {"RightForeArm", 16, -0.28, 0, 0},
    {"RightHand", 17, -0.26, 0, 0},
    {"RFingers", 18, -0.08, 0, 0},
};
// End Sites (offset) after these joints.
bool has_end(int i) { return i == 4 || i == 8 || i == 11 || i == 15 || i == 19; }

double pulse(double phase) {  // sharp periodic pulse in [0, 1]
  const double s = std::max(0.0, std::sin(phase));
  return std::pow(s, 6);
}

/// The skeleton's hierarchy, with every joint's offset and channels.
void write_hierarchy(std::FILE* f) {
  std::fprintf(f, "HIERARCHY\n");
  std::function<void(int, int)> write = [&](int i, int depth) {
    const std::string ind(std::size_t(depth), '\t');
    const J& j = kJoints[std::size_t(i)];
    std::fprintf(f, "%s%s %s\n%s{\n", ind.c_str(), i == 0 ? "ROOT" : "JOINT", j.name, ind.c_str());
    std::fprintf(f, "%s\tOFFSET %.4f %.4f %.4f\n", ind.c_str(), i == 0 ? 0.0 : j.ox,
                 i == 0 ? 0.0 : j.oy, i == 0 ? 0.0 : j.oz);
    std::fprintf(f, "%s\tCHANNELS %s\n", ind.c_str(),
                 i == 0 ? "6 Xposition Yposition Zposition Zrotation Xrotation Yrotation"
                        : "3 Zrotation Xrotation Yrotation");
    for (std::size_t k = 0; k < kJoints.size(); ++k)
      if (kJoints[k].parent == i) write(int(k), depth + 1);
    if (has_end(i)) {
      const double ex = (i == 15   ? 0.08
                         : i == 19 ? -0.08
                                   : 0),
                   ey = (i == 11 ? 0.20 : 0), ez = (i == 4 || i == 8 ? 0.05 : 0);
      std::fprintf(f, "%s\tEnd Site\n%s\t{\n%s\t\tOFFSET %.4f %.4f %.4f\n%s\t}\n", ind.c_str(),
                   ind.c_str(), ind.c_str(), ex, ey, ez, ind.c_str());
    }
    std::fprintf(f, "%s}\n", ind.c_str());
  };
  write(0, 0);
}

/// One frame's channels: the root's position and yaw, and per joint its Z, X, Y rotation
/// (degrees).
struct FramePose {
  std::vector<double> a = std::vector<double>(kJoints.size() * 3, 0.0);
  double px = 0, py = 0.95, pz = 0, yaw = 0;
  void rot(int j, double z, double x, double y) {
    a[std::size_t(3 * j)] += z;
    a[std::size_t(3 * j + 1)] += x;
    a[std::size_t(3 * j + 2)] += y;
  }
};

constexpr double kTau = 2 * std::numbers::pi;

void walk_or_run(FramePose& p, double t, bool run, double ph0) {
  const double fr = run ? 2.6 : 0.9, w = kTau * fr * t + ph0;
  const double leg = run ? 40 : 25, arm = run ? 45 : 20;
  p.rot(1, 0, -leg * std::sin(w), 0);
  p.rot(5, 0, leg * std::sin(w), 0);
  p.rot(2, 0, (run ? 70 : 35) * std::max(0.0, std::sin(w + 1.2)), 0);
  p.rot(6, 0, (run ? 70 : 35) * std::max(0.0, std::sin(w + 1.2 + std::numbers::pi)), 0);
  // Arms swing against the legs and elbows bend forward. The arms hang by Z (applied last:
  // R = Rz Rx Ry), so a swing about the body's lateral axis is a Y rotation (an X rotation
  // would only twist the arm about itself).
  p.rot(12, 0, 0, arm * std::sin(w));
  p.rot(16, 0, 0, arm * std::sin(w));
  p.rot(13, 0, 0, -(run ? 80 : 20) - 10 * std::sin(w));
  p.rot(17, 0, 0, (run ? 80 : 20) - 10 * std::sin(w));
  p.py += (run ? 0.05 : 0.02) * std::sin(2 * w);
  p.yaw = 10 * t;  // turning slowly on a circle
  p.pz = (run ? 3.0 : 1.2) * t;
}

void sway(FramePose& p, double t, double ph0, double ph1) {
  const double w = kTau * 0.4 * t + ph0;
  p.px = 0.08 * std::sin(w);
  p.rot(0, 8 * std::sin(w), 0, 20 * std::sin(0.5 * w));
  p.rot(9, -6 * std::sin(w), 10 * std::sin(0.5 * w + ph1), 0);
  p.rot(12, 60 * (0.5 + 0.5 * std::sin(w)), 0, 20 * std::sin(0.7 * w));
  p.rot(16, -60 * (0.5 + 0.5 * std::sin(w + 1.0)), 0, -20 * std::sin(0.7 * w));
  p.rot(13, 0, -30 * (0.5 + 0.5 * std::sin(1.3 * w)), 0);
  p.rot(17, 0, -30 * (0.5 + 0.5 * std::sin(1.3 * w + 2)), 0);
  p.rot(11, 10 * std::sin(0.8 * w), 8 * std::sin(w), 0);
}

void punch(FramePose& p, double t, double ph0) {
  const double w = kTau * 1.4 * t + ph0;
  const double pl = pulse(w), pr = pulse(w + std::numbers::pi);
  // A boxer's guard: upper arms turned forward (Y, the T pose's arms lie along x) and lowered
  // 45 degrees (X), forearms bent up to the chin (Z); a punch straightens the arm forward.
  // R = Rz Rx Ry (channel order), so Y turns the arm first.
  p.rot(12, 75, 45 * (1 - pl), -80);
  p.rot(13, 110 * (1 - pl), 0, 0);
  p.rot(16, -75, 45 * (1 - pr), 80);
  p.rot(17, -110 * (1 - pr), 0, 0);
  p.rot(9, 0, 5, 15 * (pl - pr));
  p.py += 0.03 * std::sin(2 * kTau * 1.4 * t);
  p.rot(2, 0, 15 + 5 * std::sin(2 * kTau * 1.4 * t), 0);
  p.rot(6, 0, 15 + 5 * std::sin(2 * kTau * 1.4 * t), 0);
}

}  // namespace

int cmd_generate(cli::Args& args) {
  args.alias("-o", "output");
  const std::string style = args.required("style");
  const std::string out = args.required("output");
  const double duration = args.number_or("duration", 20);
  const double rate = args.number_or("rate-hz", 60);
  const auto seed = args.integer_or("seed", 1);
  args.finish();
  if (!(duration > 0) || !(rate > 0)) throw cli::UsageError("--duration and --rate-hz must be > 0");
  if (style != "walk" && style != "sway" && style != "punch" && style != "run" && style != "still")
    throw cli::UsageError("--style: unknown '" + style + "'");

  std::FILE* f = std::fopen(out.c_str(), "w");
  if (!f) throw std::runtime_error(out + ": cannot create");
  write_hierarchy(f);
  const auto frames = static_cast<std::size_t>(std::llround(duration * rate));
  std::fprintf(f, "MOTION\nFrames: %zu\nFrame Time: %.9f\n", frames, 1.0 / rate);
  std::mt19937_64 rng(static_cast<std::uint64_t>(seed));
  std::normal_distribution<double> jitter(0.0, 0.3);
  std::uniform_real_distribution<double> uni(0, 2 * std::numbers::pi);
  const double ph0 = uni(rng), ph1 = uni(rng);
  for (std::size_t n = 0; n < frames; ++n) {
    const double t = double(n) / rate;
    FramePose p;
    p.rot(12, -75, 0, 0);  // arms down from the T pose
    p.rot(16, 75, 0, 0);
    if (style == "walk" || style == "run")
      walk_or_run(p, t, style == "run", ph0);
    else if (style == "sway")
      sway(p, t, ph0, ph1);
    else if (style == "punch")
      punch(p, t, ph0);
    else  // still: breathing
      p.rot(9, 0, 1.0 * std::sin(kTau * 0.25 * t + ph0), 0);
    for (double& v : p.a) v += jitter(rng);
    std::fprintf(f, "%.5f %.5f %.5f %.4f %.4f %.4f", p.px, p.py, p.pz, p.a[0], p.a[1],
                 p.a[2] + p.yaw);
    for (std::size_t j = 1; j < kJoints.size(); ++j)
      std::fprintf(f, " %.4f %.4f %.4f", p.a[3 * j], p.a[3 * j + 1], p.a[3 * j + 2]);
    std::fprintf(f, "\n");
  }
  if (std::fclose(f) != 0) throw std::runtime_error(out + ": write failed");
  return 0;
}

}  // namespace kinespec::tools
