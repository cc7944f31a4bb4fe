#include "model_switch.hpp"

#include <stdexcept>

#include "stream/log.hpp"

namespace kinespec::node {

ModelSwitch::ModelSwitch(learn::Model first, learn::PipelineSettings settings,
                         dsp::PartMask computed)
    : slot_(std::make_shared<const learn::Model>(std::move(first))),
      settings_(settings),
      computed_(computed) {}

std::string ModelSwitch::use(learn::Model model) {
  if (const std::string m = model.mismatch(settings_); !m.empty())
    throw std::runtime_error("the model was trained with other settings than the node's: " + m);
  const dsp::PartMask need = model.needed_parts();
  for (std::size_t p = 0; p < dsp::kEmbeddingParts; ++p)
    if (need.on[p] && !computed_.on[p])
      throw std::runtime_error(
          "the model reads the embedding part " +
          std::string(dsp::to_string(dsp::EmbeddingPart(p))) +
          ", which this node's streams do not compute (a node with --control computes all)");
  auto next = std::make_shared<const learn::Model>(std::move(model));
  const std::string id = next->id;
  previous_ = slot_.get();
  slot_.put(std::move(next));
  stream::log(stream::LogLevel::info,
              "node: labelling with model " + id + " (before: " + previous_->id + ")");
  return id;
}

std::string ModelSwitch::roll_back() {
  if (!previous_) throw std::runtime_error("there is no model to roll back to");
  return use(*previous_);
}

}  // namespace kinespec::node
