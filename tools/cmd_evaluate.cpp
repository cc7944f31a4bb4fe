#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <map>
#include <nlohmann/json.hpp>
#include <set>

#include "commands.hpp"
#include "labelled_set.hpp"
#include "live_options.hpp"

namespace kinespec::tools {

const std::string kEvaluateUsage =
    std::string(
        R"(usage: kinespec evaluate DIR (--model MODEL | --cv take|subject [training options])
                        [--no-alt] [--json] [--windows FILE.csv]

Streams every clip of DIR (and its alternates DIR/alt/<source>/<category>/, unless --no-alt)
through exactly the node's pipeline and labelling (no sockets) and scores the labels the node
would publish against each clip's category:
  recall        per category, the fraction of its labelled windows (at least --min-fill full)
                whose published (smoothed) label is the category; 'raw' the same for the
                per-window label before smoothing
  balanced      the mean of the per-category recalls (balanced accuracy)
  clip majority the fraction of clips whose most frequent published label is their category
  changes/min   changes of the published label per minute of labelled windows
and prints the confusion matrix (rows: true category, columns: published label).

  --model MODEL     score this model (its settings are used). Clips it was trained on are
                    counted and named: their figures are not generalisation
  --cv take         leave-one-take-out cross-validation of `kinespec train`: for each take
                    (clip name without extension, e.g. 35_01) a model is trained on every other
                    take and scores every copy of the held-out take (primary and alternates)
  --cv subject      leave-one-subject-out (subject = the take's prefix before '_'), for the
                    categories that have more than one subject
  --json            one JSON object: the figures, the confusion matrix and every window's true
                    and published label
  --windows FILE    also write every labelled window's embedding as CSV (for own analysis)

training options (with --cv; the defaults of `kinespec train`):
)") +
    kPipelineHelp + kTrainHelp;

namespace {
using nlohmann::json;

struct Fold {
  std::vector<std::size_t> test;  // clip indices
  std::vector<std::size_t> train;
};

}  // namespace

int cmd_evaluate(cli::Args& args) {
  const auto model_path = args.value("model");
  const auto cv = args.value("cv");
  const bool no_alt = args.flag("no-alt");
  const bool as_json = args.flag("json");
  const auto windows_csv = args.value("windows");
  if (model_path.has_value() == cv.has_value())
    throw cli::UsageError("give either --model MODEL or --cv take|subject");
  if (cv && *cv != "take" && *cv != "subject")
    throw cli::UsageError("--cv is '" + *cv + "'; expected take or subject");
  std::optional<stream::Model> fixed;
  stream::TrainOptions opts;
  if (model_path) {
    fixed = stream::Model::load(*model_path);
    opts.settings = fixed->settings;
  } else {
    opts = parse_train_options(args);
  }
  const auto dirs = args.positionals();
  if (dirs.size() != 1) throw cli::UsageError("expected one DIR");

  // only the parts the model reads, but all of them for --windows (the CSV has every dimension)
  const dsp::PartMask parts = windows_csv ? dsp::PartMask{}
                              : fixed     ? fixed->needed_parts()
                                          : dsp::PartMask::of(opts.parts);
  const auto clips = stream_clip_set(dirs[0], !no_alt, opts.settings, "evaluate", parts);
  if (clips.empty()) throw std::runtime_error(dirs[0] + ": no clip could be read");

  // Folds: which clips each model scores and which it is trained on.
  std::vector<Fold> folds;
  if (fixed) {
    Fold f;
    for (std::size_t i = 0; i < clips.size(); ++i) f.test.push_back(i);
    folds.push_back(f);
  } else {
    const bool by_take = *cv == "take";
    std::map<std::string, std::set<std::string>> subjects_of;  // category -> subjects
    for (const auto& c : clips) subjects_of[c.category].insert(c.subject);
    std::map<std::string, Fold> by_key;
    for (std::size_t i = 0; i < clips.size(); ++i) {
      const auto& c = clips[i];
      if (!by_take && subjects_of[c.category].size() < 2) continue;
      by_key[by_take ? c.take : c.subject].test.push_back(i);
    }
    if (by_key.empty())
      throw std::runtime_error(dirs[0] +
                               ": no category has clips of more than one subject, so "
                               "leave-one-subject-out has nothing to hold out; use --cv take");
    for (auto& [key, f] : by_key) {
      for (std::size_t i = 0; i < clips.size(); ++i) {
        const bool held = by_take ? clips[i].take == key : clips[i].subject == key;
        if (!held) f.train.push_back(i);
      }
      folds.push_back(std::move(f));
    }
  }

  std::vector<std::string> cats;  // categories of the evaluated clips
  for (const auto& c : clips)
    if (std::find(cats.begin(), cats.end(), c.category) == cats.end()) cats.push_back(c.category);
  std::sort(cats.begin(), cats.end());
  std::vector<std::string> columns = cats;  // published labels: categories, still, unknown
  std::map<std::string, std::size_t> col_of;
  for (std::size_t i = 0; i < columns.size(); ++i) col_of[columns[i]] = i;

  struct ClipResult {
    std::string name, category;
    std::vector<std::string> raw, label;
    std::size_t changes = 0;
    double labelled_s = 0;
    bool trained_on = false;
    double rate_hz = 0;
    std::uint64_t first_frame = 0;
  };
  std::vector<ClipResult> results;
  std::size_t trained_on = 0;
  std::ofstream wcsv;
  if (windows_csv) {
    wcsv.open(*windows_csv);
    if (!wcsv) throw std::runtime_error(*windows_csv + ": cannot write");
    wcsv << "clip,category,take,subject,frame,fill,mean_speed";
    for (std::size_t d = 0; d < dsp::kEmbeddingDims; ++d) wcsv << ",e" << d;
    wcsv << "\n";
    wcsv.precision(17);
    for (const auto& c : clips)
      for (const auto& w : c.windows) {
        if (!stream::full_enough(w.fill, opts.settings.min_fill)) continue;
        wcsv << c.name << "," << c.category << "," << c.take << "," << c.subject << "," << w.frame
             << "," << w.fill << "," << w.mean_speed;
        for (double x : w.embedding) wcsv << "," << x;
        wcsv << "\n";
      }
  }
  for (std::size_t fi = 0; fi < folds.size(); ++fi) {
    const Fold& f = folds[fi];
    stream::Model trained;
    const stream::Model* model = fixed ? &*fixed : nullptr;
    if (!fixed) {
      std::vector<const stream::LabelledWindows*> train_set;
      for (std::size_t i : f.train) train_set.push_back(&clips[i]);
      try {
        trained = stream::train_model(train_set, opts);
      } catch (const std::exception& e) {
        throw std::runtime_error("fold holding out " + clips[f.test[0]].take + ": " + e.what());
      }
      model = &trained;
      if (!as_json && isatty(2))
        std::fprintf(stderr, "\rkinespec evaluate: fold %zu of %zu", fi + 1, folds.size());
    }
    for (std::size_t i : f.test) {
      const auto& c = clips[i];
      const auto labels = stream::label_clip(*model, c);
      ClipResult r{c.name,    c.category,        {}, {}, 0, labels.labelled_s, false,
                   c.rate_hz, labels.first_frame};
      if (fixed)
        r.trained_on =
            std::find(fixed->clips.begin(), fixed->clips.end(), c.name) != fixed->clips.end();
      trained_on += r.trained_on;
      for (std::size_t k = 0; k < labels.raw.size(); ++k) {
        r.raw.push_back(model->class_name(labels.raw[k]));
        r.label.push_back(model->class_name(labels.smoothed[k]));
        if (k > 0 && labels.smoothed[k] != labels.smoothed[k - 1]) ++r.changes;
        for (const auto* n : {&r.raw.back(), &r.label.back()})
          if (!col_of.count(*n)) {
            col_of[*n] = columns.size();
            columns.push_back(*n);
          }
      }
      results.push_back(std::move(r));
    }
  }
  if (!fixed && !as_json && isatty(2)) std::fprintf(stderr, "\n");

  // Figures.
  const std::size_t nc = cats.size();
  std::vector<std::vector<std::size_t>> confusion(nc, std::vector<std::size_t>(columns.size(), 0));
  std::vector<std::size_t> n_win(nc, 0), right(nc, 0), right_raw(nc, 0), n_clips(nc, 0),
      clips_right(nc, 0);
  std::size_t changes = 0;
  double seconds = 0;
  for (const auto& r : results) {
    const std::size_t t = col_of.at(r.category);
    for (std::size_t k = 0; k < r.label.size(); ++k) {
      ++confusion[t][col_of.at(r.label[k])];
      ++n_win[t];
      right[t] += r.label[k] == r.category;
      right_raw[t] += r.raw[k] == r.category;
    }
    if (r.label.empty()) continue;
    std::map<std::string, std::size_t> votes;
    for (const auto& l : r.label) ++votes[l];
    const auto top = std::max_element(votes.begin(), votes.end(), [](const auto& a, const auto& b) {
      return a.second < b.second;
    });
    ++n_clips[t];
    clips_right[t] += top->first == r.category;
    changes += r.changes;
    seconds += r.labelled_s;
  }
  double bal = 0, bal_raw = 0;
  std::size_t present = 0, all_clips = 0, all_clips_right = 0;
  for (std::size_t t = 0; t < nc; ++t) {
    all_clips += n_clips[t];
    all_clips_right += clips_right[t];
    if (!n_win[t]) continue;
    ++present;
    bal += double(right[t]) / double(n_win[t]);
    bal_raw += double(right_raw[t]) / double(n_win[t]);
  }
  bal = present ? bal / double(present) : 0;
  bal_raw = present ? bal_raw / double(present) : 0;
  const double clip_acc = all_clips ? double(all_clips_right) / double(all_clips) : 0;
  const double per_min = seconds > 0 ? double(changes) / (seconds / 60.0) : 0;
  const std::string how = fixed ? "model " + *model_path : "leave-one-" + *cv + "-out";

  if (as_json) {
    json j;
    j["evaluation"] = how;
    j["balanced_accuracy"] = bal;
    j["balanced_accuracy_raw"] = bal_raw;
    j["clip_majority_accuracy"] = clip_acc;
    j["label_changes_per_minute"] = per_min;
    j["labelled_minutes"] = seconds / 60.0;
    j["clips_trained_on"] = trained_on;
    j["categories"] = cats;
    j["columns"] = columns;
    j["confusion"] = confusion;
    json per = json::object();
    for (std::size_t t = 0; t < nc; ++t)
      per[cats[t]] = {{"windows", n_win[t]},
                      {"recall", n_win[t] ? double(right[t]) / double(n_win[t]) : 0.0},
                      {"recall_raw", n_win[t] ? double(right_raw[t]) / double(n_win[t]) : 0.0},
                      {"clips", n_clips[t]},
                      {"clips_right", clips_right[t]}};
    j["per_category"] = per;
    json cl = json::array();
    for (const auto& r : results)
      cl.push_back({{"clip", r.name},
                    {"category", r.category},
                    {"trained_on", r.trained_on},
                    {"labelled_s", r.labelled_s},
                    {"rate_hz", r.rate_hz},
                    {"first_frame", r.first_frame},
                    {"hop_frames", opts.settings.hop_frames},
                    {"changes", r.changes},
                    {"raw", r.raw},
                    {"label", r.label}});
    j["clips"] = cl;
    std::cout << j.dump() << "\n";
    return 0;
  }
  std::printf("evaluation: %s, %zu clips, %.1f labelled minutes\n", how.c_str(), results.size(),
              seconds / 60.0);
  if (trained_on)
    std::printf(
        "NOTE: %zu of these clips trained the model: their figures are not "
        "generalisation (use --cv take)\n",
        trained_on);
  std::printf("\n%-12s %8s %8s %8s %7s\n", "category", "windows", "recall", "raw", "clips");
  for (std::size_t t = 0; t < nc; ++t)
    std::printf("%-12s %8zu %7.1f%% %7.1f%% %3zu/%-3zu\n", cats[t].c_str(), n_win[t],
                n_win[t] ? 100.0 * double(right[t]) / double(n_win[t]) : 0.0,
                n_win[t] ? 100.0 * double(right_raw[t]) / double(n_win[t]) : 0.0, clips_right[t],
                n_clips[t]);
  std::printf(
      "\nbalanced accuracy %.1f%% (raw %.1f%%), clip majority %.1f%% (%zu/%zu), %.2f label "
      "changes per minute\n",
      100 * bal, 100 * bal_raw, 100 * clip_acc, all_clips_right, all_clips, per_min);
  std::printf("\nconfusion (rows: true, columns: published label, windows)\n%-12s", "");
  for (const auto& c : columns) std::printf(" %10.10s", c.c_str());
  std::printf("\n");
  for (std::size_t t = 0; t < nc; ++t) {
    std::printf("%-12s", cats[t].c_str());
    for (std::size_t c = 0; c < columns.size(); ++c) std::printf(" %10zu", confusion[t][c]);
    std::printf("\n");
  }
  return 0;
}

}  // namespace kinespec::tools
