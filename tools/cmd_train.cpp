#include <algorithm>
#include <cstdio>
#include <iostream>

#include "commands.hpp"
#include "labelled_set.hpp"
#include "live_options.hpp"

namespace kinespec::tools {

const std::string kTrainUsage =
    std::string(
        R"(usage: kinespec train DIR -o MODEL [--no-alt] [--profile FILE] [pipeline options]
                      [model options]

Learns the node's category model from labelled clips DIR/<category>/<clip>.<bvh|amc> and their
alternates DIR/alt/<source>/<category>/<clip> (unless --no-alt), frame rates from the manifests
beside them. Every clip is streamed through exactly the pipeline the node runs (filter, window,
hop, weights); every update whose window is at least --min-fill full and moving (mean speed >=
--still-speed) gives a label embedding (docs/labels.md, "The label embedding"). The classifier
standardises the chosen parts, projects them with shrinkage LDA and keeps one centroid per
category (the mean of its clips' means). MODEL (JSON) records settings, classifier, smoothing,
the clips and this command line; the node refuses a model whose settings differ from its own.
Measure what a model is worth on takes it did not see with `kinespec evaluate DIR --cv take`.

Examples can also come from recordings (kinespec record, node --record, the dashboard's
teaching): DIR/NAME.kspec with DIR/NAME.ranges.tsv beside it, one labelled range a line,
stream<TAB>start<TAB>end<TAB>label (seconds from the recording's first record). Each range is
streamed as the node streamed it and counts as a clip of that label, named
label/NAME.kspec#stream@start-end in the model (evaluate reads them the same way).

)") +
    kNoAltHelp + kProfileFileHelp + kPipelineHelp + kTrainHelp;

int cmd_train(cli::Args& args) {
  std::string cmdline = "kinespec train";
  for (const auto& t : args.positionals_raw()) cmdline += " " + t;
  args.alias("-o", "output");
  const std::string out = args.required("output");
  bool chosen = false;
  auto opts = parse_train_options(args, &chosen);
  const auto set = parse_clip_set_options(args, &opts);
  const auto dirs = args.positionals();
  if (dirs.size() != 1) throw cli::UsageError("expected one DIR");

  const auto clips =
      stream_clip_set(dirs[0], set, opts.settings, "train", parts_to_stream(opts, chosen));
  decide_options(opts, chosen, clips, "train");
  auto model = learn::train_model(clips, opts);
  model.trained_with = cmdline;
  model.save(out);

  std::printf("%-12s %6s %8s %8s\n", "category", "clips", "windows", "spread");
  const auto& k = model.classifier;
  for (std::size_t c = 0; c < k.names.size(); ++c) {
    std::size_t n = 0;
    for (const auto& clip : clips)
      n += clip.category == k.names[c] &&
           std::find(model.clips.begin(), model.clips.end(), clip.name) != model.clips.end();
    std::printf("%-12s %6zu %8zu %8.3f\n", k.names[c].c_str(), n, k.counts[c],
                k.spreads[Eigen::Index(c)]);
  }
  std::printf("model written to %s (%zu clips, embedding %s, %s, %zu dimensions)\n", out.c_str(),
              model.clips.size(), dsp::to_string(model.parts).c_str(),
              model.lda ? "shrinkage LDA" : "nearest centroid", k.dims());
  return 0;
}

}  // namespace kinespec::tools
