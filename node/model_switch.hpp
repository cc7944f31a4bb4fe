#pragma once
/// \file model_switch.hpp
/// The model a node labels with, and the one before it: a new one is checked (the node's
/// pipeline settings, the embedding parts its streams compute) and put in the slot the shards
/// take it from (ModelSlot); the one it replaced is kept for roll_back(). The receiving
/// thread's (the control socket's commands), or before the node runs.

#include <memory>
#include <string>

#include "dsp/embedding.hpp"
#include "learn/model.hpp"
#include "shard.hpp"

namespace kinespec::node {

class ModelSwitch {
 public:
  /// `settings`: the node's; `computed`: the parts every stream's pipeline computes.
  ModelSwitch(learn::Model first, learn::PipelineSettings settings, dsp::PartMask computed);

  /// Switches to `model` and returns its id. Throws std::runtime_error saying why a model is
  /// refused (other settings than the node's, or a part the streams do not compute).
  std::string use(learn::Model model);
  /// Back to the model before the last use() (which is then the one to roll back to). Throws
  /// std::runtime_error if there is none.
  std::string roll_back();

  [[nodiscard]] std::shared_ptr<const learn::Model> current() const { return slot_.get(); }
  [[nodiscard]] const std::shared_ptr<const learn::Model>& previous() const noexcept {
    return previous_;
  }
  [[nodiscard]] ModelSlot& slot() noexcept { return slot_; }
  [[nodiscard]] const dsp::PartMask& computed() const noexcept { return computed_; }

 private:
  ModelSlot slot_;
  std::shared_ptr<const learn::Model> previous_;
  learn::PipelineSettings settings_;
  dsp::PartMask computed_;
};

}  // namespace kinespec::node
