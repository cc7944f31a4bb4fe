#include "evaluation.hpp"

#include <algorithm>
#include <map>
#include <set>
#include <stdexcept>

namespace kinespec::learn {

using namespace kinespec::stream;  // (the wire, its value types, files)

std::vector<Fold> make_folds(const std::vector<LabelledWindows>& clips, HoldOut how) {
  if (how == HoldOut::nothing) {
    Fold f;
    for (std::size_t i = 0; i < clips.size(); ++i) f.test.push_back(i);
    return {f};
  }
  const bool by_take = how == HoldOut::take;
  std::map<std::string, std::set<std::string>> subjects_of;  // category -> subjects
  for (const auto& c : clips) subjects_of[c.category].insert(c.subject);
  std::map<std::string, Fold> by_key;
  for (std::size_t i = 0; i < clips.size(); ++i) {
    const auto& c = clips[i];
    if (!by_take && subjects_of[c.category].size() < 2) continue;
    by_key[by_take ? c.take : c.subject].test.push_back(i);
  }
  if (by_key.empty())
    throw std::runtime_error(
        "no category has clips of more than one subject, so leave-one-subject-out has nothing "
        "to hold out; use --cv take");
  std::vector<Fold> folds;
  for (auto& [key, f] : by_key) {
    for (std::size_t i = 0; i < clips.size(); ++i)
      if ((by_take ? clips[i].take : clips[i].subject) != key) f.train.push_back(i);
    folds.push_back(std::move(f));
  }
  return folds;
}

ClipResult score_clip(const Model& model, const LabelledWindows& clip) {
  const auto labels = label_clip(model, clip);
  ClipResult r;
  r.name = clip.name;
  r.category = clip.category;
  r.labelled_s = labels.labelled_s;
  r.rate_hz = clip.rate_hz;
  r.first_frame = labels.first_frame;
  r.trained_on = std::find(model.clips.begin(), model.clips.end(), clip.name) != model.clips.end();
  for (std::size_t k = 0; k < labels.raw.size(); ++k) {
    r.raw.push_back(model.class_name(labels.raw[k]));
    r.label.push_back(model.class_name(labels.smoothed[k]));
    if (k > 0 && labels.smoothed[k] != labels.smoothed[k - 1]) ++r.changes;
  }
  return r;
}

Scores score(const std::vector<ClipResult>& results) {
  Scores s;
  for (const auto& r : results)
    if (std::find(s.categories.begin(), s.categories.end(), r.category) == s.categories.end())
      s.categories.push_back(r.category);
  std::sort(s.categories.begin(), s.categories.end());
  s.columns = s.categories;
  std::map<std::string, std::size_t> col_of;
  for (std::size_t i = 0; i < s.columns.size(); ++i) col_of[s.columns[i]] = i;
  for (const auto& r : results)
    for (std::size_t k = 0; k < r.label.size(); ++k)
      for (const auto* n : {&r.raw[k], &r.label[k]})
        if (col_of.emplace(*n, s.columns.size()).second) s.columns.push_back(*n);
  const std::size_t nc = s.categories.size();
  s.confusion.assign(nc, std::vector<std::size_t>(s.columns.size(), 0));
  for (auto* v : {&s.windows, &s.right, &s.right_raw, &s.clips, &s.clips_right}) v->assign(nc, 0);
  for (const auto& r : results) {
    s.clips_trained_on += r.trained_on;
    const std::size_t t = col_of.at(r.category);
    for (std::size_t k = 0; k < r.label.size(); ++k) {
      ++s.confusion[t][col_of.at(r.label[k])];
      ++s.windows[t];
      s.right[t] += r.label[k] == r.category;
      s.right_raw[t] += r.raw[k] == r.category;
    }
    if (r.label.empty()) continue;
    std::map<std::string, std::size_t> votes;
    for (const auto& l : r.label) ++votes[l];
    const auto top = std::max_element(votes.begin(), votes.end(), [](const auto& a, const auto& b) {
      return a.second < b.second;
    });
    ++s.clips[t];
    s.clips_right[t] += top->first == r.category;
    s.changes += r.changes;
    s.labelled_s += r.labelled_s;
  }
  std::size_t present = 0, all_clips = 0, all_right = 0;
  for (std::size_t t = 0; t < nc; ++t) {
    all_clips += s.clips[t];
    all_right += s.clips_right[t];
    if (!s.windows[t]) continue;
    ++present;
    s.balanced += s.recall(t);
    s.balanced_raw += s.recall_raw(t);
  }
  if (present) {
    s.balanced /= double(present);
    s.balanced_raw /= double(present);
  }
  s.clip_majority = all_clips ? double(all_right) / double(all_clips) : 0;
  s.changes_per_minute = s.labelled_s > 0 ? double(s.changes) / (s.labelled_s / 60.0) : 0;
  return s;
}

}  // namespace kinespec::learn
